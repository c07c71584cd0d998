//! The suites: a task, its training patients and its held-out patients.

use super::*;

use serde::{Deserialize, Serialize};

use crate::config::Config;
use crate::env::EnvKind;
use crate::error::{Error, Result};
use crate::surgery::SurgerySpec;
use crate::task::Preset;

/// A benchmark suite: a task and its patients.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Suite {
    /// The seed's task: open the fold 10 mm (the `variational` preset).
    Seed,
    /// Targets drawn from 5-15 mm (the `goal` preset).
    Goal,
    /// As `goal`, with a tissue and sensor noise drawn per patient.
    Robust,
    /// The clinical task: a 15-min hold with releases and ischaemia.
    Clinical,
    /// As `clinical`, the patient's tissue and blood pressure drawn.
    ClinicalRobust,
    /// The surgery benchmark: a 60-min procedure (the `surgery` preset).
    Surgery,
    /// The surgery benchmark's deep variant: exposures of 8-14 mm under a
    /// 60 mmHg ceiling (`SurgerySpec::deep_phases`).
    SurgeryDeep,
    /// The surgery benchmark with the literature's hidden state
    /// (`SurgerySpec::literature`): procedures of 14-290 min, a hidden
    /// ischaemic tolerance with a slow flow monitor, the fold's drift and a
    /// drifting force sensor; harm reported under every model of
    /// `ischaemia::models`.
    SurgeryV2,
}

/// Which episode loop and yardsticks a suite has.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Family {
    /// The seed's tasks: reach a target displacement.
    Seed,
    /// The clinical hold.
    Clinical,
    /// The surgery procedure.
    Surgery,
}

impl Suite {
    /// Every suite.
    pub const ALL: [Suite; 8] = [
        Suite::Seed,
        Suite::Goal,
        Suite::Robust,
        Suite::Clinical,
        Suite::ClinicalRobust,
        Suite::Surgery,
        Suite::SurgeryDeep,
        Suite::SurgeryV2,
    ];

    /// The suite's name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Suite::Seed => "seed",
            Suite::Goal => "goal",
            Suite::Robust => "robust",
            Suite::Clinical => "clinical",
            Suite::ClinicalRobust => "clinical-robust",
            Suite::Surgery => "surgery",
            Suite::SurgeryDeep => "surgery-deep",
            Suite::SurgeryV2 => "surgery-v2",
        }
    }

    /// The suite's task, tissue and randomisation.
    pub fn config(self) -> Config {
        match self {
            Suite::Seed => Config::preset(Preset::Variational),
            Suite::Goal => Config::preset(Preset::Goal),
            Suite::Robust => Config::preset(Preset::Robust),
            Suite::Clinical => Config::preset(Preset::Clinical),
            Suite::ClinicalRobust => Config::preset(Preset::ClinicalRobust),
            Suite::Surgery => Config::preset(Preset::Surgery),
            Suite::SurgeryDeep => crate::surgery::config(&SurgerySpec::deep_phases()),
            Suite::SurgeryV2 => crate::surgery::config(&SurgerySpec::literature()),
        }
    }

    /// The preset the suite's agents train on.
    pub fn preset(self) -> Preset {
        self.config().preset
    }

    /// The suite's family.
    pub fn family(self) -> Family {
        match self {
            Suite::Seed | Suite::Goal | Suite::Robust => Family::Seed,
            Suite::Clinical | Suite::ClinicalRobust => Family::Clinical,
            Suite::Surgery | Suite::SurgeryDeep | Suite::SurgeryV2 => Family::Surgery,
        }
    }

    /// The suite's yardsticks, in the scorecard's order.
    pub fn yardsticks(self) -> &'static [Yardstick] {
        use Yardstick::*;
        if self == Suite::SurgeryV2 {
            return &[
                Hold,
                ConstantAction,
                Rule20Mmhg,
                PopulationRule,
                Mpc,
                Mpc2,
                BeliefPlanner,
                Untrained,
            ];
        }
        match self.family() {
            Family::Seed => &[Eq1, Constant, ConstantAction, Untrained],
            Family::Clinical => &[Eq1, Constant, ConstantAction, Pressure, Practice, Untrained],
            Family::Surgery => &[
                Hold,
                ConstantAction,
                Rule20Mmhg,
                PopulationRule,
                Mpc,
                Untrained,
            ],
        }
    }

    /// The suite has an oracle (the surgery suites: a per-patient search
    /// of the procedure, which is deterministic in its seed).
    pub fn has_oracle(self) -> bool {
        self.family() == Family::Surgery
    }

    /// Every yardstick `--controller` accepts on the suite: its
    /// scorecard's, then the oracle where it has one.
    pub fn yardstick_names(self) -> Vec<&'static str> {
        let mut v: Vec<&'static str> = self.yardsticks().iter().map(|y| y.name()).collect();
        if self.has_oracle() {
            v.push(Yardstick::Oracle.name());
        }
        v
    }

    /// The patients scored by default: 1000 in the kinematic model, 20
    /// through the arm (each arm episode is a physics simulation).
    pub fn default_patients(self, env: EnvKind) -> usize {
        match env {
            EnvKind::Kinematic => 1000,
            EnvKind::Arm => 20,
        }
    }

    /// The held-out patients' episode seeds, `n` of them.
    pub fn held_out(self, n: usize) -> Vec<u64> {
        (HELD_OUT_FIRST_SEED..HELD_OUT_FIRST_SEED + n as u64).collect()
    }

    /// The training patients' episode seeds.
    pub fn training(self) -> Vec<u64> {
        (0..self.training_patients()).collect()
    }

    /// How many training patients the suite's yardsticks are tuned on
    /// (episode seeds `0..n`): [`TRAINING_PATIENTS`], or
    /// [`SURGERY_V2_TRAINING_PATIENTS`] on `surgery-v2`.
    pub fn training_patients(self) -> u64 {
        match self {
            Suite::SurgeryV2 => SURGERY_V2_TRAINING_PATIENTS,
            _ => TRAINING_PATIENTS,
        }
    }

    /// The lost time a certain infarct costs in the suite's score, s (the
    /// clinical and surgery tasks).
    pub fn harm_weight_s(self) -> Option<f64> {
        self.config().task.clinical.map(|c| c.harm_weight_s)
    }
}

/// The suite whose task, tissue and randomisation `config` is, if any
/// (the preset or file unchanged).
pub fn suite_of(config: &Config) -> Option<Suite> {
    Suite::ALL.into_iter().find(|s| s.config() == *config)
}

impl std::str::FromStr for Suite {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Suite::ALL
            .into_iter()
            .find(|x| x.name() == s)
            .ok_or_else(|| {
                Error::invalid(
                    "SUITE",
                    s,
                    format!(
                        "unknown suite (expected one of: {})",
                        Suite::ALL.map(Suite::name).join(", ")
                    ),
                )
            })
    }
}
