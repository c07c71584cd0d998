//! Named literature parameter sets for one-term Ogden brain tissue. Each
//! variant's doc gives its source.

use serde::{Deserialize, Serialize};

use super::Ogden;

/// A published one-term Ogden fit of brain tissue.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ParameterSet {
    /// Miller & Chinzei 2002, J Biomech 35:483: swine brain in tension at
    /// 0.64 and 0.0064 1/s, fit valid for natural strain -0.3 to 0.2.
    /// mu = 842 Pa, alpha = -4.7. The project default.
    MillerChinzei2002,
    /// Budday et al. 2017, Acta Biomater.: human cortex, tension. mu = 1200 Pa, alpha = -43.6.
    /// (As transcribed in a public parameter collection.)
    Budday2017CortexTension,
    /// Budday et al. 2017: human cortex, compression. mu = 1610 Pa, alpha = -16.6.
    Budday2017CortexCompression,
    /// Budday et al. 2017: basal ganglia, tension. mu = 650 Pa, alpha = -32.5.
    Budday2017BasalGangliaTension,
    /// Budday et al. 2017: corona radiata, tension. mu = 610 Pa, alpha = -30.5.
    Budday2017CoronaRadiataTension,
    /// Budday et al. 2017: corpus callosum, tension. mu = 350 Pa, alpha = -26.6.
    Budday2017CorpusCallosumTension,
    /// Rashid et al. 2013 (arXiv 1303.0046): porcine brain, tension at 30 1/s.
    /// mu = 4395 Pa, alpha = -2.8.
    Rashid2013,
    /// In vivo human brain (PMC9748497). mu = 670 Pa, alpha = -19.
    InVivoHuman,
}

impl ParameterSet {
    /// Every named set, in declaration order.
    pub const ALL: [ParameterSet; 8] = [
        Self::MillerChinzei2002,
        Self::Budday2017CortexTension,
        Self::Budday2017CortexCompression,
        Self::Budday2017BasalGangliaTension,
        Self::Budday2017CoronaRadiataTension,
        Self::Budday2017CorpusCallosumTension,
        Self::Rashid2013,
        Self::InVivoHuman,
    ];

    /// The Ogden constants of this set.
    pub fn ogden(self) -> Ogden {
        let (mu_pa, alpha) = match self {
            Self::MillerChinzei2002 => (842.0, -4.7),
            Self::Budday2017CortexTension => (1200.0, -43.6),
            Self::Budday2017CortexCompression => (1610.0, -16.6),
            Self::Budday2017BasalGangliaTension => (650.0, -32.5),
            Self::Budday2017CoronaRadiataTension => (610.0, -30.5),
            Self::Budday2017CorpusCallosumTension => (350.0, -26.6),
            Self::Rashid2013 => (4395.0, -2.8),
            Self::InVivoHuman => (670.0, -19.0),
        };
        Ogden { mu_pa, alpha }
    }
}
