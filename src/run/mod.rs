//! Running things: the one home under the command line, the Python package
//! and the examples, which are thin adapters over it (argument parsing and
//! printing).
//!
//! - [`resolve`]: what the user said (preset, file, `[train]`, dotted
//!   overrides, target, packaged table) to a validated configuration;
//! - [`dir`]: the run folder and its files;
//! - `main_job`: the main job (with the `rerun` feature: it records);
//! - [`eval`]: episodes of a controller beside Eq. 1, and their typed report;
//! - `replay` (with the `rerun` feature): the safety shield as a runtime
//!   filter on a recorded MCAP stream;
//! - [`trial`]: one trial (train in-process, evaluate against Eq. 1);
//! - [`sweep`]: the sweep engine (plan, job, workers, Slurm, report).

pub mod dir;
pub mod eval;
#[cfg(feature = "rerun")]
pub mod main_job;
#[cfg(feature = "rerun")]
pub mod replay;
pub mod resolve;
pub mod sweep;
pub mod trial;

pub use resolve::{Request, Resolved};
