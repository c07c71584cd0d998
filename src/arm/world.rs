//! The co-simulation world: the URDF arm as a rapier multibody, a tissue fold on
//! a prismatic joint anchored to a fixed skull, and the blade-fold contact.

use std::path::Path;

use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;
use rapier3d_urdf::{UrdfLoaderOptions, UrdfMultibodyOptions, UrdfRobot};
use serde::{Deserialize, Serialize};

use super::control::{resolved_rate, RateIntegral, ResolvedRateParams, RetractionLine};
use super::error::ArmError;
use super::kinematics::{
    rotation_from_axes, solve_ik, ChainState, IkSettings, JointLimits, JointMotion,
};
use super::model::{ArmModel, BLADE_LINK};

/// The tissue's resistance as the world sees it: a force along the retraction
/// axis as a function of the fold's displacement, with internal state
/// (viscoelastic relaxation) advanced once per physics substep.
pub trait TissueLoad {
    /// Forgets the loading history (start of an episode).
    fn reset(&mut self);
    /// Advances the tissue by `dt_s` at fold displacement `x_m` (m, >= 0) and
    /// returns the force it exerts against the blade, N (positive resists
    /// retraction).
    fn advance(&mut self, x_m: f64, dt_s: f64) -> f64;
    /// Instantaneous (elastic, unrelaxed) tangent stiffness of the tissue at
    /// fold displacement `x_m`, N/m: what sets the fold's natural frequency
    /// and, with the tissue's loss tangent, its damping. Default 0.
    fn stiffness_n_per_m(&self, _x_m: f64) -> f64 {
        0.0
    }
}

/// A tissue that does not push back (free fold), for tests of the arm alone.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoTissue;

impl TissueLoad for NoTissue {
    fn reset(&mut self) {}
    fn advance(&mut self, _x_m: f64, _dt_s: f64) -> f64 {
        0.0
    }
}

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
    /// 2 kHz +0.01%, whatever the iteration count; `tests/arm_env.rs`,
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

/// What the robot measures after a control step, plus ground truth for tests.
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize)]
pub struct Sensing {
    /// Blade displacement along the axis from forward kinematics, m (with noise if configured).
    pub x_m: f64,
    /// Blade-fold contact force along the axis from the solver impulses, N (with noise if configured).
    pub force_n: f64,
    /// Noise-free blade displacement, m.
    pub x_true_m: f64,
    /// Noise-free contact force, N.
    pub force_true_n: f64,
    /// Fold displacement along the axis, m (ground truth).
    pub fold_x_m: f64,
    /// Force the tissue law applied to the fold in the last substep, N.
    pub tissue_force_n: f64,
    /// Viscous damping force on the fold in the last substep, N (positive
    /// resists an advancing fold).
    pub fold_damping_force_n: f64,
    /// Blade distance from the retraction line, m.
    pub lateral_m: f64,
    /// Blade orientation error, rad.
    pub angle_error_rad: f64,
    /// Contact point (mean of the solver's contact points), m world; the blade face centre without contact.
    pub contact_point_m: [f64; 3],
    /// Whether blade and fold touch.
    pub in_contact: bool,
}

/// The safety shield's guard on every physics substep of a control step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SubstepGuard {
    /// The limit the breaches are counted against, Pa.
    pub pressure_limit_pa: f64,
    /// Contact pressure at which an advancing blade is stopped, Pa (at or
    /// below the limit).
    pub stop_pressure_pa: f64,
    /// Blade contact area, m^2 (pressure = contact force / area).
    pub area_m2: f64,
}

/// The true contact pressure over the substeps of one guarded control step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SubstepRecord {
    /// Largest contact pressure of any substep, Pa.
    pub peak_pressure_pa: f64,
    /// Substeps whose contact pressure was over the limit.
    pub breaches: u32,
    /// The guard stopped the blade during the step.
    pub stopped: bool,
}

/// One link's world pose for a recorder: URDF name, translation (m), quaternion (x, y, z, w).
pub type LinkPose = (String, [f32; 3], [f32; 4]);

/// The co-simulation world.
pub struct ArmWorld {
    model: ArmModel,
    params: ArmParams,
    template: UrdfRobot,
    physics: PhysicsWorld,
    link_bodies: Vec<(String, RigidBodyHandle)>,
    arm_joint: MultibodyJointHandle,
    dof_links: Vec<usize>,
    dof_prismatic: Vec<bool>,
    limits: Vec<JointLimits>,
    blade_collider: ColliderHandle,
    fold_body: RigidBodyHandle,
    fold_joint: MultibodyJointHandle,
    fold_collider: ColliderHandle,
    skull_body: RigidBodyHandle,
    skull_collider: ColliderHandle,
    /// The first joint the controller held at its limit since the reset.
    limit_block: Option<JointLimitBlock>,
    /// Every link collision shape but the blade's, tested against the
    /// skull and the fold at each control step ([`ArmWorld::link_collision`]).
    link_colliders: Vec<LinkShape>,
    fold_rest: Isometry3<f64>,
    line: RetractionLine,
    q_start: Vec<f64>,
    q_settled: Vec<f64>,
    integral_settled: RateIntegral,
    x_ref_m: f64,
    /// Feed-forward blade speed of the last guarded substep, m/s.
    v_guarded_m_s: f64,
    /// Largest contact pressure of the last guarded step, Pa.
    last_guarded_peak_pa: f64,
    integral: RateIntegral,
    time_s: f64,
    last: Sensing,
    rng: ChaCha8Rng,
}

/// A link's collision shape, tested against the skull and the fold.
#[derive(Clone)]
struct LinkShape {
    link: String,
    body: RigidBodyHandle,
    shape: SharedShape,
    /// The shape's pose in its body's frame.
    relative: Pose,
    /// False for the instrument (the blade's shaft): only the skull counts.
    senses_fold: bool,
}

/// A joint the controller stopped at its position limit.
#[derive(Clone, Debug, PartialEq)]
pub struct JointLimitBlock {
    /// The joint's URDF name.
    pub joint: String,
    /// Its position when stopped, rad or m.
    pub position: f64,
    /// The limit it was held at, rad or m.
    pub limit: f64,
}

/// Collision groups: the blade touches the fold (its load) and the skull;
/// the other links only sense the fold and the skull, never each other.
const BLADE_GROUP: Group = Group::GROUP_1;
const FOLD_GROUP: Group = Group::GROUP_2;
const LINK_GROUP: Group = Group::GROUP_3;
const SKULL_GROUP: Group = Group::GROUP_4;

fn v3(a: [f64; 3]) -> Vector3<f64> {
    Vector3::new(a[0], a[1], a[2])
}

fn gv(v: Vector3<f64>) -> Vector {
    Vector::new(v.x as Real, v.y as Real, v.z as Real)
}

fn gpose(iso: &Isometry3<f64>) -> Pose {
    let q = iso.rotation.quaternion();
    Pose::from_parts(
        gv(iso.translation.vector),
        Rotation::from_xyzw(q.i as Real, q.j as Real, q.k as Real, q.w as Real).normalize(),
    )
}

fn from_gv(v: Vector) -> Vector3<f64> {
    Vector3::new(v.x as f64, v.y as f64, v.z as f64)
}

impl ArmWorld {
    /// A guarded blade close to the fold slows down (or pulls back) at most
    /// at this fraction of the fold's own deceleration (its tissue and
    /// damping force over its mass). A blade that brakes harder leaves the
    /// fold, which swings back into the blade with the speed it had (the
    /// rebound that took earlier builds to 1.77 x the limit); braking at
    /// half of it, the contact force falls to half of the fold's force and
    /// the two stay in contact.
    pub const GUARD_FOLLOW_FRACTION: f64 = 0.5;

    /// Near the limit (from [`ArmWorld::GUARD_GENTLE_FROM`] of the stop
    /// pressure) the braking is gentler still: this fraction of the contact
    /// force over the fold's mass, so the contact force hardly moves while
    /// the blade stops (measured in `tests/shield.rs`).
    pub const GUARD_DECELERATION_FRACTION: f64 = 0.05;

    /// The gentle deceleration applies from this fraction of the stop
    /// pressure up.
    pub const GUARD_GENTLE_FROM: f64 = 0.8;

    /// Within this gap (m) of the fold a blade counts as close to it: the
    /// braking rule holds as in contact.
    pub const GUARD_CLOSE_M: f64 = 2e-4;

    /// A blade apart from the fold meets it at a closing speed no faster
    /// than an impact of this fraction of the stop pressure in one substep.
    pub const GUARD_IMPACT_FRACTION: f64 = 0.05;

    /// Builds the world for `model` and solves the start pose.
    pub fn new(model: ArmModel, params: ArmParams) -> Result<Self, ArmError> {
        validate_params(&model, &params)?;
        let axis = Unit::try_new(v3(params.retraction_axis), 1e-9).ok_or_else(|| {
            ArmError::InvalidParameter {
                name: "retraction_axis",
                value: format!("{:?}", params.retraction_axis),
                reason: "must be a non-zero vector".into(),
            }
        })?;
        let dir = v3(params.blade_direction);
        let dir = dir - axis.into_inner() * axis.dot(&dir);
        let dir = Unit::try_new(dir, 1e-9).ok_or_else(|| ArmError::InvalidParameter {
            name: "blade_direction",
            value: format!("{:?}", params.blade_direction),
            reason: "must not be parallel to the retraction axis".into(),
        })?;
        // Blade frame -> world: blade normal onto the axis, blade +Z onto `dir`.
        let n_b = model.blade_normal.into_inner();
        let z_b = Vector3::z() - n_b * n_b.dot(&Vector3::z());
        let z_b = Unit::try_new(z_b, 1e-9)
            .map(Unit::into_inner)
            .unwrap_or_else(|| n_b.cross(&Vector3::x()).normalize());
        let blade_basis = rotation_from_axes(n_b, z_b, n_b.cross(&z_b));
        let world_basis = rotation_from_axes(axis.into_inner(), dir.into_inner(), axis.cross(&dir));
        let rotation = world_basis * blade_basis.inverse();
        let origin = Point3::from(v3(params.start_position_m));
        let q_start = solve_ik(
            &model.chain,
            &origin,
            &rotation,
            &params.ik_seed_rad,
            &IkSettings::default(),
        )?;
        let line = RetractionLine {
            origin,
            axis,
            rotation,
        };

        let options = UrdfLoaderOptions {
            make_roots_fixed: true,
            rigid_body_blueprint: RigidBodyBuilder::dynamic().can_sleep(false),
            ..Default::default()
        };
        let template = UrdfRobot::from_robot(
            &model.robot,
            options,
            model.path.parent().unwrap_or(Path::new(".")),
        );
        let limits = model.chain.limits();
        let dof_prismatic = model
            .chain
            .actuated()
            .map(|s| matches!(s.motion, JointMotion::Prismatic(_)))
            .collect();
        let fold_rest = {
            let u = axis.cross(&dir);
            let r = rotation_from_axes(u, axis.into_inner(), dir.into_inner());
            let c = origin + axis.into_inner() * (0.5 * params.fold.size_m[1]);
            Isometry3::from_parts(Translation3::from(c.coords), r)
        };
        let mut world = Self {
            model,
            params,
            template,
            physics: PhysicsWorld::new(),
            link_bodies: Vec::new(),
            arm_joint: MultibodyJointHandle::invalid(),
            dof_links: Vec::new(),
            dof_prismatic,
            limits,
            blade_collider: ColliderHandle::invalid(),
            fold_body: RigidBodyHandle::invalid(),
            fold_joint: MultibodyJointHandle::invalid(),
            fold_collider: ColliderHandle::invalid(),
            skull_collider: ColliderHandle::invalid(),
            limit_block: None,
            link_colliders: Vec::new(),
            skull_body: RigidBodyHandle::invalid(),
            fold_rest,
            line,
            q_settled: q_start.clone(),
            q_start,
            integral_settled: RateIntegral::default(),
            x_ref_m: 0.0,
            v_guarded_m_s: 0.0,
            last_guarded_peak_pa: 0.0,
            integral: RateIntegral::default(),
            time_s: 0.0,
            last: Sensing::default(),
            rng: ChaCha8Rng::seed_from_u64(0),
        };
        // Settle once from the IK pose; every reset then starts from the
        // settled joints and integral, so its own settling is short.
        world.rebuild(0)?;
        world.settle(10 * world.params.settle_steps.max(1));
        world.check_settled()?;
        world.q_settled = world.joint_state().0;
        world.integral_settled = world.integral;
        world.reset(0);
        Ok(world)
    }

    /// Rebuilds the world in the start pose, settles it and sets time to 0
    /// (bit-identical for equal seeds). `seed` drives only the sensor noise.
    pub fn reset(&mut self, seed: u64) {
        if let Err(e) = self.rebuild(seed) {
            // `new` built this world from the same template, so rebuilding cannot fail.
            unreachable!("rebuilding a validated world failed: {e}");
        }
        self.settle(self.params.settle_steps);
        self.rest_fold();
        self.time_s = 0.0;
        self.last = self.measure(0.0, 0.0);
    }

    /// After the first settling the joints are finite and the blade is
    /// within [`Self::SETTLE_TOLERANCE_M`] of the start pose; otherwise the
    /// arm's dynamics are not usable (an implausible inertia, say).
    fn check_settled(&self) -> Result<(), ArmError> {
        let (q, qd) = self.joint_state();
        let s = &self.last;
        let finite = q.iter().chain(&qd).all(|v| v.is_finite())
            && s.x_true_m.is_finite()
            && s.lateral_m.is_finite();
        if finite
            && s.x_true_m.abs() <= Self::SETTLE_TOLERANCE_M
            && s.lateral_m <= Self::SETTLE_TOLERANCE_M
        {
            return Ok(());
        }
        Err(ArmError::Unstable {
            path: self.model.path.clone(),
            reason: format!(
                "holding the start pose, the blade drifted to x {:.3e} m, lateral {:.3e} m \
                 (tolerance {:.0e} m; joints {q:?}); check the links' masses and inertias",
                s.x_true_m,
                s.lateral_m,
                Self::SETTLE_TOLERANCE_M
            ),
        })
    }

    /// How far the blade may drift from the start pose while the arm settles
    /// under gravity, m (the shipped arm drifts a few micrometres).
    pub const SETTLE_TOLERANCE_M: f64 = 1e-3;

    fn settle(&mut self, steps: u32) {
        for _ in 0..steps {
            let _ = self.step_blade_velocity(0.0, &mut NoTissue);
            // Hold the start pose itself, not wherever the arm has sagged to.
            self.x_ref_m = 0.0;
        }
    }

    /// Puts the fold back at rest (settling the arm may nudge it by micrometres).
    fn rest_fold(&mut self) {
        let physics = &mut self.physics;
        if let Some((mb, link_id)) = physics.multibody_joints.get_mut(self.fold_joint) {
            let x = mb.link(link_id).map_or(0.0, |l| l.joint.coords()[0]);
            let mut disp = vec![0.0; mb.ndofs()];
            if let Some(l) = mb.link(link_id) {
                disp[l.assembly_id()] = -x;
            }
            mb.apply_displacements(&disp);
            mb.generalized_velocity_mut().fill(0.0);
            mb.forward_kinematics(&physics.bodies, false);
            mb.update_rigid_bodies(&mut physics.bodies, true);
        }
        if let Some(b) = physics.bodies.get_mut(self.fold_body) {
            b.set_linvel(Vector::ZERO, false);
            b.set_angvel(Vector::ZERO, false);
        }
    }

    fn rebuild(&mut self, seed: u64) -> Result<(), ArmError> {
        let p = &self.params;
        let mut physics = PhysicsWorld::new();
        physics.gravity = Vector::new(0.0, 0.0, -(p.gravity_m_s2 as Real));
        let ip = &mut physics.integration_parameters;
        ip.dt = (p.ts_s / f64::from(p.substeps)) as Real;
        ip.num_solver_iterations = p.solver_iterations;
        ip.contact_softness = SpringCoefficients::new(
            p.contact.natural_frequency_hz as Real,
            p.contact.damping_ratio as Real,
        );
        ip.static_contact_softness = ip.contact_softness;
        ip.normalized_allowed_linear_error = p.contact.allowed_penetration_m as Real;

        let handles = self.template.clone().insert_using_multibody_joints(
            &mut physics.bodies,
            &mut physics.colliders,
            &mut physics.multibody_joints,
            UrdfMultibodyOptions::DISABLE_SELF_CONTACTS,
        );
        let robot = &self.model.robot;
        let mut link_bodies = Vec::new();
        let mut blade_collider = None;
        let mut link_colliders = Vec::new();
        // The instrument: the blade and the links fixed to it (its shaft).
        // They enter the surgical corridor with the blade, so the fold's
        // box is not a collision for them; the skull is.
        let mut instrument = vec![BLADE_LINK.to_string()];
        for k in (0..self.model.chain.segments.len()).rev() {
            if !matches!(self.model.chain.segments[k].motion, JointMotion::Fixed) || k == 0 {
                break;
            }
            instrument.push(self.model.chain.segments[k - 1].child_link.clone());
        }
        for (link, h) in self.template.links.iter().zip(&handles.links) {
            let name = robot.links[link.urdf_link_index].name.clone();
            for c in &h.colliders {
                if name == BLADE_LINK && blade_collider.is_none() {
                    blade_collider = Some(c.handle);
                } else if let Some(col) = physics.colliders.get(c.handle) {
                    // The links are solid to the skull and the fold: reaching
                    // them is a fault. Their shapes are tested once per
                    // control step, outside the physics pipeline (as sensors
                    // in it they cost 15% of an arm step), so they never
                    // touch each other or the blade's contact.
                    link_colliders.push(LinkShape {
                        link: name.clone(),
                        body: h.body,
                        shape: col.shared_shape().clone(),
                        relative: col.position_wrt_parent().copied().unwrap_or_default(),
                        senses_fold: !instrument.contains(&name),
                    });
                    physics.remove_collider(c.handle);
                }
            }
            link_bodies.push((name, h.body));
        }
        let blade_collider = blade_collider.ok_or_else(|| ArmError::BladeShape {
            path: self.model.path.clone(),
            link: BLADE_LINK.into(),
        })?;
        if let Some(c) = physics.colliders.get_mut(blade_collider) {
            c.set_friction(0.0);
            c.set_friction_combine_rule(CoefficientCombineRule::Min);
            c.set_collision_groups(InteractionGroups::new(
                BLADE_GROUP,
                FOLD_GROUP | SKULL_GROUP,
                InteractionTestMode::And,
            ));
        }
        // Map chain joints (by name) to multibody links.
        let mut dof_links = Vec::new();
        let mut arm_joint = None;
        for seg in self.model.chain.actuated() {
            let found = self
                .template
                .joints
                .iter()
                .zip(&handles.joints)
                .find(|(j, _)| {
                    robot.joints[j.source_urdf_joint_index()].name == seg.joint
                        || robot.joints[j.urdf_joint_index].name == seg.joint
                });
            let Some((_, h)) = found else {
                return Err(ArmError::Loader {
                    path: self.model.path.clone(),
                    message: format!("joint `{}` was not loaded", seg.joint),
                });
            };
            let Some(jh) = h.joint else {
                return Err(ArmError::Loader {
                    path: self.model.path.clone(),
                    message: format!(
                        "joint `{}` could not be inserted as a multibody joint",
                        seg.joint
                    ),
                });
            };
            let Some((_, link_id)) = physics.multibody_joints.get(jh) else {
                return Err(ArmError::Loader {
                    path: self.model.path.clone(),
                    message: format!("joint `{}` has no multibody link", seg.joint),
                });
            };
            dof_links.push(link_id);
            arm_joint = Some(jh);
        }
        let arm_joint = arm_joint.ok_or_else(|| ArmError::Loader {
            path: self.model.path.clone(),
            message: "no actuated joint".into(),
        })?;

        // Start pose: joints are inserted at zero; displace them to the IK solution.
        if let Some((mb, _)) = physics.multibody_joints.get_mut(arm_joint) {
            let mut disp = vec![0.0; mb.ndofs()];
            for (&link_id, &q) in dof_links.iter().zip(&self.q_settled) {
                if let Some(l) = mb.link(link_id) {
                    disp[l.assembly_id()] = q as Real;
                }
            }
            mb.apply_displacements(&disp);
            mb.forward_kinematics(&physics.bodies, false);
            mb.update_rigid_bodies(&mut physics.bodies, true);
            for (&link_id, (lim, &pris)) in dof_links
                .iter()
                .zip(self.limits.iter().zip(&self.dof_prismatic))
            {
                if let Some(l) = mb.link_mut(link_id) {
                    let ax = if pris {
                        JointAxis::LinX
                    } else {
                        JointAxis::AngX
                    };
                    l.joint
                        .data
                        .set_motor_velocity(ax, 0.0, p.motor_damping as Real);
                    l.joint.data.set_motor_max_force(ax, lim.effort as Real);
                }
            }
        }
        // Sync collider poses with the displaced bodies before the first contact query.
        for (_, h) in &link_bodies {
            if let Some(b) = physics.bodies.get(*h) {
                let pos = *b.position();
                for c in b.colliders().to_vec() {
                    if let Some(col) = physics.colliders.get_mut(c) {
                        if let Some(rel) = col.position_wrt_parent().copied() {
                            col.set_position(pos * rel);
                        }
                    }
                }
            }
        }

        // Skull (fixed) and fold (prismatic along the axis, limited to the deformation limit).
        let rest = gpose(&self.fold_rest);
        let skull_body = physics.insert_body(RigidBodyBuilder::fixed().pose(rest));
        let f = &p.fold;
        let half = [f.size_m[0] * 0.5, f.size_m[1] * 0.5, f.size_m[2] * 0.5];
        let box_inertia = |a: f64, b: f64| f.mass_kg * (4.0 * (a * a + b * b)) / 12.0;
        let fold_body = physics.insert_body(
            RigidBodyBuilder::dynamic()
                .pose(rest)
                .can_sleep(false)
                .gravity_scale(0.0)
                .additional_mass_properties(MassProperties::new(
                    Vector::ZERO,
                    f.mass_kg as Real,
                    Vector::new(
                        box_inertia(half[1], half[2]) as Real,
                        box_inertia(half[0], half[2]) as Real,
                        box_inertia(half[0], half[1]) as Real,
                    ),
                )),
        );
        let fold_collider = physics.insert_collider(
            ColliderBuilder::cuboid(half[0] as Real, half[1] as Real, half[2] as Real)
                .density(0.0)
                .friction(0.0)
                .friction_combine_rule(CoefficientCombineRule::Min)
                .restitution(0.0)
                .collision_groups(InteractionGroups::new(
                    FOLD_GROUP,
                    BLADE_GROUP | LINK_GROUP,
                    InteractionTestMode::And,
                )),
            Some(fold_body),
        );
        // The skull plate beyond the fold's travel: solid to the blade,
        // sensed by the links.
        let (plate_local, plate_half) = Self::skull_plate_local(p);
        let skull_collider = physics.insert_collider(
            ColliderBuilder::cuboid(
                plate_half[0] as Real,
                plate_half[1] as Real,
                plate_half[2] as Real,
            )
            .position(gpose(&plate_local))
            .friction(0.0)
            .collision_groups(InteractionGroups::new(
                SKULL_GROUP,
                BLADE_GROUP | LINK_GROUP,
                InteractionTestMode::And,
            )),
            Some(skull_body),
        );
        let joint = PrismaticJointBuilder::new(Vector::Y).limits([0.0, f.travel_limit_m as Real]);
        let fold_joint = physics
            .insert_multibody_joint(skull_body, fold_body, joint)
            .ok_or_else(|| ArmError::Loader {
                path: self.model.path.clone(),
                message: "the fold's prismatic joint could not be created".into(),
            })?;

        self.physics = physics;
        self.link_bodies = link_bodies;
        self.arm_joint = arm_joint;
        self.dof_links = dof_links;
        self.blade_collider = blade_collider;
        self.fold_body = fold_body;
        self.fold_joint = fold_joint;
        self.fold_collider = fold_collider;
        self.skull_body = skull_body;
        self.skull_collider = skull_collider;
        self.limit_block = None;
        self.link_colliders = link_colliders;
        self.x_ref_m = 0.0;
        self.v_guarded_m_s = 0.0;
        self.last_guarded_peak_pa = 0.0;
        self.integral = self.integral_settled;
        self.time_s = 0.0;
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        self.last = self.measure(0.0, 0.0);
        Ok(())
    }

    /// The skull plate in the fold's rest frame (local Y along the
    /// retraction axis): its pose and half extents, m. It lies beyond the
    /// fold's far face at the end of its travel, 8 mm thick, 1.5 x the fold
    /// across and 1.2 x along the blade.
    fn skull_plate_local(p: &ArmParams) -> (Isometry3<f64>, [f64; 3]) {
        let size = p.fold.size_m;
        let centre = Vector3::y() * (0.5 * size[1] + p.fold.travel_limit_m + 0.004);
        (
            Isometry3::from_parts(Translation3::from(centre), UnitQuaternion::identity()),
            [0.75 * size[0], 0.004, 0.6 * size[2]],
        )
    }

    /// The skull plate in the world: its pose and half extents, m.
    pub fn skull_plate(&self) -> (Isometry3<f64>, [f64; 3]) {
        let (local, half) = Self::skull_plate_local(&self.params);
        (self.skull_pose() * local, half)
    }

    /// The first joint the resolved-rate law held at its position limit
    /// while the blade's task asked it to go on, since the reset.
    pub fn joint_limit_block(&self) -> Option<&JointLimitBlock> {
        self.limit_block.as_ref()
    }

    /// A link other than the blade inside the skull plate or the fold:
    /// `(link, "skull" | "fold")`. The blade's own contact is the fold's
    /// load, not a collision.
    pub fn link_collision(&self) -> Option<(String, &'static str)> {
        let obstacle = |h: ColliderHandle| self.physics.colliders.get(h);
        let skull = obstacle(self.skull_collider)?;
        let fold = obstacle(self.fold_collider)?;
        self.link_colliders.iter().find_map(|l| {
            let body = self.physics.bodies.get(l.body)?;
            let pose = *body.position() * l.relative;
            let hits = |c: &Collider| {
                rapier3d::parry::query::intersection_test(
                    &pose,
                    l.shape.as_ref(),
                    c.position(),
                    c.shape(),
                )
                .is_ok_and(|r| r.intersecting)
            };
            if hits(skull) {
                Some((l.link.clone(), "skull"))
            } else if l.senses_fold && hits(fold) {
                Some((l.link.clone(), "fold"))
            } else {
                None
            }
        })
    }

    /// Model the world was built from.
    pub fn model(&self) -> &ArmModel {
        &self.model
    }

    /// Parameters the world was built with.
    pub fn params(&self) -> &ArmParams {
        &self.params
    }

    /// Start-pose joint values from inverse kinematics, rad, chain order.
    pub fn start_joints_rad(&self) -> &[f64] {
        &self.q_start
    }

    /// The retraction line and held orientation.
    pub fn line(&self) -> &RetractionLine {
        &self.line
    }

    /// Joint limits of the actuated joints, chain order.
    pub fn limits(&self) -> &[JointLimits] {
        &self.limits
    }

    /// Simulated time since reset, s.
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// Deceleration of a guarded blade at contact pressure `pressure_pa` (Pa)
    /// under `guard`, m/s^2.
    pub fn guarded_deceleration_m_s2(&self, pressure_pa: f64, guard: &SubstepGuard) -> f64 {
        Self::guard_deceleration(pressure_pa, guard, self.params.fold.mass_kg)
    }

    /// The guard's deceleration at contact pressure `pressure_pa` taken as
    /// the fold's force: a fraction of it over the fold's mass, the force
    /// taken as at least a tenth of the stop pressure's.
    fn guard_deceleration(pressure_pa: f64, guard: &SubstepGuard, fold_mass_kg: f64) -> f64 {
        let f_n = pressure_pa.max(0.1 * guard.stop_pressure_pa) * guard.area_m2;
        let fraction = if pressure_pa >= Self::GUARD_GENTLE_FROM * guard.stop_pressure_pa {
            Self::GUARD_DECELERATION_FRACTION
        } else {
            Self::GUARD_FOLLOW_FRACTION
        };
        fraction * f_n / fold_mass_kg
    }

    /// The deceleration the shield may count on when a step starts at
    /// contact pressure `pressure_pa` (Pa), m/s^2: the guard's braking at
    /// the fold's own deceleration (its force is about the contact force in
    /// steady contact, and grows while the blade advances), and never more
    /// than the gentle band's, which the step may reach before the blade
    /// stops. Below a tenth of the stop pressure the force is taken as that
    /// tenth: there the blade may run on with the fold for longer, at
    /// pressures far from the limit (`tests/shield.rs` measures the worst).
    pub fn guarded_braking_bound_m_s2(&self, pressure_pa: f64, guard: &SubstepGuard) -> f64 {
        let m = self.params.fold.mass_kg;
        let gentle = Self::GUARD_GENTLE_FROM * guard.stop_pressure_pa;
        Self::guard_deceleration(pressure_pa, guard, m).min(Self::guard_deceleration(gentle, guard, m))
    }

    /// Distance (m) a guarded blade moving at its current feed-forward speed
    /// travels before it stops, braking from contact pressure `pressure_pa`
    /// (Pa) at [`ArmWorld::guarded_braking_bound_m_s2`].
    pub fn guarded_stopping_distance_m(&self, pressure_pa: f64, guard: &SubstepGuard) -> f64 {
        let v = self.v_guarded_m_s.max(0.0);
        let decel = self.guarded_braking_bound_m_s2(pressure_pa, guard);
        if v == 0.0 {
            0.0
        } else if decel > 0.0 {
            v * v / (2.0 * decel)
        } else {
            f64::INFINITY
        }
    }

    /// Physics substep, s.
    pub fn dt_s(&self) -> f64 {
        f64::from(self.physics.integration_parameters.dt)
    }

    /// The last control step's measurements.
    pub fn sensing(&self) -> &Sensing {
        &self.last
    }

    /// Measured joint positions (rad or m) and rates (rad/s or m/s), chain order.
    pub fn joint_state(&self) -> (Vec<f64>, Vec<f64>) {
        let n = self.dof_links.len();
        let (mut q, mut qd) = (Vec::with_capacity(n), Vec::with_capacity(n));
        if let Some((mb, _)) = self.physics.multibody_joints.get(self.arm_joint) {
            for (&id, &pris) in self.dof_links.iter().zip(&self.dof_prismatic) {
                if let Some(l) = mb.link(id) {
                    q.push(f64::from(l.joint.coords()[if pris { 0 } else { 3 }]));
                    qd.push(f64::from(mb.joint_velocity(l)[0]));
                }
            }
        }
        (q, qd)
    }

    /// Forward kinematics at the measured joints.
    pub fn chain_state(&self) -> ChainState {
        self.model.chain.evaluate(&self.joint_state().0)
    }

    /// One control step at commanded blade speed `v_m_s` along the axis.
    pub fn step_blade_velocity(&mut self, v_m_s: f64, tissue: &mut dyn TissueLoad) -> Sensing {
        self.step_guarded(v_m_s, tissue, None).0
    }

    /// One control step at commanded blade speed `v_m_s` along the axis,
    /// under the safety shield's substep `guard` (if any): the position
    /// loop's reference never leads past the advance the shield allowed
    /// (`v_m_s Ts` from the blade's position at the start of the step), and
    /// as soon as the contact pressure of a substep reaches the guard's
    /// threshold the blade is stopped from the next substep on (an advance
    /// only; a retreat goes on). Because the contact force also accelerates
    /// the fold (its mass), the blade speeds up only as fast as the
    /// pressure headroom allows and slows down only as fast as the contact
    /// force decelerates the fold (so the fold never runs on and rebounds
    /// into the blade); it meets a fold it has left no faster than an
    /// impact of 5% of the limit (the fold may sit compressed where the blade left it). Returns the sensing and the step's true
    /// contact-pressure record over its substeps.
    pub fn step_guarded(
        &mut self,
        v_m_s: f64,
        tissue: &mut dyn TissueLoad,
        guard: Option<SubstepGuard>,
    ) -> (Sensing, SubstepRecord) {
        let dt = self.dt_s();
        let x_start = self.line.displacement_m(&self.chain_state().tool_point);
        let x_cap = x_start + v_m_s.max(0.0) * self.params.ts_s;
        let mut record = SubstepRecord::default();
        let mut v_target = v_m_s;
        let mut v = v_m_s;
        // Accelerate against the largest pressure seen lately, not the last
        // substep's: after a stop the contact swings for a few milliseconds.
        let mut contact_pa = guard.map_or(0.0, |g| {
            (self.contact_force_n().unwrap_or(0.0) / g.area_m2).max(self.last_guarded_peak_pa)
        });
        let mut step_peak_pa = 0.0_f64;
        let mut touching = guard.is_some_and(|g| contact_pa > 0.01 * g.stop_pressure_pa);
        for _ in 0..self.params.substeps {
            let q = self.joint_state().0;
            let st = self.model.chain.evaluate(&q);
            let x = self.line.displacement_m(&st.tool_point);
            let lead = self.params.control.max_lead_m;
            let prev_v = self.v_guarded_m_s;
            if let Some(g) = guard {
                if v_target > 0.0 && x >= x_cap {
                    // The shield allowed this far and no farther.
                    v_target = 0.0;
                }
                let m = self.params.fold.mass_kg;
                let prev = self.v_guarded_m_s;
                let (fold_x, fold_v) = self.fold_state();
                // Fold surface minus blade face along the axis: > 0 apart.
                let gap_m = fold_x - x;
                let close = touching || gap_m < Self::GUARD_CLOSE_M;
                // The fold's own deceleration, were it left to itself: its
                // tissue and damping force over its mass.
                let k = tissue.stiffness_n_per_m(fold_x.max(0.0));
                let follow_n = self.last.tissue_force_n + self.fold_damping_n_s_m(k) * fold_v;
                let a_follow = follow_n.max(0.0) / m;
                // What the fold presses with once the blade stops slowing: a
                // braking blade feels less than that (the fold's inertia).
                let load_pa = if touching {
                    contact_pa.max(follow_n / g.area_m2)
                } else {
                    contact_pa
                };
                v = v_target;
                if v > prev {
                    // The contact force includes the fold's inertia: speed up
                    // only as fast as the pressure headroom lets it follow.
                    let headroom_n = (g.stop_pressure_pa - load_pa).max(0.0) * g.area_m2;
                    v = v.min((prev + headroom_n / m * dt).max(prev));
                }
                if v < prev && close {
                    // Slowing down (or pulling back) faster than the fold
                    // slows by itself would leave it behind, to swing back
                    // into the blade: slow at most at a fraction of its own
                    // deceleration, gentler near the limit.
                    let fraction = if load_pa >= Self::GUARD_GENTLE_FROM * g.stop_pressure_pa {
                        Self::GUARD_DECELERATION_FRACTION
                    } else {
                        Self::GUARD_FOLLOW_FRACTION
                    };
                    v = v.max(prev - fraction * a_follow * dt);
                }
                // Meet the fold (wherever it is going, whatever its state) at
                // a closing speed no faster than an impact of 5% of the
                // limit in one substep; a gap allows more while it lasts,
                // closed over two substeps at most.
                let v_impact = Self::GUARD_IMPACT_FRACTION * g.stop_pressure_pa * g.area_m2 * dt / m;
                let headroom = if touching {
                    (g.stop_pressure_pa - load_pa).max(0.0) * g.area_m2 / m * dt
                } else {
                    0.0
                };
                v = v.min(fold_v + v_impact + headroom + gap_m.max(0.0) / (2.0 * dt));
                self.v_guarded_m_s = v;
            }
            // A diverged world (non-finite x) keeps its reference; the
            // environment reports the non-finite reading as a fault.
            let advanced = self.x_ref_m + v * dt;
            self.x_ref_m = if x.is_finite() && advanced.is_finite() {
                advanced.clamp(x - lead, x + lead)
            } else {
                self.x_ref_m
            };
            if guard.is_some() && v_m_s >= 0.0 {
                // Never lead past the allowed advance, and never pull a blade
                // that slowed down past it back (that would be closing again).
                self.x_ref_m = self.x_ref_m.min(x_cap.max(x));
            }
            if guard.is_some() && (!touching || v != v_target) && x.is_finite() {
                // While the guard shapes the speed (or the blade is apart
                // from the fold) the position loop must not add a catch-up
                // of its own: the blade moves at the guarded speed.
                self.x_ref_m = self.x_ref_m.min(x + v * dt);
            }
            if guard.is_some() && v_m_s >= 0.0 && v > 0.0 && x.is_finite() {
                // Advancing: the position loop may slow the blade, never
                // turn it back (a blade that led its reference while braking
                // with the fold would otherwise be pulled back to it).
                self.x_ref_m = self.x_ref_m.max(x - v / self.params.control.k_axis_1_s);
            }
            if guard.is_some() && v_m_s >= 0.0 && prev_v > 0.0 && v <= 0.0 && x.is_finite() {
                // Come to rest (by the command, the shield's allowance or the
                // guard) without a retreat: hold where the blade stopped,
                // never pull it back to a reference it ran past while
                // braking with the fold (that would be closing again).
                self.x_ref_m = self.x_ref_m.max(x);
            }
            let command = resolved_rate(
                &st,
                &q,
                &self.line,
                &self.limits,
                v,
                self.x_ref_m,
                &self.params.control,
                &mut self.integral,
                dt,
            );
            if let (Some((i, q, limit)), None) = (command.blocked, &self.limit_block) {
                self.limit_block = Some(JointLimitBlock {
                    joint: self.model.joint_names().get(i).cloned().unwrap_or_default(),
                    position: q,
                    limit,
                });
            }
            self.substep(&command.qdot, tissue);
            if let Some(g) = guard {
                let force = self.contact_force_n();
                let p = force.unwrap_or(0.0) / g.area_m2;
                // Pressing, not merely within the contact's reach: a blade
                // that has left the fold meets it again at the impact speed.
                touching = p > 0.01 * g.stop_pressure_pa;
                step_peak_pa = step_peak_pa.max(p);
                contact_pa = p;
                record.peak_pressure_pa = record.peak_pressure_pa.max(p);
                record.breaches += u32::from(p > g.pressure_limit_pa);
                // The fold's own force counts too: a braking blade feels
                // less than the fold will press with once it has stopped.
                let fold_pa = if touching {
                    let (fold_x, fold_v) = self.fold_state();
                    let c = self.fold_damping_n_s_m(tissue.stiffness_n_per_m(fold_x.max(0.0)));
                    (self.last.tissue_force_n + c * fold_v) / g.area_m2
                } else {
                    0.0
                };
                if v_target > 0.0 && p.max(fold_pa) >= g.stop_pressure_pa {
                    // Stop the blade: no more advance in this step (it
                    // decelerates as fast as the fold can follow, about a
                    // millisecond from v_max at the limit).
                    v_target = 0.0;
                    record.stopped = true;
                }
            }
        }
        if guard.is_some() {
            self.last_guarded_peak_pa = if record.stopped {
                record.peak_pressure_pa
            } else {
                0.0
            };
        }
        self.last = self.measure_after_step();
        (self.last, record)
    }

    /// One control step with joint-rate targets (rad/s or m/s, chain order),
    /// clamped to the URDF velocity limits; for tests of the arm itself.
    pub fn step_joint_rates(&mut self, qdot: &[f64], tissue: &mut dyn TissueLoad) -> Sensing {
        let qdot: Vec<f64> = qdot
            .iter()
            .zip(&self.limits)
            .map(|(v, l)| v.clamp(-l.velocity, l.velocity))
            .collect();
        for _ in 0..self.params.substeps {
            self.substep(&qdot, tissue);
        }
        let x = self.line.displacement_m(&self.chain_state().tool_point);
        self.x_ref_m = x;
        self.integral = RateIntegral::default();
        self.last = self.measure_after_step();
        self.last
    }

    fn substep(&mut self, qdot: &[f64], tissue: &mut dyn TissueLoad) {
        let dt = self.dt_s();
        let axis = self.line.axis.into_inner();
        // Tissue law plus damping on the fold, along -axis.
        let (fold_x, fold_v) = self.fold_state();
        let f_tissue = tissue.advance(fold_x.max(0.0), dt);
        let c = self.fold_damping_n_s_m(tissue.stiffness_n_per_m(fold_x.max(0.0)));
        let f = -(f_tissue + c * fold_v);
        if let Some(b) = self.physics.bodies.get_mut(self.fold_body) {
            b.reset_forces(false);
            b.add_force(gv(axis * f), false);
        }
        if let Some((mb, _)) = self.physics.multibody_joints.get_mut(self.arm_joint) {
            for ((&id, &pris), &v) in self.dof_links.iter().zip(&self.dof_prismatic).zip(qdot) {
                if let Some(l) = mb.link_mut(id) {
                    let ax = if pris {
                        JointAxis::LinX
                    } else {
                        JointAxis::AngX
                    };
                    l.joint.data.set_motor_velocity(
                        ax,
                        v as Real,
                        self.params.motor_damping as Real,
                    );
                }
            }
        }
        self.physics.step();
        self.last.tissue_force_n = f_tissue;
        self.last.fold_damping_force_n = c * fold_v;
        self.time_s += dt;
    }

    /// The fold's viscous damping at tangent stiffness `k_n_per_m` (N/m),
    /// N s/m: `loss_tangent * sqrt(k m)` plus the constant term.
    pub fn fold_damping_n_s_m(&self, k_n_per_m: f64) -> f64 {
        let f = &self.params.fold;
        f.loss_tangent * (k_n_per_m.max(0.0) * f.mass_kg).sqrt() + f.damping_n_s_m
    }

    /// The fold's displacement (m) and velocity (m/s) along the retraction axis.
    pub fn fold_state(&self) -> (f64, f64) {
        let axis = self.line.axis.into_inner();
        self.physics
            .bodies
            .get(self.fold_body)
            .map_or((0.0, 0.0), |b| {
                let d = from_gv(b.translation()) - self.fold_rest.translation.vector;
                (axis.dot(&d), axis.dot(&from_gv(b.linvel())))
            })
    }

    /// Contact force on the fold along the axis from the last substep, N.
    fn contact_force_n(&self) -> Option<f64> {
        let pair = self
            .physics
            .narrow_phase
            .contact_pair(self.blade_collider, self.fold_collider)?;
        if !pair.has_any_active_contact() {
            return None;
        }
        // Manifold normals point from collider1 to collider2; the impulse pushes
        // collider2 along them.
        let sign = if pair.collider1 == self.blade_collider {
            1.0
        } else {
            -1.0
        };
        let impulse = from_gv(pair.total_impulse()) * sign;
        Some(self.line.axis.dot(&impulse) / self.dt_s())
    }

    /// Contact force on the fold along the axis (N) and mean contact point, from the last substep.
    fn contact(&self) -> Option<(f64, [f64; 3])> {
        let force = self.contact_force_n()?;
        let pair = self
            .physics
            .narrow_phase
            .contact_pair(self.blade_collider, self.fold_collider)?;
        let (mut sum, mut n) = (Vector3::zeros(), 0.0);
        for m in pair.manifolds() {
            for c in &m.data.solver_contacts {
                let (p1, p2) = m.data.solver_contact_world_points(c, &self.physics.bodies);
                sum += (from_gv(p1) + from_gv(p2)) * 0.5;
                n += 1.0;
            }
        }
        let point = if n > 0.0 {
            sum / n
        } else {
            self.chain_state().tool_point.coords
        };
        Some((force, [point.x, point.y, point.z]))
    }

    fn measure_after_step(&mut self) -> Sensing {
        let (fn_, pn) = (
            self.params.sensor.force_noise_n,
            self.params.sensor.position_noise_m,
        );
        let mut draw = |sd: f64| crate::tissue::truncated_normal(&mut self.rng, sd);
        let (nx, nf) = (draw(pn), draw(fn_));
        let (tissue, damping) = (self.last.tissue_force_n, self.last.fold_damping_force_n);
        let mut s = self.measure(nx, nf);
        s.tissue_force_n = tissue;
        s.fold_damping_force_n = damping;
        s
    }

    fn measure(&self, noise_x: f64, noise_f: f64) -> Sensing {
        let st = self.chain_state();
        let x = self.line.displacement_m(&st.tool_point);
        let contact = self.contact();
        let (force, point) =
            contact.unwrap_or((0.0, [st.tool_point.x, st.tool_point.y, st.tool_point.z]));
        Sensing {
            x_m: x + noise_x,
            force_n: force + noise_f,
            x_true_m: x,
            force_true_n: force,
            fold_x_m: self.fold_state().0,
            tissue_force_n: 0.0,
            fold_damping_force_n: 0.0,
            lateral_m: self.line.lateral_m(&st.tool_point),
            angle_error_rad: self.line.angle_error_rad(&st.tool_link_pose.rotation),
            contact_point_m: point,
            in_contact: contact.is_some(),
        }
    }

    /// World pose of every arm link (URDF names), for a recorder.
    pub fn link_poses(&self) -> Vec<LinkPose> {
        self.link_bodies
            .iter()
            .filter_map(|(name, h)| {
                let b = self.physics.bodies.get(*h)?;
                let t = b.translation();
                let r = b.rotation();
                Some((name.clone(), [t.x, t.y, t.z], [r.x, r.y, r.z, r.w]))
            })
            .collect()
    }

    /// World pose of the fold body and the edge lengths of its box, for a recorder.
    pub fn fold_pose(&self) -> (Isometry3<f64>, [f64; 3]) {
        let pose = self
            .physics
            .bodies
            .get(self.fold_body)
            .map_or(self.fold_rest, |b| iso_of(b.position()));
        (pose, self.params.fold.size_m)
    }

    /// World pose of the skull anchor (the fold's rest pose).
    pub fn skull_pose(&self) -> Isometry3<f64> {
        self.physics
            .bodies
            .get(self.skull_body)
            .map_or(self.fold_rest, |b| iso_of(b.position()))
    }
}

fn iso_of(p: &Pose) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(
            p.translation.x as f64,
            p.translation.y as f64,
            p.translation.z as f64,
        ),
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            p.rotation.w as f64,
            p.rotation.x as f64,
            p.rotation.y as f64,
            p.rotation.z as f64,
        )),
    )
}

/// Finite and above zero (NaN is not).
fn positive(x: f64) -> bool {
    x.is_finite() && x > 0.0
}

fn validate_params(model: &ArmModel, p: &ArmParams) -> Result<(), ArmError> {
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
