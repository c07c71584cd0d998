//! The co-simulation's settings apart from the URDF and the tissue law:
//! plain data with defaults, validated before a world is built.

use serde::{Deserialize, Serialize};

use super::control::ResolvedRateParams;
use super::model::ArmModel;
use crate::error::ArmError;

/// The tissue fold body.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FoldParams {
    /// Moving mass of the fold, kg. Default 0.05 (about 50 cm^3 of brain
    /// at 1040 kg/m^3, the tissue displaced by a 20 x 40 mm blade).
    pub mass_kg: f64,
    /// Loss tangent of the tissue (loss over storage modulus, `G''/G'`) at
    /// the fold's own frequency, which sets its damping: the fold's joint
    /// carries a viscous damping `c = loss_tangent * sqrt(k m)`, `k` the
    /// tissue's instantaneous tangent stiffness at the fold's displacement
    /// and `m` the fold's mass, so the lumped fold has the damping ratio
    /// `loss_tangent / 2` at every displacement (a constant-loss-tangent
    /// solid, as MRE finds brain tissue to be over 10-100 Hz). Default 0.29:
    /// human brain tissue at 10 Hz, the lowest of the sourced values near
    /// the fold's 7-30 Hz (derivation and sources: `docs/fold_damping.md`);
    /// a damping ratio of 0.145.
    pub loss_tangent: f64,
    /// Additional constant viscous damping on the fold's joint, N s/m.
    /// Default 0 (earlier builds used 0.1 alone: 2% of critical).
    pub damping_n_s_m: f64,
    /// Edge lengths of the fold's collision box, m: across the blade, along
    /// the retraction axis, along the blade. Default 40 x 20 x 60 mm, larger
    /// than the blade so the blade face is always fully in contact.
    pub size_m: [f64; 3],
    /// Travel of the fold's prismatic joint, m: the deformation limit.
    /// Default 0.02 (the seed paper's 20 mm).
    pub travel_limit_m: f64,
}

impl Default for FoldParams {
    fn default() -> Self {
        Self {
            mass_kg: 0.05,
            loss_tangent: 0.29,
            damping_n_s_m: 0.0,
            size_m: [0.04, 0.02, 0.06],
            travel_limit_m: 0.02,
        }
    }
}

impl FoldParams {
    /// The fold's viscous damping at tangent stiffness `k_n_per_m` (N/m),
    /// N s/m: `loss_tangent * sqrt(k m)` plus the constant term.
    pub(crate) fn damping_n_s_m_at(&self, k_n_per_m: f64) -> f64 {
        self.loss_tangent * (k_n_per_m.max(0.0) * self.mass_kg).sqrt() + self.damping_n_s_m
    }
}

/// Softness of the blade-fold contact (rapier's contact regularisation).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ContactParams {
    /// Natural frequency of the contact's regularising spring, Hz. Default 200
    /// (rapier's default of 30 Hz lets the fold sink about 1 mm into the blade
    /// under 0.5 N).
    pub natural_frequency_hz: f64,
    /// Damping ratio of that spring. Default 1.
    pub damping_ratio: f64,
    /// Penetration the solver leaves uncorrected, m. Default 1e-5 (rapier's
    /// default is 5 mm, far above the 0.1 mm the fold must follow the blade by).
    pub allowed_penetration_m: f64,
}

impl Default for ContactParams {
    fn default() -> Self {
        Self {
            natural_frequency_hz: 200.0,
            damping_ratio: 1.0,
            allowed_penetration_m: 1e-5,
        }
    }
}

/// Optional sensor noise (zero-mean Gaussian truncated at 3 standard
/// deviations, drawn from the episode seed).
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorParams {
    /// Standard deviation of the force reading, N. Default 0.
    pub force_noise_n: f64,
    /// Standard deviation of the displacement reading, m. Default 0.
    pub position_noise_m: f64,
}

/// Everything that defines the co-simulation apart from the URDF and the tissue law.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArmParams {
    /// Physics substeps per control step. Default 20 (1 kHz at Ts = 0.02 s):
    /// the slowest rate whose Eq. 1 `J` is within 0.5% of a 2 kHz,
    /// 4-iteration reference (measured: 500 Hz -1.02%, 1 kHz -0.33%,
    /// 2 kHz +0.01%, whatever the iteration count; `tests/spec/arm_env.rs`,
    /// `benches/arm_episode.rs`).
    pub substeps: u32,
    /// Solver iterations per substep. Default 1: 2 or 4 change `J` by under
    /// 0.02% at 1 kHz and cost 1.7x and 2.6x the time.
    pub solver_iterations: usize,
    /// Blade face centre at `x = 0` (touching the fold), m, world. Default (0.35, 0, 0.12).
    pub start_position_m: [f64; 3],
    /// Retraction axis, world (normalised on use); the blade face normal points
    /// along it. Default +Y (lateral retraction).
    pub retraction_axis: [f64; 3],
    /// Direction of the blade link's +Z (its long edge) in the start pose,
    /// world; made orthogonal to the axis. Default -Z (blade pointing down into the corridor).
    pub blade_direction: [f64; 3],
    /// Initial guess for the start-pose inverse kinematics, rad, one per
    /// actuated joint. Default an elbow-up pose of the project arm.
    pub ik_seed_rad: Vec<f64>,
    /// Resolved-rate gains.
    pub control: ResolvedRateParams,
    /// Damping factor of rapier's joint velocity motors (acceleration-based,
    /// 1/s). Default 1e6: effectively a hard velocity constraint, bounded by
    /// the URDF effort.
    pub motor_damping: f64,
    /// The tissue fold body.
    pub fold: FoldParams,
    /// The blade-fold contact.
    pub contact: ContactParams,
    /// Sensor noise.
    pub sensor: SensorParams,
    /// Gravitational acceleration, m/s^2, along world -Z. Default 9.81.
    pub gravity_m_s2: f64,
    /// Control period, s. Default 0.02 (the seed's Ts).
    pub ts_s: f64,
    /// Resolution of the measured displacement, m. Default 1e-6: rapier's
    /// state is `f32`, so joint angles resolve to about 1e-7 rad and the blade
    /// position to about 0.1 um; a controller must not read motion below this
    /// as real (the arm environment widens the task's closing tolerance to it).
    pub position_resolution_m: f64,
    /// Retreat of the blade below which the arm environment does not apply
    /// the seed's "closing again" termination, m. Default 1e-5: stopping
    /// from speed, the arm rebounds by up to about 5 um (the contact and
    /// the position loop settling; measured with the `robust` agent), which
    /// is the arm's dynamics, not the policy closing the fold.
    pub closing_tolerance_m: f64,
    /// Control steps the arm holds the start pose at each reset before time 0,
    /// so the episode starts from a settled arm. Default 5 (0.1 s); the first
    /// reset settles 10 times longer and later resets start from its state.
    pub settle_steps: u32,
}

impl Default for ArmParams {
    fn default() -> Self {
        Self {
            substeps: 20,
            solver_iterations: 1,
            start_position_m: [0.35, 0.0, 0.12],
            retraction_axis: [0.0, 1.0, 0.0],
            blade_direction: [0.0, 0.0, -1.0],
            ik_seed_rad: vec![0.0, 0.4, 1.6, 0.0, 1.1, 0.0],
            control: ResolvedRateParams::default(),
            motor_damping: 1e6,
            fold: FoldParams::default(),
            contact: ContactParams::default(),
            sensor: SensorParams::default(),
            gravity_m_s2: 9.81,
            ts_s: 0.02,
            settle_steps: 5,
            position_resolution_m: 1e-6,
            closing_tolerance_m: 1e-5,
        }
    }
}

/// Finite and above zero (NaN is not).
fn positive(x: f64) -> bool {
    x.is_finite() && x > 0.0
}

pub(super) fn validate_params(model: &ArmModel, p: &ArmParams) -> Result<(), ArmError> {
    let bad = |name: &'static str, value: String, reason: &str| {
        Err(ArmError::InvalidParameter {
            name,
            value,
            reason: reason.into(),
        })
    };
    if p.substeps == 0 {
        return bad("substeps", p.substeps.to_string(), "at least 1");
    }
    if p.solver_iterations == 0 {
        return bad(
            "solver_iterations",
            p.solver_iterations.to_string(),
            "at least 1",
        );
    }
    if !positive(p.ts_s) {
        return bad("ts_s", p.ts_s.to_string(), "must be positive");
    }
    if p.ik_seed_rad.len() != model.chain.dof() {
        return bad(
            "ik_seed_rad",
            format!("{:?}", p.ik_seed_rad),
            "one value per actuated joint",
        );
    }
    if !positive(p.fold.mass_kg)
        || !positive(p.fold.travel_limit_m)
        || p.fold.size_m.iter().any(|s| !positive(*s))
    {
        return bad(
            "fold",
            format!("{:?}", p.fold),
            "mass, travel and sizes must be positive",
        );
    }
    for (name, v) in [
        ("fold.loss_tangent", p.fold.loss_tangent),
        ("fold.damping_n_s_m", p.fold.damping_n_s_m),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return bad(name, v.to_string(), "must be a finite number >= 0");
        }
    }
    Ok(())
}
