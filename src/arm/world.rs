//! The co-simulation world: the URDF arm as a rapier multibody, a tissue fold on
//! a prismatic joint anchored to a fixed skull, and the blade-fold contact.

use std::path::Path;

use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;
use rapier3d_urdf::{UrdfLoaderOptions, UrdfRobot};

use super::control::{RateIntegral, RetractionLine};
use super::kinematics::{
    rotation_from_axes, solve_ik, ChainState, IkSettings, JointLimits, JointMotion,
};
use super::model::ArmModel;
use super::params::{validate_params, ArmParams};
use super::{NoTissue, Sensing, TissueLoad};
use crate::error::ArmError;

/// One link's world pose for a recorder: URDF name, translation (m), quaternion (x, y, z, w).
pub type LinkPose = (String, [f32; 3], [f32; 4]);

/// The co-simulation world.
pub struct ArmWorld {
    pub(super) model: ArmModel,
    pub(super) params: ArmParams,
    pub(super) template: UrdfRobot,
    pub(super) physics: PhysicsWorld,
    pub(super) link_bodies: Vec<(String, RigidBodyHandle)>,
    pub(super) arm_joint: MultibodyJointHandle,
    pub(super) dof_links: Vec<usize>,
    pub(super) dof_prismatic: Vec<bool>,
    pub(super) limits: Vec<JointLimits>,
    pub(super) blade_collider: ColliderHandle,
    pub(super) fold_body: RigidBodyHandle,
    pub(super) fold_joint: MultibodyJointHandle,
    pub(super) fold_collider: ColliderHandle,
    pub(super) skull_body: RigidBodyHandle,
    pub(super) skull_collider: ColliderHandle,
    /// The first joint the controller held at its limit since the reset.
    pub(super) limit_block: Option<JointLimitBlock>,
    /// Every link collision shape but the blade's, tested against the
    /// skull and the fold at each control step ([`ArmWorld::link_collision`]).
    pub(super) link_colliders: Vec<LinkShape>,
    pub(super) fold_rest: Isometry3<f64>,
    pub(super) line: RetractionLine,
    /// The blade link orientation with the blade face square to the axis
    /// (world): [`RetractionLine::rotation`] before any commanded tilt.
    pub(super) untilted: UnitQuaternion<f64>,
    /// The blade's length direction, tip-wards (world, unit, normal to the
    /// axis).
    pub(super) blade_dir: Unit<Vector3<f64>>,
    pub(super) q_start: Vec<f64>,
    pub(super) q_settled: Vec<f64>,
    pub(super) integral_settled: RateIntegral,
    pub(super) x_ref_m: f64,
    /// Feed-forward blade speed of the last guarded substep, m/s.
    pub(super) v_guarded_m_s: f64,
    /// Largest contact pressure of the last guarded step, Pa.
    pub(super) last_guarded_peak_pa: f64,
    pub(super) integral: RateIntegral,
    pub(super) time_s: f64,
    pub(super) last: Sensing,
    pub(super) rng: ChaCha8Rng,
}

/// A link's collision shape, tested against the skull and the fold.
#[derive(Clone)]
pub(super) struct LinkShape {
    pub(super) link: String,
    pub(super) body: RigidBodyHandle,
    pub(super) shape: SharedShape,
    /// The shape's pose in its body's frame.
    pub(super) relative: Pose,
    /// False for the instrument (the blade's shaft): only the skull counts.
    pub(super) senses_fold: bool,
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
pub(super) const BLADE_GROUP: Group = Group::GROUP_1;
pub(super) const FOLD_GROUP: Group = Group::GROUP_2;
pub(super) const LINK_GROUP: Group = Group::GROUP_3;
pub(super) const SKULL_GROUP: Group = Group::GROUP_4;

pub(super) fn v3(a: [f64; 3]) -> Vector3<f64> {
    Vector3::new(a[0], a[1], a[2])
}

pub(super) fn gv(v: Vector3<f64>) -> Vector {
    Vector::new(v.x as Real, v.y as Real, v.z as Real)
}

pub(super) fn gpose(iso: &Isometry3<f64>) -> Pose {
    let q = iso.rotation.quaternion();
    Pose::from_parts(
        gv(iso.translation.vector),
        Rotation::from_xyzw(q.i as Real, q.j as Real, q.k as Real, q.w as Real).normalize(),
    )
}

pub(super) fn from_gv(v: Vector) -> Vector3<f64> {
    Vector3::new(v.x as f64, v.y as f64, v.z as f64)
}

impl ArmWorld {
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
            untilted: rotation,
            blade_dir: dir,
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
        self.line.rotation = self.untilted;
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

    /// Physics substep, s.
    pub fn dt_s(&self) -> f64 {
        f64::from(self.physics.integration_parameters.dt)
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

    /// The blade's tilt from its actual pose, in the contact map's
    /// convention ([`crate::pressure_map::BladePose`]), rad: about the
    /// across axis (positive: the tip end, along the blade direction,
    /// deeper) and about the blade's length (positive: the edge on
    /// `axis x direction` deeper).
    pub fn blade_tilt_rad(&self) -> (f64, f64) {
        let rotation = self.chain_state().tool_link_pose.rotation;
        self.tilt_of(&rotation)
    }

    /// The tilt held by the orientation loop, rad (as
    /// [`ArmWorld::blade_tilt_rad`]).
    pub fn held_tilt_rad(&self) -> (f64, f64) {
        self.tilt_of(&self.line.rotation)
    }

    fn tilt_of(&self, rotation: &UnitQuaternion<f64>) -> (f64, f64) {
        let n = rotation * self.model.blade_normal.into_inner();
        let axis = self.line.axis.into_inner();
        let dir = self.blade_dir.into_inner();
        let u = axis.cross(&dir);
        let along = (-n.dot(&dir)).atan2(n.dot(&axis));
        let across = (-n.dot(&u)).atan2(n.dot(&axis));
        (along, across)
    }

    /// Hold the blade tilted by `along_rad` and `across_rad` (rad, the
    /// contact map's convention) about its face centre, the retraction line
    /// unchanged, from the next step until the next reset (which holds it
    /// square again): the orientation loop of the resolved-rate law tracks
    /// it, as it tracks the line. Command it with the blade in the fold: at
    /// rest the fold's surface passes through the face centre, so a blade
    /// tilted there has its tip end already in the tissue.
    pub fn set_blade_tilt_rad(&mut self, along_rad: f64, across_rad: f64) {
        let axis = self.line.axis;
        let u = Unit::new_normalize(axis.cross(&self.blade_dir));
        // About u by -along turns the normal towards -dir (the tip deeper);
        // about the blade direction by +across turns it towards -u.
        let tilt = UnitQuaternion::from_axis_angle(&self.blade_dir, across_rad)
            * UnitQuaternion::from_axis_angle(&u, -along_rad);
        self.line.rotation = tilt * self.untilted;
    }

    /// Forward kinematics at the measured joints.
    pub(crate) fn chain_state(&self) -> ChainState {
        self.model.chain.evaluate(&self.joint_state().0)
    }

    /// One control step at commanded blade speed `v_m_s` along the axis.
    pub fn step_blade_velocity(&mut self, v_m_s: f64, tissue: &mut dyn TissueLoad) -> Sensing {
        self.step_guarded(v_m_s, tissue, None).0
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

    pub(super) fn substep(&mut self, qdot: &[f64], tissue: &mut dyn TissueLoad) {
        let dt = self.dt_s();
        let axis = self.line.axis.into_inner();
        // Tissue law plus damping on the fold, along -axis.
        let (fold_x, _, damping_n) = self.fold_now(tissue);
        let f_tissue = tissue.advance(fold_x.max(0.0), dt);
        let f = -(f_tissue + damping_n);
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
        self.last.fold_damping_force_n = damping_n;
        self.time_s += dt;
    }
}

pub(super) fn iso_of(p: &Pose) -> Isometry3<f64> {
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
