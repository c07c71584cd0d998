//! Resolving a configuration: one road from what the user said (a preset, a
//! TOML file with its `[train]` table, dotted overrides, a target, the
//! Python package's copy of the force table) to a validated task, tissue and
//! training configuration. The command line, the sweep engine, the trial
//! and the Python package all resolve through [`Request::resolve`].
//!
//! Precedence, lowest first: the preset (`--preset`, or the default), the
//! file's own `preset` key, the file's other keys, the dotted overrides,
//! `x_desired_m`, `max_episodes`.

use std::collections::BTreeMap;
use std::path::PathBuf;

use crate::config::{Config, LawKind};
use crate::error::{Error, Result};
use crate::task::{Preset, Target};
use crate::train::TrainConfig;

/// The path, relative to the repository, of the `paper` preset's force
/// table; a configuration naming a missing file at this path is given the
/// packaged copy ([`Request::packaged_table`]).
pub const PAPER_TABLE_REL: &str = "assets/ogden_miller_chinzei.csv";

/// How errors name [`Request::x_desired_m`]: the command line's option
/// (the Python package names its own argument).
pub const X_DESIRED_FLAG: &str = "--x-desired";

/// What the user asked for. `Request::default()` is the `variational`
/// preset as it stands.
#[derive(Clone, Debug)]
pub struct Request {
    /// The preset (`--preset`); the file's own `preset` key wins over it.
    pub preset: Option<Preset>,
    /// The preset when neither `preset` nor the file names one.
    pub default_preset: Preset,
    /// A TOML file patching the preset; its `[train]` table patches the
    /// preset's training settings.
    pub file: Option<PathBuf>,
    /// Dotted keys (`"tissue.mu_pa"`, `"train.agent.tau"`) patching the
    /// file; `train.*` keys patch the training settings.
    pub overrides: BTreeMap<String, toml::Value>,
    /// Names the overrides in errors when there is no file.
    pub overrides_source: String,
    /// A fixed target displacement, m, replacing the task's.
    pub x_desired_m: Option<f64>,
    /// Caps the training episodes.
    pub max_episodes: Option<usize>,
    /// A copy of the `paper` preset's force table, used when the configured
    /// table is missing and its path ends in [`PAPER_TABLE_REL`] (the Python
    /// package runs from anywhere).
    pub packaged_table: Option<PathBuf>,
}

impl Default for Request {
    fn default() -> Self {
        Self {
            preset: None,
            default_preset: Preset::Variational,
            file: None,
            overrides: BTreeMap::new(),
            overrides_source: "overrides".into(),
            x_desired_m: None,
            max_episodes: None,
            packaged_table: None,
        }
    }
}

/// A resolved, validated configuration.
#[derive(Clone, Debug)]
pub struct Resolved {
    /// The task, tissue and randomisation.
    pub config: Config,
    /// The training settings: the preset's, patched by `[train]` and the
    /// `train.*` overrides.
    pub train: TrainConfig,
    /// Whether the file held a `[train]` table or `train.*` overrides were
    /// given (otherwise `train` is the preset's own).
    pub train_patched: bool,
}

impl Request {
    /// A preset as it stands.
    pub fn preset(preset: Preset) -> Self {
        Self {
            preset: Some(preset),
            ..Self::default()
        }
    }

    /// `preset` patched by dotted `overrides`; `source` names them in errors.
    pub fn with_overrides(
        preset: Preset,
        overrides: &BTreeMap<String, toml::Value>,
        source: &str,
    ) -> Self {
        Self {
            preset: Some(preset),
            overrides: overrides.clone(),
            overrides_source: source.into(),
            ..Self::default()
        }
    }

    /// Resolve and validate. Errors name the file (or the overrides'
    /// source), the key and the value.
    pub fn resolve(&self) -> Result<Resolved> {
        let preset = self.preset.unwrap_or(self.default_preset);
        let (mut user, source) = match &self.file {
            Some(path) => {
                let source = path.display().to_string();
                let text =
                    std::fs::read_to_string(path).map_err(|e| Error::io(&source, e.to_string()))?;
                let mut user = Config::table(&text, &source)?;
                Config::resolve_paths(&mut user, path);
                (user, source)
            }
            None => (toml::Table::new(), self.overrides_source.clone()),
        };
        for (k, v) in &self.overrides {
            set_dotted(&mut user, k, v.clone());
        }
        let train_table = match user.remove("train") {
            None => None,
            Some(toml::Value::Table(t)) => Some(t),
            Some(v) => {
                return Err(Error::config(
                    source,
                    format!("`train` must be a table, found {v}"),
                ))
            }
        };
        let mut config = Config::merged(user, &source, preset)?;
        if let Some(x) = self.x_desired_m.filter(|x| !(x.is_finite() && *x > 0.0)) {
            return Err(Error::invalid(
                X_DESIRED_FLAG,
                x,
                "must be a positive, finite target displacement in metres",
            ));
        }
        if let Some(x_d_m) = self.x_desired_m {
            config.task.target = Target::Fixed { x_d_m };
        }
        if let Some(copy) = &self.packaged_table {
            let t = &config.tissue;
            if t.law == LawKind::Table
                && !t.table_csv.exists()
                && t.table_csv.ends_with(PAPER_TABLE_REL)
            {
                config.tissue.table_csv = copy.clone();
            }
        }
        // Only what the file or the overrides set can be out of range (the
        // presets validate), so range errors name them; with neither, the
        // field speaks for itself.
        let named = |e: Error| match (&e, self.x_desired_m) {
            // `x_desired_m` (`--x-desired`) replaced the file's target.
            (Error::Invalid { field, reason, .. }, Some(x)) if field.starts_with("task.target") => {
                Error::invalid(X_DESIRED_FLAG, x, reason.clone())
            }
            _ if self.file.is_some() || !self.overrides.is_empty() => e.in_source(&source),
            _ => e,
        };
        config.validate().map_err(named)?;
        let mut train = match &train_table {
            Some(t) => train_config_with(config.preset, t, &source)?,
            None => TrainConfig::preset(config.preset),
        };
        if let Some(n) = self.max_episodes {
            train.max_episodes = n;
        }
        train.validate().map_err(named)?;
        Ok(Resolved {
            config,
            train,
            train_patched: train_table.is_some(),
        })
    }
}

/// Patch `base` with `user` key by key (unknown keys surface when the result
/// is deserialised with `deny_unknown_fields`; an integer patches a float).
pub(crate) fn overlay(base: &mut toml::Table, user: &toml::Table) {
    for (k, v) in user {
        match (base.get_mut(k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(u)) => overlay(b, u),
            (Some(toml::Value::Float(_)), toml::Value::Integer(i)) => {
                base.insert(k.clone(), toml::Value::Float(*i as f64));
            }
            _ => {
                base.insert(k.clone(), v.clone());
            }
        }
    }
}

/// A preset's training settings patched by a `[train]` table from `source`
/// (not yet validated).
pub fn train_config_with(preset: Preset, user: &toml::Table, source: &str) -> Result<TrainConfig> {
    let mut base =
        toml::Table::try_from(TrainConfig::preset(preset)).expect("a train config serialises");
    overlay(&mut base, user);
    serde_path_to_error::deserialize(toml::Value::Table(base)).map_err(
        |e: serde_path_to_error::Error<toml::de::Error>| {
            Error::config(
                source,
                format!("[train]: `train.{}`: {}", e.path(), e.inner().message()),
            )
        },
    )
}

/// Set a dotted key (`a.b.c`) in a nested table.
pub(crate) fn set_dotted(table: &mut toml::Table, key: &str, value: toml::Value) {
    let mut parts = key.split('.').peekable();
    let mut t = table;
    while let Some(p) = parts.next() {
        if parts.peek().is_none() {
            t.insert(p.to_string(), value);
            return;
        }
        let entry = t
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        if !entry.is_table() {
            *entry = toml::Value::Table(toml::Table::new());
        }
        t = entry.as_table_mut().expect("a table");
    }
}

/// `preset` patched by the dotted `overrides`, validated (the sweep's jobs
/// and the trial's road); `source` names the overrides in errors.
pub fn resolve_overrides(
    preset: Preset,
    overrides: &BTreeMap<String, toml::Value>,
    source: &str,
) -> Result<(Config, TrainConfig)> {
    let r = Request::with_overrides(preset, overrides, source).resolve()?;
    Ok((r.config, r.train))
}
