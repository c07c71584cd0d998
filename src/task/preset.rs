//! The named tasks (`--preset`): the seed's setups, the clinical tasks and
//! the surgery benchmark.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// The named tasks other code relies on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Preset {
    /// The seed's setup: Eq. 6, Algorithm 1 constants.
    Paper,
    /// The predecessor's cost, `x_d` = 10 mm (default).
    Variational,
    /// As `variational`, `x_d` drawn from [5, 15] mm, given to the policy.
    Goal,
    /// As `goal`, on a randomised tissue and noisy sensors every episode.
    Robust,
    /// The clinical task: compressed, minutes-relaxing tissue, a 15-min
    /// hold, releases, ischaemia (`task::ClinicalSpec`).
    Clinical,
    /// As `clinical`, with stiffness, relaxation times, mean arterial
    /// pressure and sensor noise drawn per episode.
    #[serde(rename = "clinical-robust", alias = "clinical_robust")]
    ClinicalRobust,
    /// The surgery benchmark: a 60-min procedure with demand phases, a
    /// moving blood pressure the controller reads, a hidden patient
    /// (`clinical-robust`'s draws) and the human criterion of harm
    /// (`task::SurgerySpec`).
    Surgery,
}

impl std::str::FromStr for Preset {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "paper" => Ok(Preset::Paper),
            "variational" => Ok(Preset::Variational),
            "goal" => Ok(Preset::Goal),
            "robust" => Ok(Preset::Robust),
            "clinical" => Ok(Preset::Clinical),
            "clinical-robust" | "clinical_robust" => Ok(Preset::ClinicalRobust),
            "surgery" => Ok(Preset::Surgery),
            _ => Err(Error::UnknownPreset {
                name: s.into(),
                expected: Preset::names(),
            }),
        }
    }
}

impl Preset {
    /// Every preset, in the order the help lists them.
    pub const ALL: [Preset; 7] = [
        Preset::Paper,
        Preset::Variational,
        Preset::Goal,
        Preset::Robust,
        Preset::Clinical,
        Preset::ClinicalRobust,
        Preset::Surgery,
    ];

    /// Every preset's name, comma-separated (for messages).
    pub fn names() -> String {
        Self::ALL.map(Preset::name).join(", ")
    }

    /// The preset's name as on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Preset::Paper => "paper",
            Preset::Variational => "variational",
            Preset::Goal => "goal",
            Preset::Robust => "robust",
            Preset::Clinical => "clinical",
            Preset::ClinicalRobust => "clinical-robust",
            Preset::Surgery => "surgery",
        }
    }
}
