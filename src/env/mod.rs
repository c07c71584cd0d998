//! Gymnasium-style environments (`reset`, `step`, `terminated` vs `truncated`)
//! sharing one task and one tissue. [`EpisodeCore`] is the per-step
//! bookkeeping every environment shares, so observations, rewards and
//! terminal conditions are computed identically from the measured state.

mod arm;
pub mod build;
mod clinical;
mod core;
mod draws;
mod kinematic;
mod maps;
mod step;
mod wrapper;

pub use arm::{ArmEnv, ArmEpisodeStats, FoldTissue};
pub use build::{BuiltEnv, EnvKind};
pub use clinical::{ClinicalOutcome, RE_RETRACTION_DEPTH_FRACTION};
pub use core::{EpisodeCore, SurgeryNow, MEAN_ARTERIAL_HALF_RANGE_MMHG, MEAN_ARTERIAL_REF_MMHG};
pub(crate) use draws::EpisodeDraws;
pub use kinematic::KinematicEnv;
pub use maps::{HarmMaps, TiltMaps};
pub use step::{centred, Command, Fault, Measurement, Obs, Step, StepInfo};
pub use wrapper::{FixedTarget, Wrapper};

use crate::task::Task;
use crate::tissue::Tissue;

/// Most observation features any preset uses.
pub const MAX_OBS: usize = 8;

/// Time scale of the clinical observation's "time since the last release",
/// s: the 5 min of accepted practice.
pub const RELEASE_TIME_REF_S: f64 = 300.0;

/// Centre of the goal observation's target feature, m: the feature is
/// `(x_d - X_D_REF_M) / X_D_HALF_RANGE_M`, -1 to 1 over the `goal` range.
pub const X_D_REF_M: f64 = 0.010;

/// Half-width of the goal presets' target range (5-15 mm), m.
pub const X_D_HALF_RANGE_M: f64 = 0.005;

/// A retraction environment.
pub trait Env {
    /// The task being solved.
    fn task(&self) -> &Task;
    /// Number of observation features.
    fn obs_dim(&self) -> usize {
        self.task().obs_dim()
    }
    /// Action bounds, m/s: `[0, v_max]`.
    fn action_bounds_m_s(&self) -> (f64, f64) {
        (0.0, self.task().v_max_m_s)
    }
    /// Start an episode aimed at `x_d_m`, m; `seed` fixes every other draw
    /// (a randomised tissue, sensor noise).
    fn reset_to(&mut self, x_d_m: f64, seed: u64) -> Obs;
    /// Start an episode; `seed` fixes the target draw (the task's) and every
    /// other draw, as [`Env::reset_to`] does.
    fn reset(&mut self, seed: u64) -> Obs {
        let x_d_m = self.task().target_for_seed(seed);
        self.reset_to(x_d_m, seed)
    }
    /// Apply a blade speed (m/s) for one control period `Ts`; the blade
    /// keeps its present tilt (square unless a tilt was commanded).
    fn step(&mut self, action_m_s: f64) -> Step;
    /// [`Env::step`] with the blade tilted about its width by `tilt_rad`
    /// (rad, positive: tip deeper) when the task has the tilt control
    /// ([`Task::tilt_max_rad`]): held to its range, NaN keeps the present
    /// tilt. Without the tilt control the blade stays square whatever
    /// `tilt_rad` says.
    fn step_tilted(&mut self, action_m_s: f64, tilt_rad: f64) -> Step;
    /// This episode's target, m.
    fn x_d_m(&self) -> f64;
    /// The shared bookkeeping (cost-to-go, normalisation).
    fn core(&self) -> &EpisodeCore;
    /// The tissue of the current episode, where the environment has one law
    /// for it (used for the DP gap).
    fn tissue(&self) -> Option<&Tissue> {
        None
    }
    /// How faithfully an arm carried out this episode's commands (arm
    /// environments only).
    fn arm_stats(&self) -> Option<ArmEpisodeStats> {
        None
    }

    /// The rapier arm co-simulation itself, when this is one (to film it).
    fn as_arm_mut(&mut self) -> Option<&mut ArmEnv> {
        None
    }
}
