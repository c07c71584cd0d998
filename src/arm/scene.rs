//! Building the scene: the URDF arm as a rapier multibody, the skull, the
//! fold on its prismatic joint and their colliders, and the poses a
//! recorder draws.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;
use rapier3d_urdf::UrdfMultibodyOptions;

use super::kinematics::JointMotion;
use super::model::BLADE_LINK;
use super::params::ArmParams;
use super::world::*;
use crate::error::ArmError;

impl ArmWorld {
    pub(super) fn rebuild(&mut self, seed: u64) -> Result<(), ArmError> {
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
    pub(super) fn skull_plate_local(p: &ArmParams) -> (Isometry3<f64>, [f64; 3]) {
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
    pub(crate) fn skull_pose(&self) -> Isometry3<f64> {
        self.physics
            .bodies
            .get(self.skull_body)
            .map_or(self.fold_rest, |b| iso_of(b.position()))
    }
}
