//! Building an environment: the one place a configuration becomes the
//! kinematic model or the rapier arm. `train`, `eval`, the trial, the main
//! job and the Python package all build here.

use std::path::Path;

use crate::arm::ArmModel;
use crate::config::Config;
use crate::env::{ArmEnv, Env, KinematicEnv};
use crate::error::Result;

/// Which environment to run in.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum EnvKind {
    /// Seed Eq. 2.
    Kinematic,
    /// The rapier arm co-simulation.
    Arm,
}

impl EnvKind {
    /// The name on the command line (`--env NAME`).
    pub fn name(self) -> &'static str {
        match self {
            EnvKind::Kinematic => "kinematic",
            EnvKind::Arm => "arm",
        }
    }

    /// Build this environment for `config`: the task, the tissue and its
    /// randomisation; the arm from `urdf` (the packaged arm when `None`).
    pub fn build(self, config: &Config, urdf: Option<&Path>) -> Result<BuiltEnv> {
        Ok(match self {
            EnvKind::Kinematic => BuiltEnv::Kinematic(kinematic(config)?),
            EnvKind::Arm => BuiltEnv::Arm(Box::new(arm(config, urdf)?)),
        })
    }
}

/// The kinematic environment of `config`.
pub fn kinematic(config: &Config) -> Result<KinematicEnv> {
    let literature = config
        .task
        .clinical
        .and_then(|c| c.surgery)
        .and_then(|s| s.literature);
    if literature.is_some_and(|l| l.flow_sample_s > 0.0) && config.task.tilt_max_rad().is_some() {
        return Err(crate::error::Error::invalid(
            "task.clinical.surgery.literature.flow_sample_s",
            literature.map_or(0.0, |l| l.flow_sample_s),
            "the flow monitor and the tilt control together exceed the observation's \
             features: set flow_sample_s = 0 or leave the tilt off",
        ));
    }
    Ok(
        KinematicEnv::new(config.task.clone(), config.tissue.build()?)
            .with_randomization(config.randomization.clone()),
    )
}

/// The arm co-simulation of `config`, the arm from `urdf` (the packaged arm
/// when `None`), with the default arm parameters at the config's physics
/// step (`[arm] physics_step_s`).
pub fn arm(config: &Config, urdf: Option<&Path>) -> Result<ArmEnv> {
    if config
        .task
        .clinical
        .and_then(|c| c.surgery)
        .is_some_and(|s| s.literature.is_some())
    {
        return Err(crate::error::Error::invalid(
            "task.clinical.surgery.literature",
            "set",
            "the literature's hidden state (the fold's drift, procedures up to 290 min) runs \
             in the kinematic model only: use --env kinematic",
        ));
    }
    let model = match urdf {
        Some(path) => ArmModel::load(path)?,
        None => ArmModel::default_arm(),
    };
    Ok(ArmEnv::new(
        config.task.clone(),
        config.tissue.build()?,
        model,
        config.arm.params()?,
    )?
    .with_randomization(config.randomization.clone()))
}

/// A built environment, its concrete type kept (the kinematic one inline:
/// the vector environment steps hundreds of them; the arm, far larger,
/// boxed).
#[allow(clippy::large_enum_variant)]
pub enum BuiltEnv {
    /// The kinematic model.
    Kinematic(KinematicEnv),
    /// The arm co-simulation.
    Arm(Box<ArmEnv>),
}

impl BuiltEnv {
    /// The environment.
    #[inline]
    pub fn env(&mut self) -> &mut dyn Env {
        match self {
            BuiltEnv::Kinematic(e) => e,
            BuiltEnv::Arm(e) => e.as_mut(),
        }
    }

    /// The environment, read-only.
    #[inline]
    pub fn env_ref(&self) -> &dyn Env {
        match self {
            BuiltEnv::Kinematic(e) => e,
            BuiltEnv::Arm(e) => e.as_ref(),
        }
    }

    /// Which kind this is.
    pub fn kind(&self) -> EnvKind {
        match self {
            BuiltEnv::Kinematic(_) => EnvKind::Kinematic,
            BuiltEnv::Arm(_) => EnvKind::Arm,
        }
    }

    /// The environment, boxed.
    pub fn boxed(self) -> Box<dyn Env> {
        match self {
            BuiltEnv::Kinematic(e) => Box::new(e),
            BuiltEnv::Arm(e) => e,
        }
    }
}
