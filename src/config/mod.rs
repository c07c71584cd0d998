//! Run configuration: a preset, optionally patched by a TOML file, validated
//! once at the edge. The resolved configuration is what a run writes to
//! `config.toml`, and reading that file back gives the same run.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::arm::ArmParams;
use crate::error::{Error, Result};
use crate::task::{Preset, Task};
use crate::tissue::{
    ForceTable, Loading, Ogden, ParameterSet, Prony, Randomization, Tissue, TissueLaw,
};

mod merge;
pub mod reference;

use merge::merge;
pub use merge::RENAMED_KEYS;

/// Undeformed length of the compressed column under the blade in the
/// clinical presets, m: the unrelaxed pressure at the 10 mm exposure is then
/// 30.1 mmHg with Budday's cortex in compression.
pub const CLINICAL_L0_M: f64 = 0.063;

/// Which elastic law the tissue follows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LawKind {
    /// One-term Ogden with `mu_pa` and `alpha` (or a named `parameter_set`).
    Ogden,
    /// The normalised force table in `table_csv`, scaled by `table_p_max_pa`.
    Table,
}

/// The tissue as configured.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TissueConfig {
    /// Elastic law. Default `ogden`.
    pub law: LawKind,
    /// A named literature set; `custom` uses `mu_pa` and `alpha`. Default `miller_chinzei2002`.
    pub parameter_set: String,
    /// Ogden initial shear modulus, Pa (with `parameter_set = "custom"`).
    pub mu_pa: f64,
    /// Ogden exponent (with `parameter_set = "custom"`).
    pub alpha: f64,
    /// CSV of `stretch,force_norm` (with `law = "table"`). In a config file
    /// a relative path is read relative to that file's folder (and stored
    /// absolute, so a run's `config.toml` reads the same table from
    /// anywhere); the default is the project's own Miller-Chinzei table.
    /// That default is left out of a written configuration (a run's
    /// `config.toml`, a checkpoint's header), whose reader fills in its own
    /// build's copy: a shipped run names no path of the machine it ran on.
    #[serde(
        default = "default_table_csv",
        skip_serializing_if = "is_default_table_csv"
    )]
    pub table_csv: PathBuf,
    /// Pressure that scales the table's normalised force, Pa (seed Eq. 5).
    pub table_p_max_pa: f64,
    /// Undeformed tissue length `L0`, m. Default 0.02.
    pub l0_m: f64,
    /// Loading direction: `"tension"` (`l = 1 + x / L0`, seed Eq. 3, the
    /// default) or `"compression"` (`l = 1 - x / L0`, the tissue under the
    /// blade). Compression needs `task.deformation_limit_m < l0_m`.
    pub loading: Loading,
    /// Blade contact area, m^2. Default 8e-4 (20 x 40 mm).
    pub area_m2: f64,
    /// Quasi-linear viscoelastic relaxation on. Default off.
    pub viscoelastic: bool,
    /// The relaxation function when `viscoelastic` (Miller-Chinzei, unverified).
    pub prony: Prony,
}

/// The project's tabulated Miller-Chinzei curve (the `paper` preset's law).
pub const DEFAULT_TABLE_CSV: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/assets/ogden_miller_chinzei.csv"
);

fn default_table_csv() -> PathBuf {
    PathBuf::from(DEFAULT_TABLE_CSV)
}

fn is_default_table_csv(path: &Path) -> bool {
    path == Path::new(DEFAULT_TABLE_CSV)
}

impl Default for TissueConfig {
    fn default() -> Self {
        let mc = ParameterSet::MillerChinzei2002.ogden();
        Self {
            law: LawKind::Ogden,
            parameter_set: "miller_chinzei2002".into(),
            mu_pa: mc.mu_pa,
            alpha: mc.alpha,
            table_csv: PathBuf::from(DEFAULT_TABLE_CSV),
            table_p_max_pa: mc.nominal_stress_pa(2.0),
            l0_m: 0.020,
            loading: Loading::Tension,
            area_m2: 8.0e-4,
            viscoelastic: false,
            prony: Prony::miller_chinzei(),
        }
    }
}

impl TissueConfig {
    /// Build the tissue, loading a table if configured.
    pub fn build(&self) -> Result<Tissue> {
        for (field, v) in [("tissue.l0_m", self.l0_m), ("tissue.area_m2", self.area_m2)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::invalid(field, v, "must be a positive finite number"));
            }
        }
        let law = match self.law {
            LawKind::Ogden => {
                let ogden = if self.parameter_set == "custom" {
                    Ogden {
                        mu_pa: self.mu_pa,
                        alpha: self.alpha,
                    }
                } else {
                    let set: ParameterSet = serde_json::from_value(serde_json::Value::String(
                        self.parameter_set.clone(),
                    ))
                    .map_err(|_| {
                        Error::invalid(
                            "tissue.parameter_set",
                            &self.parameter_set,
                            format!(
                                "unknown set (expected one of: {})",
                                ParameterSet::CUSTOM_OR_NAMES.join(", ")
                            ),
                        )
                    })?;
                    set.ogden()
                };
                if !(ogden.mu_pa.is_finite() && ogden.mu_pa > 0.0) {
                    return Err(Error::invalid(
                        "tissue.mu_pa",
                        ogden.mu_pa,
                        "must be positive",
                    ));
                }
                if !(ogden.alpha.is_finite() && ogden.alpha != 0.0) {
                    return Err(Error::invalid(
                        "tissue.alpha",
                        ogden.alpha,
                        "must be finite and non-zero",
                    ));
                }
                TissueLaw::Ogden(ogden)
            }
            LawKind::Table => {
                // A file that cannot be read stays an I/O error (a missing
                // one is Python's FileNotFoundError), named with its key.
                let table = ForceTable::load(&self.table_csv, self.table_p_max_pa).map_err(
                    |e| match e {
                        Error::Io { path, message } => Error::Io {
                            path,
                            message: format!("{message} (tissue.table_csv)"),
                        },
                        e => e,
                    },
                )?;
                TissueLaw::Table(table)
            }
        };
        let viscoelastic = if self.viscoelastic {
            let p = &self.prony;
            if p.g.len() != p.tau_s.len() || p.g.is_empty() {
                return Err(Error::invalid(
                    if p.g.is_empty() {
                        "tissue.prony.g"
                    } else {
                        "tissue.prony.tau_s"
                    },
                    format!("{} g, {} tau_s", p.g.len(), p.tau_s.len()),
                    "needs as many g as tau_s, at least one",
                ));
            }
            if p.g.iter().any(|g| !(g.is_finite() && *g > 0.0)) || p.g_inf() <= 0.0 {
                return Err(Error::invalid(
                    "tissue.prony.g",
                    format!("{:?}", p.g),
                    "each in (0, 1), sum below 1",
                ));
            }
            if p.tau_s.iter().any(|t| !(t.is_finite() && *t > 0.0)) {
                return Err(Error::invalid(
                    "tissue.prony.tau_s",
                    format!("{:?}", p.tau_s),
                    "each positive",
                ));
            }
            Some(p.clone())
        } else {
            None
        };
        Ok(Tissue {
            law,
            l0_m: self.l0_m,
            loading: self.loading,
            area_m2: self.area_m2,
            viscoelastic,
        })
    }
}

/// Everything a run needs, resolved from a preset and a config file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// The preset the rest was patched onto.
    pub preset: Preset,
    /// The task.
    pub task: Task,
    /// The tissue.
    pub tissue: TissueConfig,
    /// Per-episode tissue and sensor draws (off except in `robust`).
    pub randomization: Randomization,
    /// The arm co-simulation's physics step (`[arm]`), read wherever a run
    /// builds the arm environment.
    #[serde(default)]
    pub arm: ArmConfig,
}

/// The arm co-simulation's settings a config file may set (`[arm]`): its
/// physics step. The rest of `ArmParams` keeps its defaults.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArmConfig {
    /// rapier's physics step, s. Default 0.001: Eq. 1's `J` through the arm
    /// within 0.35% of a 0.5 ms, 4-iteration reference. 0.002 runs the arm
    /// twice as fast and is 1.02% off that reference. The seed's 20 ms
    /// control period must be a whole number of steps, from 10 (2 ms) to 20
    /// (1 ms): the range over which the shield's substep guard was searched
    /// for violations (`cargo run --release -p experiments -- guard_search --substeps N`,
    /// `tests/spec/shield.rs`).
    pub physics_step_s: f64,
}

impl Default for ArmConfig {
    fn default() -> Self {
        Self {
            physics_step_s: 0.001,
        }
    }
}

impl ArmConfig {
    /// The control period the step divides, s (`ArmParams::ts_s`'s default;
    /// the arm environment scales the count to the task's own period).
    const PERIOD_S: f64 = 0.02;
    /// Fewest and most physics steps per 20 ms the guard was searched at.
    pub const SUBSTEPS_RANGE: (u32, u32) = (10, 20);

    /// Physics steps per 20 ms of control time.
    pub fn substeps(&self) -> Result<u32> {
        let dt = self.physics_step_s;
        let (lo, hi) = Self::SUBSTEPS_RANGE;
        let n = Self::PERIOD_S / dt;
        let whole = n.round();
        if !(dt.is_finite() && dt > 0.0) || (n - whole).abs() > 1e-6 * whole.max(1.0) {
            return Err(Error::invalid(
                "arm.physics_step_s",
                dt,
                "must divide the 0.02 s control period into a whole number of steps",
            ));
        }
        if whole < f64::from(lo) || whole > f64::from(hi) {
            return Err(Error::invalid(
                "arm.physics_step_s",
                dt,
                format!(
                    "0.02 s / step must be from {lo} to {hi} (1 ms to 2 ms): the range over \
                     which the substep guard was searched; this gives {whole}"
                ),
            ));
        }
        Ok(whole as u32)
    }

    /// The arm's parameters: the defaults at this physics step.
    pub fn params(&self) -> Result<ArmParams> {
        Ok(ArmParams {
            substeps: self.substeps()?,
            ..ArmParams::default()
        })
    }
}

impl Config {
    /// A preset's configuration. The `paper` preset uses the tabulated
    /// Miller-Chinzei curve (the seed's `OgdenModelData` route).
    pub fn preset(preset: Preset) -> Self {
        let mut tissue = TissueConfig::default();
        if preset == Preset::Paper {
            tissue.law = LawKind::Table;
        }
        let clinical = matches!(
            preset,
            Preset::Clinical | Preset::ClinicalRobust | Preset::Surgery
        );
        if clinical {
            // The blade compresses human cortex (Budday 2017, fitted in
            // compression), relaxing over minutes (Prony::clinical). L0 sets
            // the unrelaxed pressure at the 10 mm exposure to 30.1 mmHg,
            // inside the clinically measured 12-38 mmHg and over the 20 mmHg
            // limit: opening fast is unsafe, waiting for relaxation pays.
            // The exposure is a 15.9% compression: Budday's fits are
            // reported to about 10%, so this extrapolates mildly.
            let set = ParameterSet::Budday2017CortexCompression;
            tissue.parameter_set = set.name().into();
            let o = set.ogden();
            tissue.mu_pa = o.mu_pa;
            tissue.alpha = o.alpha;
            tissue.loading = Loading::Compression;
            tissue.l0_m = CLINICAL_L0_M;
            tissue.viscoelastic = true;
            tissue.prony = Prony::clinical();
        }
        let randomization = match preset {
            Preset::Robust => Randomization {
                enabled: true,
                ..Randomization::default()
            },
            // Patients: stiffness x0.7-1.4 and alpha -20 to -13.5 around
            // Budday's cortex (their regions span -15.5 to -22.8 in
            // compression), L0 +-8%, relaxation times x0.5-2 (Hongo's 6.6 min
            // is a mean), mean arterial pressure over the anaesthetic range,
            // sensor noise as in `robust`.
            // The surgery benchmark's hidden patients: `clinical-robust`'s
            // draws; the blood pressure is the procedure's trace instead.
            Preset::Surgery => Randomization {
                mean_arterial_mmhg: None,
                ..Self::preset(Preset::ClinicalRobust).randomization
            },
            Preset::ClinicalRobust => Randomization {
                enabled: true,
                mu_scale: [0.7, 1.4],
                alpha: [-20.0, -13.5],
                l0_m: [0.058, 0.068],
                literature_probability: 0.0,
                viscoelastic_probability: 1.0,
                tau_scale: [0.5, 2.0],
                mean_arterial_mmhg: Some(crate::ischaemia::MEAN_ARTERIAL_RANGE_MMHG),
                ..Randomization::default()
            },
            _ => Randomization::default(),
        };
        Self {
            preset,
            task: Task::preset(preset),
            tissue,
            randomization,
            arm: ArmConfig::default(),
        }
    }

    /// Load a TOML file: its `preset` key (or `default_preset`) gives the
    /// base, its other keys patch it. Unknown keys and wrong types are
    /// errors naming the file and the key.
    pub fn load(path: &Path, default_preset: Preset) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        let source = path.display().to_string();
        let mut user = Self::table(&text, &source)?;
        user.remove("train");
        Self::resolve_paths(&mut user, path);
        Self::from_table(user, &source, default_preset)
    }

    /// A relative `tissue.table_csv` in the file at `path` names a file
    /// beside it: made absolute from the file's own folder.
    pub(crate) fn resolve_paths(user: &mut toml::Table, path: &Path) {
        let dir = path
            .parent()
            .map(|d| {
                if d.as_os_str().is_empty() {
                    Path::new(".")
                } else {
                    d
                }
            })
            .unwrap_or(Path::new("."));
        let dir = std::fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf());
        if let Some(toml::Value::Table(tissue)) = user.get_mut("tissue") {
            if let Some(toml::Value::String(csv)) = tissue.get_mut("table_csv") {
                let p = Path::new(csv.as_str());
                if p.is_relative() {
                    *csv = dir.join(p).display().to_string();
                }
            }
        }
    }

    /// Parse TOML text; `source` names it in errors. A `[train]` table (a
    /// run's `config.toml` holds one) is `train`'s to read and is skipped.
    pub fn parse(text: &str, source: &str, default_preset: Preset) -> Result<Self> {
        let mut user = Self::table(text, source)?;
        user.remove("train");
        Self::from_table(user, source, default_preset)
    }

    /// Parse TOML text into a table; `source` names it in errors.
    pub(crate) fn table(text: &str, source: &str) -> Result<toml::Table> {
        text.parse()
            .map_err(|e: toml::de::Error| Error::config(source, e.message().to_string()))
    }

    fn from_table(user: toml::Table, source: &str, default_preset: Preset) -> Result<Self> {
        let config = Self::merged(user, source, default_preset)?;
        config.validate()?;
        Ok(config)
    }

    /// The preset named by `user`'s `preset` key (or `default_preset`)
    /// patched by `user`'s other keys, not yet validated.
    pub(crate) fn merged(user: toml::Table, source: &str, default_preset: Preset) -> Result<Self> {
        let cfg_err = |message: String| Error::Config {
            path: source.into(),
            message,
        };
        let preset = match user.get("preset") {
            None => default_preset,
            Some(toml::Value::String(s)) => s.parse()?,
            Some(v) => return Err(cfg_err(format!("`preset` must be a string, found {v}"))),
        };
        let base = Self::preset(preset);
        let mut merged = base.tree();
        merge(&mut merged, &user, "").map_err(cfg_err)?;
        // The path of the field at fault (`task.clinical.surgery.pause_s`):
        // serde's own message does not say where.
        let config: Config = serde_path_to_error::deserialize(toml::Value::Table(merged)).map_err(
            |e: serde_path_to_error::Error<toml::de::Error>| {
                cfg_err(format!("`{}`: {}", e.path(), e.inner().message()))
            },
        )?;
        Ok(config)
    }

    /// Check every field.
    pub fn validate(&self) -> Result<()> {
        self.task.validate()?;
        let tissue = self.tissue.build()?;
        self.randomization.validate("randomization")?;
        self.arm.substeps()?;
        self.check_travel(&tissue)?;
        Ok(())
    }

    /// In compression the stretch `l = 1 - x / L0` must stay positive over
    /// the whole travel `0 <= x <= task.deformation_limit_m` (the shield
    /// never steps past it), for the nominal tissue and for every `L0` a
    /// randomised episode can draw; a table law must tabulate the
    /// stretches the travel reaches, since it is held flat beyond its ends.
    /// Tension needs neither check: `l >= 1` throughout, as before.
    fn check_travel(&self, tissue: &Tissue) -> Result<()> {
        if tissue.loading == Loading::Tension {
            return Ok(());
        }
        let limit_m = self.task.deformation_limit_m;
        if limit_m >= tissue.l0_m {
            return Err(Error::invalid(
                "tissue.loading",
                tissue.loading.name(),
                format!(
                    "compression needs task.deformation_limit_m ({limit_m} m) below \
                     tissue.l0_m ({} m): at the limit the stretch 1 - x / L0 would be {} \
                     (the column crushed)",
                    tissue.l0_m,
                    1.0 - limit_m / tissue.l0_m
                ),
            ));
        }
        let r = &self.randomization;
        if r.enabled && limit_m >= r.l0_m[0] {
            return Err(Error::invalid(
                "randomization.l0_m",
                format!("[{}, {}]", r.l0_m[0], r.l0_m[1]),
                format!(
                    "in compression every drawn L0 must exceed task.deformation_limit_m \
                     ({limit_m} m), or the stretch 1 - x / L0 reaches 0"
                ),
            ));
        }
        if let TissueLaw::Table(t) = &tissue.law {
            let needed = tissue.stretch(limit_m);
            if t.stretch[0] > needed {
                return Err(Error::invalid(
                    "tissue.table_csv",
                    &t.source,
                    format!(
                        "in compression the table must start at a stretch of at most {needed} \
                         (1 - task.deformation_limit_m / l0_m); it starts at {}",
                        t.stretch[0]
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The configuration as a TOML tree with every key, the packaged
    /// table's path too (what a file may set: the loader merges a file into
    /// its preset's tree).
    pub fn tree(&self) -> toml::Table {
        let mut tree = toml::Table::try_from(self).expect("a config always serialises");
        if let Some(toml::Value::Table(tissue)) = tree.get_mut("tissue") {
            tissue
                .entry("table_csv")
                .or_insert_with(|| self.tissue.table_csv.display().to_string().into());
        }
        tree
    }

    /// The resolved configuration as TOML (the packaged table's path left
    /// out: see [`TissueConfig::table_csv`]).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a config always serialises")
    }
}
