//! The arm co-simulation: a URDF arm in rapier3d pushing a tissue fold.
//!
//! [`ArmModel`] loads and validates the URDF; [`kinematics`] holds the
//! engine-independent forward kinematics, blade-point Jacobian and inverse
//! kinematics; [`ArmWorld`] is the rapier world (arm multibody, fold, skull,
//! contact sensing) stepped by resolved-rate blade velocity control.

mod control;
mod guard;
pub mod kinematics;
mod load;
mod model;
mod params;
mod scene;
mod sensing;
mod world;

pub use crate::error::ArmError;
pub use control::{
    clamp_rates, limit_rates, resolved_rate, RateCommand, RateIntegral, ResolvedRateParams,
    RetractionLine,
};
pub use guard::{SubstepGuard, SubstepRecord};
pub use load::{NoTissue, TissueLoad};
pub use model::{urdf_pose, ArmModel, BLADE_LINK, DEFAULT_URDF, DEFAULT_URDF_PATH};
pub use params::{ArmParams, ContactParams, FoldParams, SensorParams};
pub use sensing::Sensing;
pub use world::{ArmWorld, JointLimitBlock, LinkPose};
