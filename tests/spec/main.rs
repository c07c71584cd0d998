//! The specification of neuroretract: every integration test, one module per
//! topic, in one binary (one link against the whole dependency tree).
//!
//! Two tiers:
//! - `cargo test --release` (the quick tier, CI's): every property, checked
//!   on sampled adversaries, fuzz cases and episodes;
//! - `cargo test --release -- --ignored` (the acceptance tier): the full
//!   searches, the long loops and fuzz runs, the seed sweeps. `cargo test
//!   --release -- --include-ignored` runs both.
//!
//! `cargo test --release -- MODULE::` runs one topic (`shield::`, say).

mod agent_checkpoint;
mod agent_gradients;
mod agent_history;
mod agent_init;
mod agent_update;
mod arm_collision;
mod arm_env;
mod arm_urdf;
mod arm_world;
mod bad_input;
mod bench;
mod cli;
mod clinical;
mod common;
mod config_fuzz;
mod config_reference;
mod control;
mod crash;
#[cfg(feature = "crtk")]
mod crtk;
mod docs_paths;
mod eval_agent;
mod ischaemia;
mod layers;
mod mcap;
mod n_step;
mod no_overwrite;
mod peak_shield;
mod plot_figures;
mod pool;
mod pressure_map;
mod record_episode;
mod record_view;
mod replay;
mod safety;
mod shield;
mod surgery;
mod surgery_v2;
mod sweep;
mod task;
mod tilt_control;
mod tilt_learner;
mod tissue;
mod train;
mod train_arm;
mod train_cli;
mod train_config;
mod train_resume;
mod urdf_fuzz;
