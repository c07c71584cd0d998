//! Errors of the arm co-simulation, each carrying the file, link or joint it is about.

use std::path::PathBuf;

/// Everything that can go wrong when loading the arm or building its world.
///
/// Variants name the file and the link or joint at fault so that a user can fix
/// a URDF without reading the source; the command line maps all of them to exit
/// code 2 (bad input).
#[derive(Debug, thiserror::Error)]
pub enum ArmError {
    /// The URDF file could not be read.
    #[error("cannot read URDF file {path}: {source}")]
    UrdfRead {
        /// File that was asked for.
        path: PathBuf,
        /// Underlying I/O error.
        source: std::io::Error,
    },
    /// The file is not well-formed URDF.
    #[error("malformed URDF {path}: {message}")]
    UrdfParse {
        /// File being parsed.
        path: PathBuf,
        /// Parser message.
        message: String,
    },
    /// No link with the required name (the blade) exists.
    #[error("URDF {path} has no link named `{link}` (the retractor blade the controller drives)")]
    MissingLink {
        /// File being loaded.
        path: PathBuf,
        /// Name that was looked for.
        link: String,
    },
    /// A link moved by a joint has no (or a non-positive) mass.
    #[error("URDF {path}: moving link `{link}` has mass {mass_kg} kg; every moving link needs an <inertial> with positive mass")]
    MasslessLink {
        /// File being loaded.
        path: PathBuf,
        /// Link at fault.
        link: String,
        /// Mass found, kg.
        mass_kg: f64,
    },
    /// A link's inertia tensor is not physically possible.
    #[error("URDF {path}: link `{link}` has an invalid inertia tensor: {reason}")]
    BadInertia {
        /// File being loaded.
        path: PathBuf,
        /// Link at fault.
        link: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A joint's position limits have lower > upper.
    #[error("URDF {path}: joint `{joint}` has inverted limits lower {lower} > upper {upper}")]
    InvertedLimits {
        /// File being loaded.
        path: PathBuf,
        /// Joint at fault.
        joint: String,
        /// Lower limit (rad or m).
        lower: f64,
        /// Upper limit (rad or m).
        upper: f64,
    },
    /// A joint's velocity or effort limit is missing or not positive.
    #[error("URDF {path}: joint `{joint}` has {what} limit {value}; it must be positive (the co-simulation enforces it)")]
    BadJointLimit {
        /// File being loaded.
        path: PathBuf,
        /// Joint at fault.
        joint: String,
        /// Which limit (`velocity` or `effort`).
        what: &'static str,
        /// Value found.
        value: f64,
    },
    /// A number in the URDF is not finite, has the wrong sign or is absurd.
    #[error("URDF {path}: {element} attribute `{attribute}` = {}: {reason}", number(*.value))]
    BadNumber {
        /// File being loaded.
        path: PathBuf,
        /// The link or joint and the element, e.g. ``link `base_link` <inertial><origin>``.
        element: String,
        /// The attribute (with the component for vectors, e.g. `xyz[2]`).
        attribute: String,
        /// Value found.
        value: f64,
        /// What is allowed.
        reason: String,
    },
    /// The loaded arm cannot hold its start pose in the physics world.
    #[error("URDF {path}: the arm is not stable in the physics world: {reason}")]
    Unstable {
        /// File being loaded.
        path: PathBuf,
        /// What was observed.
        reason: String,
    },
    /// A joint type the serial-arm model does not handle.
    #[error(
        "URDF {path}: joint `{joint}` on the chain to the blade is of unsupported type {kind}"
    )]
    UnsupportedJoint {
        /// File being loaded.
        path: PathBuf,
        /// Joint at fault.
        joint: String,
        /// Its URDF type.
        kind: String,
    },
    /// The links do not form a tree from one root to the blade.
    #[error("URDF {path}: link `{link}` is not reachable from a single root ({reason})")]
    BrokenChain {
        /// File being loaded.
        path: PathBuf,
        /// Link where the walk failed.
        link: String,
        /// Why.
        reason: String,
    },
    /// The blade link has no box collision shape from which to take its face.
    #[error("URDF {path}: link `{link}` needs a <collision> box (the blade plate) to define its contact face")]
    BladeShape {
        /// File being loaded.
        path: PathBuf,
        /// The blade link.
        link: String,
    },
    /// rapier3d-urdf refused the file.
    #[error("URDF {path}: the physics loader failed: {message}")]
    Loader {
        /// File being loaded.
        path: PathBuf,
        /// Loader message.
        message: String,
    },
    /// Inverse kinematics found no joint values placing the blade at the start pose.
    #[error("start pose unreachable: after {iterations} iterations the blade is {position_error_m:.3e} m and {angle_error_rad:.3e} rad from the target (target {target_m:?})")]
    Unreachable {
        /// Target blade-face position, m (world).
        target_m: [f64; 3],
        /// Remaining position error, m.
        position_error_m: f64,
        /// Remaining orientation error, rad.
        angle_error_rad: f64,
        /// Iterations spent.
        iterations: usize,
    },
    /// A parameter is outside its meaningful range.
    #[error("parameter `{name}` = {value}: {reason}")]
    InvalidParameter {
        /// Parameter name.
        name: &'static str,
        /// Value given.
        value: String,
        /// What is allowed.
        reason: String,
    },
}

/// A number as a user would write it: plain, or in exponent form when huge or tiny.
fn number(v: f64) -> String {
    if v != 0.0 && v.is_finite() && !(1e-4..1e6).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}
