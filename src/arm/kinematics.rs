//! Forward kinematics, the blade-point Jacobian and damped-least-squares inverse
//! kinematics of a serial chain, in `f64` and independent of the physics engine.
//!
//! The physics engine integrates the joints; this module turns measured joint
//! values into the blade pose, as a robot controller would from its encoders.

use nalgebra::{
    DMatrix, DVector, Isometry3, Matrix3, Point3, Translation3, Unit, UnitQuaternion, Vector3,
    Vector6,
};

use crate::error::ArmError;

/// How a joint moves its child link.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum JointMotion {
    /// Rigid connection.
    Fixed,
    /// Rotation about a unit axis in the joint frame, rad.
    Revolute(Unit<Vector3<f64>>),
    /// Translation along a unit axis in the joint frame, m.
    Prismatic(Unit<Vector3<f64>>),
}

/// Position, velocity and effort limits of one actuated joint (URDF `<limit>`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointLimits {
    /// Lower position limit, rad (revolute) or m (prismatic).
    pub lower: f64,
    /// Upper position limit, rad or m.
    pub upper: f64,
    /// Speed limit, rad/s or m/s.
    pub velocity: f64,
    /// Torque or force limit, N m or N.
    pub effort: f64,
}

/// One joint of the chain from the root link to the blade.
#[derive(Clone, Debug, PartialEq)]
pub struct Segment {
    /// URDF joint name.
    pub joint: String,
    /// URDF name of the link this joint moves.
    pub child_link: String,
    /// Joint frame in the parent link frame (URDF `<origin>`).
    pub origin: Isometry3<f64>,
    /// Joint type and axis.
    pub motion: JointMotion,
    /// Limits (meaningful for actuated joints only).
    pub limits: JointLimits,
}

impl Segment {
    /// Whether this joint has a degree of freedom.
    pub(crate) fn is_actuated(&self) -> bool {
        !matches!(self.motion, JointMotion::Fixed)
    }
}

/// A serial chain from a root link to a tool point on the last link.
#[derive(Clone, Debug, PartialEq)]
pub struct Chain {
    /// URDF name of the root link.
    pub root_link: String,
    /// Pose of the root link in the world.
    pub root_pose: Isometry3<f64>,
    /// Joints from the root outwards; the last child is the tool link.
    pub segments: Vec<Segment>,
    /// Tool point in the last link's frame, m (the blade face centre).
    pub tool_point: Point3<f64>,
}

/// Pose of the tool point plus the per-joint data the Jacobian needs.
#[derive(Clone, Debug)]
pub struct ChainState {
    /// World pose of every segment's child link frame, in segment order.
    pub link_poses: Vec<Isometry3<f64>>,
    /// World pose of the last link frame.
    pub tool_link_pose: Isometry3<f64>,
    /// World position of the tool point, m.
    pub tool_point: Point3<f64>,
    /// Jacobian at the tool point: rows 0-2 linear velocity (m/s per unit joint
    /// rate), rows 3-5 angular velocity (rad/s), one column per actuated joint.
    pub jacobian: DMatrix<f64>,
}

impl Chain {
    /// Number of actuated joints.
    pub fn dof(&self) -> usize {
        self.segments.iter().filter(|s| s.is_actuated()).count()
    }

    /// The actuated joints, in chain order.
    pub(crate) fn actuated(&self) -> impl Iterator<Item = &Segment> {
        self.segments.iter().filter(|s| s.is_actuated())
    }

    /// Forward kinematics and tool-point Jacobian at joint values `q` (one per
    /// actuated joint, rad or m).
    pub fn evaluate(&self, q: &[f64]) -> ChainState {
        let n = self.dof();
        assert_eq!(q.len(), n, "one joint value per actuated joint");
        let mut pose = self.root_pose;
        let mut link_poses = Vec::with_capacity(self.segments.len());
        // World axis and origin of each actuated joint, for the Jacobian columns.
        let mut axes = Vec::with_capacity(n);
        let mut qi = 0;
        for seg in &self.segments {
            pose *= seg.origin;
            match seg.motion {
                JointMotion::Fixed => {}
                JointMotion::Revolute(axis) => {
                    axes.push((
                        true,
                        pose.rotation * axis.into_inner(),
                        pose.translation.vector,
                    ));
                    pose *= UnitQuaternion::from_axis_angle(&axis, q[qi]);
                    qi += 1;
                }
                JointMotion::Prismatic(axis) => {
                    axes.push((
                        false,
                        pose.rotation * axis.into_inner(),
                        pose.translation.vector,
                    ));
                    pose *= Translation3::from(axis.into_inner() * q[qi]);
                    qi += 1;
                }
            }
            link_poses.push(pose);
        }
        let tool_point = pose * self.tool_point;
        let mut jacobian = DMatrix::zeros(6, n);
        for (i, (revolute, z, o)) in axes.iter().enumerate() {
            let (lin, ang) = if *revolute {
                (z.cross(&(tool_point.coords - o)), *z)
            } else {
                (*z, Vector3::zeros())
            };
            jacobian.fixed_view_mut::<3, 1>(0, i).copy_from(&lin);
            jacobian.fixed_view_mut::<3, 1>(3, i).copy_from(&ang);
        }
        ChainState {
            link_poses,
            tool_link_pose: pose,
            tool_point,
            jacobian,
        }
    }

    /// Joint limits of the actuated joints, in chain order.
    pub fn limits(&self) -> Vec<JointLimits> {
        self.actuated().map(|s| s.limits).collect()
    }
}

/// Rotation vector (axis times angle, rad) taking `from` to `to`, both world frames.
pub(crate) fn rotation_error(to: &UnitQuaternion<f64>, from: &UnitQuaternion<f64>) -> Vector3<f64> {
    (to * from.inverse()).scaled_axis()
}

/// Joint rates realising a tool twist by damped least squares,
/// `qdot = J^T (J J^T + damping^2 I)^-1 twist`.
///
/// `twist` is `[v (m/s); w (rad/s)]` at the tool point. The damping (in the
/// Jacobian's mixed units, effectively metres) only matters near singularities,
/// where it trades tracking accuracy for bounded joint rates.
pub(crate) fn dls_rates(
    jacobian: &DMatrix<f64>,
    twist: &Vector6<f64>,
    damping: f64,
) -> DVector<f64> {
    let jjt = jacobian * jacobian.transpose() + DMatrix::identity(6, 6) * (damping * damping);
    let y = match jjt.clone().cholesky() {
        Some(c) => c.solve(&DVector::from_column_slice(twist.as_slice())),
        // J J^T + d^2 I is positive definite for d > 0; with d = 0 at an exact
        // singularity fall back to the pseudo-inverse.
        None => jjt
            .pseudo_inverse(1e-12)
            .map(|p| p * DVector::from_column_slice(twist.as_slice()))
            .unwrap_or_else(|_| DVector::zeros(6)),
    };
    jacobian.transpose() * y
}

/// Settings of the damped-least-squares inverse kinematics.
#[derive(Clone, Copy, Debug)]
pub struct IkSettings {
    /// Maximum iterations.
    pub max_iterations: usize,
    /// Position tolerance, m.
    pub tolerance_m: f64,
    /// Orientation tolerance, rad.
    pub tolerance_rad: f64,
    /// Damping of the least-squares step (see `dls_rates`).
    pub damping: f64,
}

impl Default for IkSettings {
    fn default() -> Self {
        Self {
            max_iterations: 500,
            tolerance_m: 1e-9,
            tolerance_rad: 1e-9,
            damping: 1e-3,
        }
    }
}

/// Joint values placing the tool point at `target_point` with the tool link at
/// orientation `target_rotation`, starting from `seed`, within joint limits.
pub(crate) fn solve_ik(
    chain: &Chain,
    target_point: &Point3<f64>,
    target_rotation: &UnitQuaternion<f64>,
    seed: &[f64],
    settings: &IkSettings,
) -> Result<Vec<f64>, ArmError> {
    let limits = chain.limits();
    let mut q: Vec<f64> = seed
        .iter()
        .zip(&limits)
        .map(|(v, l)| v.clamp(l.lower, l.upper))
        .collect();
    let (mut ep, mut er) = (f64::INFINITY, f64::INFINITY);
    for it in 0..settings.max_iterations {
        let st = chain.evaluate(&q);
        let dp = target_point - st.tool_point;
        let dr = rotation_error(target_rotation, &st.tool_link_pose.rotation);
        ep = dp.norm();
        er = dr.norm();
        if ep < settings.tolerance_m && er < settings.tolerance_rad {
            return Ok(q);
        }
        let e = Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z);
        // Large first steps can leap across joint limits: cap the step norm.
        let mut dq = dls_rates(&st.jacobian, &e, settings.damping);
        let norm = dq.norm();
        if norm > 0.5 {
            dq *= 0.5 / norm;
        }
        for ((qi, d), l) in q.iter_mut().zip(dq.iter()).zip(&limits) {
            *qi = (*qi + d).clamp(l.lower, l.upper);
        }
        if it + 1 == settings.max_iterations {
            break;
        }
    }
    Err(ArmError::Unreachable {
        target_m: [target_point.x, target_point.y, target_point.z],
        position_error_m: ep,
        angle_error_rad: er,
        iterations: settings.max_iterations,
    })
}

/// Rotation whose columns are the given orthonormal frame axes.
pub(crate) fn rotation_from_axes(
    x: Vector3<f64>,
    y: Vector3<f64>,
    z: Vector3<f64>,
) -> UnitQuaternion<f64> {
    UnitQuaternion::from_matrix(&Matrix3::from_columns(&[x, y, z]))
}
