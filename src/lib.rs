//! A physics co-simulation of robotic brain retraction with a learning
//! controller. A retractor blade opens a fold of brain tissue (a one-term
//! Ogden law) to a target depth, either on the seed paper's kinematic model
//! or on a 6-DOF rapier3d arm pushing the fold through a real contact,
//! behind a safety shield on the contact pressure. Controllers (the seed's
//! Eq. 1 law, tuned rules, an MPC estimator, a DDPG/TD3 agent) are scored
//! by the predecessor's cost `J` against Eq. 1 and the dynamic-programming
//! optimum, and on benchmark suites of held-out patients.
//!
//! The main modules: [`tissue`] (the tissue law and relaxation),
//! [`ischaemia`], [`task`] (tasks, presets, cost and reward), [`env`](mod@env) (the
//! kinematic and arm environments), [`arm`] (the rapier co-simulation),
//! [`safety`] (the shield), [`pressure_map`] (the contact map), [`control`]
//! (controllers, rollouts, the optimum), [`agent`] and [`train`] (the
//! learner), [`surgery`] and [`bench`](mod@bench) (the surgery benchmark and the
//! suites), [`config`] and [`run`] (configurations, runs, sweeps),
//! [`record`] (rerun recordings, and figures in `record::plot`), [`pool`],
//! [`atomic`] and [`error`]; with the `rerun` feature also `cli` and
//! `run::main_job` (the main job); with the `crtk` feature also `crtk` (the
//! CRTK device and client over ROS 2).
//!
//! The book, in `docs/` of the repository (`mdbook build docs`), is the
//! user's reference. Eq. 1 against the optimum on the seed's task:
//!
//! ```rust
//! use neuroretract::config::Config;
//! use neuroretract::control::{optimum, rollout, DpGrid, Eq1};
//! use neuroretract::env::KinematicEnv;
//! use neuroretract::task::Preset;
//!
//! let config = Config::preset(Preset::Variational);
//! let tissue = config.tissue.build()?;
//! let mut env = KinematicEnv::new(config.task.clone(), tissue.clone());
//! let eq1 = rollout(&mut env, &mut Eq1::for_task(&config.task), 0);
//! let dp = optimum(&config.task, &tissue, 0.010, DpGrid::default());
//! assert!(eq1.success && eq1.j / dp.j_opt < 1.005);
//! # Ok::<(), neuroretract::Error>(())
//! ```
#![warn(missing_docs)]

pub mod agent;
pub mod arm;
pub mod atomic;
pub mod bench;
#[cfg(feature = "rerun")]
pub mod cli;
pub mod config;
pub mod control;
#[cfg(feature = "crtk")]
pub mod crtk;
pub mod env;
pub mod error;
pub mod ischaemia;
pub mod pool;
pub mod pressure_map;
pub mod record;
pub mod run;
pub mod safety;
pub mod stats;
pub mod surgery;
pub mod task;
pub mod tissue;
pub mod train;

pub use error::{Error, Result};
