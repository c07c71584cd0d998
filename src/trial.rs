//! One trial of a sweep or a hyperparameter search: a preset patched by
//! dotted keys (`"train.agent.tau"`, `"tissue.mu_pa"`), trained in-process
//! on the kinematic environment from one seed, and the kept agent evaluated
//! on its own task against Eq. 1. `neuroretract sweep` runs its jobs through
//! it, and the Python package's Optuna study calls it for every trial.

use std::collections::BTreeMap;
use std::time::Instant;

use serde::Serialize;

use crate::config::Config;
use crate::control::{rollout, Eq1};
use crate::env::{Env, KinematicEnv};
use crate::error::{Error, Result};
use crate::task::Preset;
use crate::train::{train, Outcome, Quiet, TrainConfig};

/// Patch `base` with `user` key by key (unknown keys surface when the result
/// is deserialised with `deny_unknown_fields`; an integer patches a float).
pub fn overlay(base: &mut toml::Table, user: &toml::Table) {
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
    toml::Value::Table(base)
        .try_into()
        .map_err(|e: toml::de::Error| Error::config(source, format!("[train]: {}", e.message())))
}

/// Set a dotted key (`a.b.c`) in a nested table.
pub fn set_dotted(table: &mut toml::Table, key: &str, value: toml::Value) {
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

/// `preset` patched by the dotted `overrides` (`train.*` keys patch the
/// training settings, the others the task, tissue and randomisation),
/// validated; `source` names the overrides in errors.
pub fn resolve(
    preset: Preset,
    overrides: &BTreeMap<String, toml::Value>,
    source: &str,
) -> Result<(Config, TrainConfig)> {
    let mut user = toml::Table::new();
    user.insert("preset".into(), toml::Value::String(preset.name().into()));
    for (k, v) in overrides {
        set_dotted(&mut user, k, v.clone());
    }
    let train_table = match user.remove("train") {
        Some(toml::Value::Table(t)) => t,
        _ => toml::Table::new(),
    };
    let text = toml::to_string(&user).map_err(|e| Error::config(source, e.to_string()))?;
    let config = Config::parse(&text, source, preset)?;
    let train_cfg = train_config_with(preset, &train_table, source)?;
    train_cfg.validate()?;
    Ok((config, train_cfg))
}

/// What a trial measured.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TrialResult {
    /// Mean over the evaluation episodes of `J / J_eq1` (Eq. 1 on the same
    /// episode).
    #[serde(rename = "J_ratio")]
    pub j_ratio: f64,
    /// Fraction of evaluation episodes that succeeded.
    pub success_rate: f64,
    /// Evaluation episodes (seeds `0..n`).
    pub episodes: u64,
    /// Training episodes run.
    pub train_episodes: usize,
    /// Training wall time, s.
    pub train_wall_s: f64,
    /// Evaluation wall time, s.
    pub eval_wall_s: f64,
}

/// Train on the kinematic environment of `config` from `seed` and evaluate
/// the kept agent on `eval_episodes` seeds of its own task against Eq. 1.
pub fn train_and_evaluate(
    config: &Config,
    train_cfg: &TrainConfig,
    seed: u64,
    eval_episodes: u64,
) -> Result<(Outcome, TrialResult)> {
    let tissue = config.tissue.build()?;
    let mut env = KinematicEnv::new(config.task.clone(), tissue)
        .with_randomization(config.randomization.clone());
    let out = train(&mut env, train_cfg, seed, None, &mut Quiet);
    let mut policy = crate::agent::Policy::new(out.kept().actor.clone(), env.task());
    let mut eq1 = Eq1::for_task(&config.task);
    let start = Instant::now();
    let n = eval_episodes.max(1);
    let (mut ratio_sum, mut successes) = (0.0, 0u64);
    for s in 0..n {
        let r = rollout(&mut env, &mut policy, s);
        let e = rollout(&mut env, &mut eq1, s);
        ratio_sum += r.j / e.j;
        successes += u64::from(r.success);
    }
    let result = TrialResult {
        j_ratio: ratio_sum / n as f64,
        success_rate: successes as f64 / n as f64,
        episodes: n,
        train_episodes: out.summary.episodes,
        train_wall_s: out.summary.wall_s,
        eval_wall_s: start.elapsed().as_secs_f64(),
    };
    Ok((out, result))
}
