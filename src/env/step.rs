//! What one step takes and gives: the observation, the measured state,
//! the command after the shield, the step record and its faults.

use serde::Serialize;

use super::MAX_OBS;
use crate::safety::Intervention;
use crate::task::Termination;

/// A ratio `r` that starts at 0 (and reaches about 1 at the target) as a
/// centred feature, `2 r - 1` in `[-1, 1]` over the working range: a
/// first-layer ReLU unit of a network with zero biases is then active on
/// part of every observation range (with `r >= 0` features a unit whose
/// weights are all negative never activates, a quarter of them with two
/// inputs, and at reset every unit outputs exactly 0).
#[inline]
pub fn centred(r: f64) -> f64 {
    2.0 * r - 1.0
}

/// What the controller sees after a reset or a step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Obs {
    /// Measured blade displacement along the retraction axis, m.
    pub x_m: f64,
    /// Measured tissue force on the blade, N.
    pub force_n: f64,
    /// This episode's target, m.
    pub x_d_m: f64,
    /// Normalised policy input: `x / x_d` and `F / F(x_d)` (nominal tissue)
    /// centred ([`centred`]: -1 at the start, 1 at the target); with a
    /// target in the observation `(x_d - 10 mm) / 5 mm` (-1 to 1 over the
    /// `goal` range); in the clinical task also `t / hold`, the time since
    /// the last release over 5 min and the dose estimate over its 50%
    /// infarct load, uncentred (0 at the start; unbounded, so centring them
    /// would not make them symmetric). Only `..dim` is used.
    pub features: [f64; MAX_OBS],
    /// Number of features in use.
    pub dim: usize,
    /// The surgery benchmark: what the operating room shows now (the
    /// demand, the arterial line, the exposure asked for); None elsewhere.
    pub surgery: Option<super::SurgeryNow>,
}

impl Obs {
    /// The policy input.
    #[inline]
    pub fn features(&self) -> &[f64] {
        &self.features[..self.dim]
    }
}

/// A fault the environment handled instead of propagating.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Fault {
    /// The action was NaN: the blade was stopped for this step.
    NanAction,
    /// The physics diverged (NaN or runaway velocity); the episode ended.
    PhysicsBlowUp(String),
    /// A link other than the blade reached the skull or the fold; the
    /// episode ended.
    Collision(String),
    /// The arm's controller held a joint at its position limit while the
    /// blade's task needed it to go on; the episode ended.
    JointLimit(String),
}

impl Fault {
    /// The fault kinds, in code order (code `k + 1`; 0 is no fault). The
    /// names are the enum's serialised names.
    pub const KINDS: [&'static str; 4] =
        ["nan_action", "physics_blow_up", "collision", "joint_limit"];

    /// This fault's kind, as serialised.
    pub fn kind(&self) -> &'static str {
        Self::KINDS[self.index()]
    }

    fn index(&self) -> usize {
        match self {
            Fault::NanAction => 0,
            Fault::PhysicsBlowUp(_) => 1,
            Fault::Collision(_) => 2,
            Fault::JointLimit(_) => 3,
        }
    }

    /// The code of an optional fault: 0 for none, else its kind's position
    /// in [`Fault::KINDS`] plus 1.
    pub fn code(f: Option<&Fault>) -> u8 {
        f.map_or(0, |f| f.index() as u8 + 1)
    }

    /// The kind with its reason, `"collision: link_3 hit the skull"`.
    pub fn describe(&self) -> String {
        match self {
            Fault::NanAction => self.kind().to_string(),
            Fault::PhysicsBlowUp(why) | Fault::Collision(why) | Fault::JointLimit(why) => {
                format!("{}: {why}", self.kind())
            }
        }
    }

    /// Whether the fault ends the episode (training skips and counts it).
    pub fn ends_episode(&self) -> bool {
        matches!(
            self,
            Fault::PhysicsBlowUp(_) | Fault::Collision(_) | Fault::JointLimit(_)
        )
    }
}

/// Diagnostics of one step, in SI units. Position and force are the true
/// (simulated) values, which the cost `J` uses; the observation carries the
/// sensed ones, which the controller uses.
#[derive(Clone, Debug, PartialEq)]
pub struct StepInfo {
    /// Displacement after the step, m.
    pub x_m: f64,
    /// Force after the step, N.
    pub force_n: f64,
    /// Sensed displacement after the step, m.
    pub sensed_x_m: f64,
    /// Sensed force after the step, N.
    pub sensed_force_n: f64,
    /// Contact pressure after the step, Pa.
    pub pressure_pa: f64,
    /// Commanded speed after clamping to `[0, v_max]`, m/s.
    pub v_cmd_m_s: f64,
    /// Measured mean speed over the step, `(x' - x) / Ts`, m/s.
    pub v_m_s: f64,
    /// This step's contribution to `J`.
    pub cost_j: f64,
    /// Why the episode terminated, if it did.
    pub termination: Option<Termination>,
    /// A fault handled during the step.
    pub fault: Option<Fault>,
    /// The safety shield changed the command.
    pub intervention: Option<Intervention>,
    /// Largest true contact pressure during the step, Pa (in the arm, over
    /// its physics substeps; in the kinematic model, the end of the step).
    pub peak_pressure_pa: f64,
    /// Physics substeps (arm) or steps (kinematic) whose true pressure was
    /// over the task's limit.
    pub limit_breaches: u32,
    /// Surgery: the current continuous stretch of true perfusion pressure
    /// (MAP minus contact pressure) under the human criterion's threshold,
    /// s, after the step; 0 when perfusion is above it and on every other
    /// task. The criterion's infarct is a stretch past the patient's hidden
    /// 6-8 min.
    pub low_perfusion_s: f64,
    /// The blade's tilt about its width after the step, rad (positive: tip
    /// deeper; commanded in the kinematic model, measured from the blade's
    /// pose in the arm). 0 without the task's tilt control.
    pub tilt_rad: f64,
    /// With the task's tilt control: the contact map's peak cell after the
    /// step, Pa, at the blade's tilt relative to the fold's surface (the
    /// tilt table of the episode's tissue, scaled to the true mean
    /// pressure). None without it.
    pub peak_cell_pa: Option<f64>,
}

/// A measured (or true) state: displacement and force.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Measurement {
    /// Blade displacement along the retraction axis, m.
    pub x_m: f64,
    /// Tissue force on the blade, N.
    pub force_n: f64,
}

impl Measurement {
    /// This state as read through noisy sensors (itself, exactly, when
    /// `noise` is zero: no random draw is made then).
    pub fn sensed<R: rand::Rng>(self, noise: &crate::tissue::SensorNoise, rng: &mut R) -> Self {
        if *noise == crate::tissue::SensorNoise::default() {
            self
        } else {
            let (x_m, force_n) = noise.sense(rng, self.x_m, self.force_n);
            Self { x_m, force_n }
        }
    }
}

/// A command after the safety shield.
#[derive(Clone, Debug, PartialEq)]
pub struct Command {
    /// The speed to apply, m/s, in `[0, v_max]` (`[-v_max, v_max]` when the
    /// task allows releases or the shield retreats).
    pub v_m_s: f64,
    /// A NaN command (stopped instead).
    pub fault: Option<Fault>,
    /// What the shield changed.
    pub intervention: Option<Intervention>,
}

/// The result of one step (Gymnasium semantics).
#[must_use]
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    /// Observation after the step.
    pub obs: Obs,
    /// Reward for the step.
    pub reward: f64,
    /// The task ended (overshoot, invalid state, fault): do not bootstrap.
    pub terminated: bool,
    /// The time limit was reached: bootstrap through it.
    pub truncated: bool,
    /// Diagnostics.
    pub info: StepInfo,
}

impl Step {
    /// Whether the episode is over either way.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}
