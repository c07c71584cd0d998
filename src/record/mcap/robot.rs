//! The robot on the wire: the retraction axis, the links' frames and the joints `measured_js` reports.

use crate::arm::kinematics::JointMotion;
use crate::arm::ArmWorld;
use crate::record::layout::Frame;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use std::collections::HashMap;

/// One actuated URDF joint, for `measured_js`: how its position follows
/// from the poses of the links either side of it.
#[derive(Clone, Debug, PartialEq)]
pub struct JointSpec {
    /// URDF joint name.
    pub name: String,
    /// The link it hangs from.
    pub parent_link: String,
    /// The link it moves.
    pub child_link: String,
    /// Joint frame in the parent link frame (URDF `<origin>`).
    pub origin: Isometry3<f64>,
    /// Revolute or prismatic, and the axis in the joint frame.
    pub motion: JointMotion,
}

/// What is the same for every episode of a file: the retraction line the
/// blade moves along, the blade's held orientation, and the arm's joints.
#[derive(Clone, Debug, PartialEq)]
pub struct McapLayout {
    /// The blade's face centre at `x = 0`, world, m.
    pub origin_m: [f64; 3],
    /// The retraction axis, world, unit.
    pub axis: [f64; 3],
    /// The blade's held orientation, world, unit quaternion `[x, y, z, w]`.
    pub rotation_xyzw: [f64; 4],
    /// The actuated joints, chain order (empty: no `measured_js`).
    pub joints: Vec<JointSpec>,
    /// Pose of the chain's root link in the world, for a root link that
    /// the frames do not carry.
    pub root: Option<(String, Isometry3<f64>)>,
}

impl McapLayout {
    /// The kinematic model's: the blade's face at the world origin moving
    /// along +X, square, no joints.
    pub fn kinematic() -> Self {
        Self {
            origin_m: [0.0; 3],
            axis: [1.0, 0.0, 0.0],
            rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
            joints: Vec::new(),
            root: None,
        }
    }

    /// The arm co-simulation's: its retraction line, the blade orientation
    /// `world` holds now (square unless a tilt is held), and its URDF
    /// chain's actuated joints.
    pub fn arm(world: &ArmWorld) -> Self {
        let line = world.line();
        let chain = &world.model().chain;
        let q = line.rotation.quaternion();
        let mut parent = chain.root_link.clone();
        let mut joints = Vec::new();
        for s in &chain.segments {
            if s.is_actuated() {
                joints.push(JointSpec {
                    name: s.joint.clone(),
                    parent_link: parent.clone(),
                    child_link: s.child_link.clone(),
                    origin: s.origin,
                    motion: s.motion,
                });
            }
            // After a fixed joint the next one hangs from its child, whose
            // pose the frames carry as well.
            parent = s.child_link.clone();
        }
        Self {
            origin_m: line.origin.coords.into(),
            axis: line.axis.into_inner().into(),
            rotation_xyzw: [q.i, q.j, q.k, q.w],
            joints,
            root: Some((chain.root_link.clone(), chain.root_pose)),
        }
    }

    /// The joints' positions (rad or m, [`McapLayout::joints`] order) that
    /// `frame`'s link poses imply; `None` when a link is missing.
    pub fn joint_positions(&self, frame: &Frame) -> Option<Vec<f64>> {
        let poses: HashMap<&str, Isometry3<f64>> = frame
            .links
            .iter()
            .map(|l| {
                let t = l.translation_m.map(f64::from);
                let [x, y, z, w] = l.rotation_xyzw.map(f64::from);
                let r = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
                (
                    l.link.as_str(),
                    Isometry3::from_parts(Translation3::new(t[0], t[1], t[2]), r),
                )
            })
            .collect();
        let pose = |link: &str| {
            poses.get(link).copied().or_else(|| {
                self.root
                    .as_ref()
                    .filter(|(root, _)| root == link)
                    .map(|(_, p)| *p)
            })
        };
        self.joints
            .iter()
            .map(|j| {
                let rel = (pose(&j.parent_link)? * j.origin).inverse() * pose(&j.child_link)?;
                Some(match &j.motion {
                    JointMotion::Revolute(axis) => {
                        let q = rel.rotation.quaternion();
                        let angle = 2.0 * q.imag().dot(&axis.into_inner()).atan2(q.w);
                        // Into (-pi, pi].
                        if angle > std::f64::consts::PI {
                            angle - 2.0 * std::f64::consts::PI
                        } else if angle <= -std::f64::consts::PI {
                            angle + 2.0 * std::f64::consts::PI
                        } else {
                            angle
                        }
                    }
                    JointMotion::Prismatic(axis) => rel.translation.vector.dot(&axis.into_inner()),
                    JointMotion::Fixed => 0.0,
                })
            })
            .collect()
    }

    pub(super) fn along_axis(&self, v: f64) -> [f64; 3] {
        self.axis.map(|a| a * v)
    }
}
