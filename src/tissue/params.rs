//! Named literature parameter sets for one-term Ogden brain tissue. Each
//! variant's doc gives its source and the loading it was fitted in.
//!
//! The Budday et al. 2017 (Acta Biomater. 48:319) sets are as transcribed in
//! a public parameter collection (Granados et al., `Hyperelastic-Generative-
//! Model`, `Hyperelasticity/Literature/Hyperelastic.py`: "Mod 1-term Ogden",
//! compression then tension per region); not checked against the paper's
//! table. The cortex and corona radiata sets reproduce Budday's published
//! mean curves to R^2 > 0.99 (`tests/spec/tissue.rs`).

use serde::{Deserialize, Serialize};

use super::{Loading, Ogden};

/// A published one-term Ogden fit of brain tissue.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ParameterSet {
    /// Miller & Chinzei 2002, J Biomech 35:483: swine brain in tension at
    /// 0.64 and 0.0064 1/s; the same model accounts for their 1997
    /// compression data (abstract: natural strain -0.3 to 0.2).
    /// mu = 842 Pa, alpha = -4.7. The project default.
    MillerChinzei2002,
    /// Budday et al. 2017, Acta Biomater.: human cortex, tension. mu = 1200 Pa, alpha = -43.6.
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
    /// mu = 4395 Pa, alpha = -2.8. The paper and its loading are as
    /// `REFERENCES.md` gives them, **unverified**: at 30% strain the set
    /// gives 2.33 kPa, where Rashid et al. 2014 (J Mech Behav Biomed Mater
    /// 33:43, abstract) measured 3.1 +/- 0.49 kPa in tension at 30 1/s.
    Rashid2013,
    /// In vivo human brain (PMC9748497): identified from positional brain
    /// shift under gravity in a finite-element model, not from a uniaxial
    /// test. mu = 670 Pa, alpha = -19.
    InVivoHuman,
    /// Budday et al. 2017: basal ganglia, compression. mu = 830 Pa, alpha = -15.5.
    Budday2017BasalGangliaCompression,
    /// Budday et al. 2017: corona radiata, compression. mu = 850 Pa, alpha = -20.5.
    Budday2017CoronaRadiataCompression,
    /// Budday et al. 2017: corpus callosum, compression. mu = 430 Pa, alpha = -22.8.
    Budday2017CorpusCallosumCompression,
}

impl ParameterSet {
    /// Every named set, in declaration order (new sets are appended, so a
    /// set's index, which randomisation draws by, does not move).
    pub const ALL: [ParameterSet; 11] = [
        Self::MillerChinzei2002,
        Self::Budday2017CortexTension,
        Self::Budday2017CortexCompression,
        Self::Budday2017BasalGangliaTension,
        Self::Budday2017CoronaRadiataTension,
        Self::Budday2017CorpusCallosumTension,
        Self::Rashid2013,
        Self::InVivoHuman,
        Self::Budday2017BasalGangliaCompression,
        Self::Budday2017CoronaRadiataCompression,
        Self::Budday2017CorpusCallosumCompression,
    ];

    /// Every set's name, in the order of [`ParameterSet::ALL`].
    pub const NAMES: [&'static str; 11] = {
        let mut names = [""; 11];
        let mut i = 0;
        while i < names.len() {
            names[i] = Self::ALL[i].name();
            i += 1;
        }
        names
    };

    /// `custom` (the configuration's own `mu_pa` and `alpha`), then every
    /// set's name: what `tissue.parameter_set` accepts.
    pub const CUSTOM_OR_NAMES: [&'static str; 12] = {
        let mut names = ["custom"; 12];
        let mut i = 0;
        while i < Self::NAMES.len() {
            names[i + 1] = Self::NAMES[i];
            i += 1;
        }
        names
    };

    /// The name as written in config files (`tissue.parameter_set`).
    pub const fn name(self) -> &'static str {
        match self {
            Self::MillerChinzei2002 => "miller_chinzei2002",
            Self::Budday2017CortexTension => "budday2017_cortex_tension",
            Self::Budday2017CortexCompression => "budday2017_cortex_compression",
            Self::Budday2017BasalGangliaTension => "budday2017_basal_ganglia_tension",
            Self::Budday2017CoronaRadiataTension => "budday2017_corona_radiata_tension",
            Self::Budday2017CorpusCallosumTension => "budday2017_corpus_callosum_tension",
            Self::Rashid2013 => "rashid2013",
            Self::InVivoHuman => "in_vivo_human",
            Self::Budday2017BasalGangliaCompression => "budday2017_basal_ganglia_compression",
            Self::Budday2017CoronaRadiataCompression => "budday2017_corona_radiata_compression",
            Self::Budday2017CorpusCallosumCompression => "budday2017_corpus_callosum_compression",
        }
    }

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
            Self::Budday2017BasalGangliaCompression => (830.0, -15.5),
            Self::Budday2017CoronaRadiataCompression => (850.0, -20.5),
            Self::Budday2017CorpusCallosumCompression => (430.0, -22.8),
        };
        Ogden { mu_pa, alpha }
    }

    /// The uniaxial loadings this set was fitted in (or, for Miller &
    /// Chinzei, fitted in tension and shown to hold in compression). Empty
    /// for [`ParameterSet::InVivoHuman`], identified from gravity-loaded
    /// brain shift rather than a uniaxial test. Using a set outside its
    /// loadings extrapolates: Budday's tension and compression fits of one
    /// region differ by a factor of 2-3 in `alpha`.
    pub fn fitted_loading(self) -> &'static [Loading] {
        match self {
            Self::MillerChinzei2002 => &[Loading::Tension, Loading::Compression],
            Self::Budday2017CortexTension
            | Self::Budday2017BasalGangliaTension
            | Self::Budday2017CoronaRadiataTension
            | Self::Budday2017CorpusCallosumTension
            | Self::Rashid2013 => &[Loading::Tension],
            Self::Budday2017CortexCompression
            | Self::Budday2017BasalGangliaCompression
            | Self::Budday2017CoronaRadiataCompression
            | Self::Budday2017CorpusCallosumCompression => &[Loading::Compression],
            Self::InVivoHuman => &[],
        }
    }
}
