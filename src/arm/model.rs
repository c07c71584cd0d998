//! Loading and validating the arm's URDF: the chain to the blade, its limits,
//! masses and the blade's contact face.

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Matrix3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use rapier3d_urdf::urdf_rs;

use super::kinematics::{Chain, JointLimits, JointMotion, Segment};
use crate::error::ArmError;

/// Name of the link the controller drives (the retractor blade).
pub const BLADE_LINK: &str = "blade";

/// Path of the project's arm description, for tools that load it themselves
/// (the rerun URDF loader, `urdf-info`).
pub const DEFAULT_URDF_PATH: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/urdf/retractor_arm.urdf");

/// The project's arm description, embedded so the binary runs from anywhere.
pub const DEFAULT_URDF: &str = include_str!("../../urdf/retractor_arm.urdf");

/// A validated arm: the parsed URDF plus the serial chain from its root to the blade.
#[derive(Clone, Debug)]
pub struct ArmModel {
    /// File the model came from (used in messages and by external loaders).
    pub path: PathBuf,
    /// The parsed URDF, links and joints in file order.
    pub robot: urdf_rs::Robot,
    /// The chain from the root link to the blade; its tool point is the blade face centre.
    pub chain: Chain,
    /// Outward normal of the blade's contact face, in the blade link frame.
    pub blade_normal: Unit<Vector3<f64>>,
    /// Pose of the blade plate (its collision box) in the blade link frame.
    pub blade_box_pose: Isometry3<f64>,
    /// Full edge lengths of the blade plate, m.
    pub blade_size_m: [f64; 3],
}

impl ArmModel {
    /// Reads, parses and validates a URDF file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ArmError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| ArmError::UrdfRead {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_urdf_str(&text, path)
    }

    /// The project's own arm (`urdf/retractor_arm.urdf`, embedded at build time).
    pub fn default_arm() -> Self {
        match Self::from_urdf_str(DEFAULT_URDF, Path::new(DEFAULT_URDF_PATH)) {
            Ok(m) => m,
            // The embedded file is checked by the test suite; failing here is a build defect.
            Err(e) => unreachable!("embedded arm URDF is invalid: {e}"),
        }
    }

    /// Parses and validates URDF text; `path` names it in errors.
    pub fn from_urdf_str(text: &str, path: &Path) -> Result<Self, ArmError> {
        let path_buf = path.to_path_buf();
        let robot = urdf_rs::read_from_string(text).map_err(|e| ArmError::UrdfParse {
            path: path_buf.clone(),
            message: e.to_string(),
        })?;
        validate_numbers(&robot, path)?;
        validate_joints(&robot, path)?;
        validate_links(&robot, path)?;
        let (chain, blade_normal, blade_box_pose, blade_size_m) = build_chain(&robot, path)?;
        Ok(Self {
            path: path_buf,
            robot,
            chain,
            blade_normal,
            blade_box_pose,
            blade_size_m,
        })
    }

    /// Names of the actuated joints, chain order.
    pub fn joint_names(&self) -> Vec<String> {
        self.chain.actuated().map(|s| s.joint.clone()).collect()
    }

    /// Mass of a link, kg (0 for an unknown name).
    pub(crate) fn link_mass_kg(&self, link: &str) -> f64 {
        self.robot
            .links
            .iter()
            .find(|l| l.name == link)
            .map_or(0.0, |l| l.inertial.mass.value)
    }

    /// Total mass of the links moved by the joints, kg.
    pub fn moving_mass_kg(&self) -> f64 {
        self.chain
            .segments
            .iter()
            .map(|s| self.link_mass_kg(&s.child_link))
            .sum()
    }
}

/// URDF `<origin>` as an isometry (rpy: fixed-axis roll about X, then pitch about Y, then yaw about Z).
pub fn urdf_pose(p: &urdf_rs::Pose) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(p.xyz[0], p.xyz[1], p.xyz[2]),
        UnitQuaternion::from_euler_angles(p.rpy[0], p.rpy[1], p.rpy[2]),
    )
}

/// Largest length accepted anywhere in a URDF, m (an arm for a skull).
pub const URDF_MAX_LENGTH_M: f64 = 100.0;
/// Largest link mass accepted, kg.
pub const URDF_MAX_MASS_KG: f64 = 1.0e4;
/// Largest magnitude of an inertia-tensor entry accepted, kg m^2.
pub const URDF_MAX_INERTIA_KG_M2: f64 = 1.0e4;
/// Largest magnitude of an angle (rpy, revolute limits) accepted, rad.
pub const URDF_MAX_ANGLE_RAD: f64 = 1.0e3;
/// Largest joint velocity (rad/s or m/s), effort (N m or N), damping or
/// friction accepted.
pub const URDF_MAX_RATE: f64 = 1.0e6;

/// Every number the co-simulation reads from a URDF, checked before anything
/// uses it: finite, of the right sign, and not absurd (the bounds above).
/// A NaN in an inertial origin would otherwise reach rapier's mass
/// properties, a non-finite axis the inverse kinematics.
fn validate_numbers(robot: &urdf_rs::Robot, path: &Path) -> Result<(), ArmError> {
    let err = |element: &str, attribute: &str, value: f64, reason: &str| ArmError::BadNumber {
        path: path.to_path_buf(),
        element: element.to_string(),
        attribute: attribute.to_string(),
        value,
        reason: reason.to_string(),
    };
    let within = |element: &str, attribute: &str, value: f64, max: f64| {
        if !value.is_finite() {
            Err(err(element, attribute, value, "must be finite"))
        } else if value.abs() > max {
            Err(err(
                element,
                attribute,
                value,
                &format!("magnitude above {max:e}, not a plausible value"),
            ))
        } else {
            Ok(())
        }
    };
    let positive = |element: &str, attribute: &str, value: f64, max: f64| {
        within(element, attribute, value, max)?;
        if value > 0.0 {
            Ok(())
        } else {
            Err(err(element, attribute, value, "must be positive"))
        }
    };
    let non_negative = |element: &str, attribute: &str, value: f64, max: f64| {
        within(element, attribute, value, max)?;
        if value >= 0.0 {
            Ok(())
        } else {
            Err(err(element, attribute, value, "must not be negative"))
        }
    };
    let pose = |element: &str, p: &urdf_rs::Pose| -> Result<(), ArmError> {
        for (k, v) in p.xyz.iter().enumerate() {
            within(element, &format!("xyz[{k}]"), *v, URDF_MAX_LENGTH_M)?;
        }
        for (k, v) in p.rpy.iter().enumerate() {
            within(element, &format!("rpy[{k}]"), *v, URDF_MAX_ANGLE_RAD)?;
        }
        Ok(())
    };
    let geometry = |element: &str, g: &urdf_rs::Geometry| -> Result<(), ArmError> {
        match g {
            urdf_rs::Geometry::Box { size } => {
                for (k, v) in size.iter().enumerate() {
                    positive(element, &format!("size[{k}]"), *v, URDF_MAX_LENGTH_M)?;
                }
            }
            urdf_rs::Geometry::Cylinder { radius, length }
            | urdf_rs::Geometry::Capsule { radius, length } => {
                positive(element, "radius", *radius, URDF_MAX_LENGTH_M)?;
                positive(element, "length", *length, URDF_MAX_LENGTH_M)?;
            }
            urdf_rs::Geometry::Sphere { radius } => {
                positive(element, "radius", *radius, URDF_MAX_LENGTH_M)?;
            }
            urdf_rs::Geometry::Mesh { scale, .. } => {
                for (k, v) in scale.iter().flat_map(|s| s.iter()).enumerate() {
                    positive(element, &format!("scale[{k}]"), *v, URDF_MAX_LENGTH_M)?;
                }
            }
        }
        Ok(())
    };
    for l in &robot.links {
        let at = |e: &str| format!("link `{}` {e}", l.name);
        pose(&at("<inertial><origin>"), &l.inertial.origin)?;
        non_negative(
            &at("<inertial><mass>"),
            "value",
            l.inertial.mass.value,
            URDF_MAX_MASS_KG,
        )?;
        let i = &l.inertial.inertia;
        for (name, v) in [
            ("ixx", i.ixx),
            ("ixy", i.ixy),
            ("ixz", i.ixz),
            ("iyy", i.iyy),
            ("iyz", i.iyz),
            ("izz", i.izz),
        ] {
            within(&at("<inertial><inertia>"), name, v, URDF_MAX_INERTIA_KG_M2)?;
        }
        for (k, v) in l.visual.iter().enumerate() {
            pose(&at(&format!("<visual> #{k} <origin>")), &v.origin)?;
            geometry(&at(&format!("<visual> #{k} <geometry>")), &v.geometry)?;
        }
        for (k, c) in l.collision.iter().enumerate() {
            pose(&at(&format!("<collision> #{k} <origin>")), &c.origin)?;
            geometry(&at(&format!("<collision> #{k} <geometry>")), &c.geometry)?;
        }
    }
    for j in &robot.joints {
        let at = |e: &str| format!("joint `{}` {e}", j.name);
        pose(&at("<origin>"), &j.origin)?;
        for (k, v) in j.axis.xyz.iter().enumerate() {
            within(&at("<axis>"), &format!("xyz[{k}]"), *v, URDF_MAX_LENGTH_M)?;
        }
        let limit_max = match j.joint_type {
            urdf_rs::JointType::Prismatic => URDF_MAX_LENGTH_M,
            _ => URDF_MAX_ANGLE_RAD,
        };
        let lim = &j.limit;
        within(&at("<limit>"), "lower", lim.lower, limit_max)?;
        within(&at("<limit>"), "upper", lim.upper, limit_max)?;
        non_negative(&at("<limit>"), "velocity", lim.velocity, URDF_MAX_RATE)?;
        non_negative(&at("<limit>"), "effort", lim.effort, URDF_MAX_RATE)?;
        if let Some(d) = &j.dynamics {
            non_negative(&at("<dynamics>"), "damping", d.damping, URDF_MAX_RATE)?;
            non_negative(&at("<dynamics>"), "friction", d.friction, URDF_MAX_RATE)?;
        }
        if let Some(m) = &j.mimic {
            if let Some(v) = m.multiplier {
                within(&at("<mimic>"), "multiplier", v, URDF_MAX_RATE)?;
            }
            if let Some(v) = m.offset {
                within(&at("<mimic>"), "offset", v, URDF_MAX_ANGLE_RAD)?;
            }
        }
        if let Some(s) = &j.safety_controller {
            within(
                &at("<safety_controller>"),
                "soft_lower_limit",
                s.soft_lower_limit,
                limit_max,
            )?;
            within(
                &at("<safety_controller>"),
                "soft_upper_limit",
                s.soft_upper_limit,
                limit_max,
            )?;
            within(
                &at("<safety_controller>"),
                "k_position",
                s.k_position,
                URDF_MAX_RATE,
            )?;
            within(
                &at("<safety_controller>"),
                "k_velocity",
                s.k_velocity,
                URDF_MAX_RATE,
            )?;
        }
        if let Some(c) = &j.calibration {
            for (name, v) in [("rising", c.rising), ("falling", c.falling)] {
                if let Some(v) = v {
                    within(&at("<calibration>"), name, v, limit_max)?;
                }
            }
        }
    }
    Ok(())
}

fn validate_joints(robot: &urdf_rs::Robot, path: &Path) -> Result<(), ArmError> {
    for j in &robot.joints {
        let moving = matches!(
            j.joint_type,
            urdf_rs::JointType::Revolute | urdf_rs::JointType::Prismatic
        );
        if moving && j.limit.lower > j.limit.upper {
            return Err(ArmError::InvertedLimits {
                path: path.to_path_buf(),
                joint: j.name.clone(),
                lower: j.limit.lower,
                upper: j.limit.upper,
            });
        }
        if moving || matches!(j.joint_type, urdf_rs::JointType::Continuous) {
            for (what, value) in [("velocity", j.limit.velocity), ("effort", j.limit.effort)] {
                if !(value.is_finite() && value > 0.0) {
                    return Err(ArmError::BadJointLimit {
                        path: path.to_path_buf(),
                        joint: j.name.clone(),
                        what,
                        value,
                    });
                }
            }
        }
    }
    Ok(())
}

fn validate_links(robot: &urdf_rs::Robot, path: &Path) -> Result<(), ArmError> {
    for j in &robot.joints {
        let Some(link) = robot.links.iter().find(|l| l.name == j.child.link) else {
            return Err(ArmError::BrokenChain {
                path: path.to_path_buf(),
                link: j.child.link.clone(),
                reason: format!("joint `{}` names a child link that does not exist", j.name),
            });
        };
        // Links rigidly attached as named frames may be empty (the loader
        // merges them); anything a joint moves, and the blade, needs mass.
        let needs_mass =
            !matches!(j.joint_type, urdf_rs::JointType::Fixed) || link.name == BLADE_LINK;
        let m = link.inertial.mass.value;
        if needs_mass && !(m.is_finite() && m > 0.0) {
            return Err(ArmError::MasslessLink {
                path: path.to_path_buf(),
                link: link.name.clone(),
                mass_kg: m,
            });
        }
        if m > 0.0 {
            check_inertia(&link.inertial.inertia, m).map_err(|reason| ArmError::BadInertia {
                path: path.to_path_buf(),
                link: link.name.clone(),
                reason,
            })?;
        }
    }
    Ok(())
}

/// Smallest radius of gyration accepted for any principal axis, m: a link
/// that small is not a link (and drives the solver to NaN).
pub const URDF_MIN_GYRATION_RADIUS_M: f64 = 1e-6;

/// A rigid body's inertia tensor is symmetric positive definite, its
/// principal moments satisfy the triangle inequality, and no radius of
/// gyration `sqrt(I / m)` is below [`URDF_MIN_GYRATION_RADIUS_M`].
fn check_inertia(i: &urdf_rs::Inertia, mass_kg: f64) -> Result<(), String> {
    let m = Matrix3::new(
        i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz,
    );
    let eig = m.symmetric_eigenvalues();
    let (a, b, c) = (eig[0], eig[1], eig[2]);
    if !(a > 0.0 && b > 0.0 && c > 0.0) {
        return Err(format!(
            "principal moments {a:.3e}, {b:.3e}, {c:.3e} kg m^2 must all be positive"
        ));
    }
    let tol = 1e-9 * (a + b + c);
    if a + b + tol < c || a + c + tol < b || b + c + tol < a {
        return Err(format!(
            "principal moments {a:.3e}, {b:.3e}, {c:.3e} kg m^2 violate the triangle inequality"
        ));
    }
    let smallest = a.min(b).min(c);
    let r = (smallest / mass_kg).sqrt();
    if r < URDF_MIN_GYRATION_RADIUS_M {
        return Err(format!(
            "principal moment {smallest:.3e} kg m^2 of a {mass_kg} kg link is a radius of \
             gyration of {r:.3e} m, below {URDF_MIN_GYRATION_RADIUS_M:e} m"
        ));
    }
    Ok(())
}

type ChainParts = (Chain, Unit<Vector3<f64>>, Isometry3<f64>, [f64; 3]);

fn build_chain(robot: &urdf_rs::Robot, path: &Path) -> Result<ChainParts, ArmError> {
    let blade = robot
        .links
        .iter()
        .find(|l| l.name == BLADE_LINK)
        .ok_or_else(|| ArmError::MissingLink {
            path: path.to_path_buf(),
            link: BLADE_LINK.to_string(),
        })?;
    // Walk from the blade up to the root.
    let mut segments = Vec::new();
    let mut link = BLADE_LINK.to_string();
    while let Some(j) = robot.joints.iter().find(|j| j.child.link == link) {
        if segments.len() > robot.joints.len() {
            return Err(ArmError::BrokenChain {
                path: path.to_path_buf(),
                link,
                reason: "the joints form a loop".into(),
            });
        }
        let axis = Vector3::new(j.axis.xyz[0], j.axis.xyz[1], j.axis.xyz[2]);
        let unit_axis = || {
            Unit::try_new(axis, 1e-12).ok_or_else(|| ArmError::UnsupportedJoint {
                path: path.to_path_buf(),
                joint: j.name.clone(),
                kind: "moving joint with a zero axis".into(),
            })
        };
        let motion = match j.joint_type {
            urdf_rs::JointType::Fixed => JointMotion::Fixed,
            urdf_rs::JointType::Revolute => JointMotion::Revolute(unit_axis()?),
            urdf_rs::JointType::Prismatic => JointMotion::Prismatic(unit_axis()?),
            ref other => {
                return Err(ArmError::UnsupportedJoint {
                    path: path.to_path_buf(),
                    joint: j.name.clone(),
                    kind: format!("{other:?}"),
                })
            }
        };
        segments.push(Segment {
            joint: j.name.clone(),
            child_link: link.clone(),
            origin: urdf_pose(&j.origin),
            motion,
            limits: JointLimits {
                lower: j.limit.lower,
                upper: j.limit.upper,
                velocity: j.limit.velocity,
                effort: j.limit.effort,
            },
        });
        link = j.parent.link.clone();
    }
    if !robot.links.iter().any(|l| l.name == link) {
        return Err(ArmError::BrokenChain {
            path: path.to_path_buf(),
            link,
            reason: "the root of the blade's chain is not a declared link".into(),
        });
    }
    segments.reverse();
    if !segments.iter().any(Segment::is_actuated) {
        return Err(ArmError::BrokenChain {
            path: path.to_path_buf(),
            link: BLADE_LINK.into(),
            reason: "no actuated joint moves the blade".into(),
        });
    }
    // The blade's contact face: the + side of its plate's thinnest dimension.
    let (pose, size) = blade
        .collision
        .iter()
        .find_map(|c| match c.geometry {
            urdf_rs::Geometry::Box { ref size } => {
                Some((urdf_pose(&c.origin), [size[0], size[1], size[2]]))
            }
            _ => None,
        })
        .ok_or_else(|| ArmError::BladeShape {
            path: path.to_path_buf(),
            link: BLADE_LINK.into(),
        })?;
    let k = (0..3)
        .min_by(|&a, &b| size[a].total_cmp(&size[b]))
        .unwrap_or(1);
    let local = Vector3::ith(k, 1.0);
    let normal = Unit::new_normalize(pose.rotation * local);
    let tool_point = pose * Point3::from(local * (0.5 * size[k]));
    let chain = Chain {
        root_link: link,
        root_pose: Isometry3::identity(),
        segments,
        tool_point,
    };
    Ok((chain, normal, pose, size))
}
