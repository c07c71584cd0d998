#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod agent;
pub mod arm;
pub mod atomic;
pub mod bench;
#[cfg(feature = "rerun")]
pub mod cli;
pub mod config;
pub mod control;
pub mod env;
pub mod error;
pub mod ischaemia;
pub mod plot;
pub mod pool;
pub mod pressure_map;
pub mod record;
pub mod run;
pub mod safety;
pub mod surgery;
pub mod task;
pub mod tissue;
pub mod train;
#[cfg(feature = "rerun")]
pub mod train_arm;

pub use error::{Error, Result};
