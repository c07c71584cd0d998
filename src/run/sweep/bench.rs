//! Bench sweeps: a `[bench]` table planned as shards of held-out patients
//! per controller (yardsticks, agents, the yardsticks themselves tuned or
//! rescored), and a shard's scoring.

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};
use serde_json::json;

use super::Job;
use crate::error::{Error, Result};

/// A bench job's patients and controller.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BenchShard {
    /// The suite.
    pub suite: crate::bench::Suite,
    /// The environment.
    pub env: crate::env::EnvKind,
    /// The yardstick scored, or None for the agent.
    pub controller: Option<crate::bench::Yardstick>,
    /// The agent's run folder (absolute), when no yardstick.
    pub agent: Option<PathBuf>,
    /// The shard's first held-out patient (0 is the first held-out seed).
    pub first_patient: usize,
    /// The shard's patients.
    pub patients: usize,
    /// The whole run's patients (of this controller).
    pub total_patients: usize,
    /// The parameters a yardstick scores with, fixed when planned.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub params: Option<crate::bench::TunedParams>,
}

impl BenchShard {
    /// The controller's name on the scorecard (as `bench` names it).
    pub fn name(&self) -> String {
        match (&self.controller, &self.agent) {
            // As `bench --controller` names it: run now, beside its cached self.
            (Some(y), _) => format!("{} (run now)", y.name()),
            (None, Some(a)) => format!("agent {}", a.display()),
            (None, None) => "?".into(),
        }
    }
}

/// How a bench sweep treats the suite's yardsticks.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum YardsticksMode {
    /// Tune them on the suite's training patients when the sweep is planned
    /// (as `bench tune` does), then score every one on the held-out
    /// patients as jobs: a `bench tune` spread over jobs.
    Tune,
    /// Score every one again with the parameters of the suite's shipped
    /// yardsticks file, as jobs: a `bench --recompute` spread over jobs.
    Recompute,
}

/// A bench sweep's yardsticks, scored as its jobs: the report writes them
/// as a yardsticks file (`DIR/yardsticks.json`, the format of
/// `bench/SUITE.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SweepYardsticks {
    /// Tuned when planned, or the shipped file's parameters.
    pub mode: YardsticksMode,
    /// The parameters every yardstick job scores with.
    pub params: crate::bench::TunedParams,
    /// The training patients they were tuned on (seeds `0..n`).
    pub training_patients: u64,
    /// The held-out patients each yardstick is scored on.
    pub patients: usize,
    /// The held-out patients the oracle is solved for (0: none).
    pub oracle_patients: usize,
}

/// A list of strings from a string or an array of strings, duplicates
/// refused.
fn strings_of(t: &toml::Table, k: &str, source: &str) -> Result<Vec<String>> {
    let v: Vec<String> = match t.get(k) {
        None => Vec::new(),
        Some(toml::Value::String(s)) => vec![s.clone()],
        Some(toml::Value::Array(a)) if !a.is_empty() => a
            .iter()
            .map(|x| {
                x.as_str().map(str::to_string).ok_or_else(|| {
                    Error::config(
                        source,
                        format!("`bench.{k}` entries must be strings, found {x}"),
                    )
                })
            })
            .collect::<Result<_>>()?,
        Some(v) => {
            return Err(Error::config(
                source,
                format!("`bench.{k}` must be a string or a non-empty list of strings, found {v}"),
            ))
        }
    };
    for (i, x) in v.iter().enumerate() {
        if v[..i].contains(x) {
            return Err(Error::config(
                source,
                format!("`bench.{k}` lists {x:?} twice"),
            ));
        }
    }
    Ok(v)
}

/// The jobs of a `[bench]` sweep table, every field checked (the suite, the
/// controllers against the suite and its yardsticks file, the agents
/// against the suite's task) before anything is written; with
/// `yardsticks = "tune"`, the yardsticks tuned on the suite's training
/// patients.
pub(super) fn plan_bench(
    b: &toml::Value,
    source: &str,
    max_jobs: usize,
) -> Result<(Vec<Job>, Option<SweepYardsticks>)> {
    use crate::bench::{Suite, Yardstick, Yardsticks, MAX_PATIENTS};
    let t = b
        .as_table()
        .ok_or_else(|| Error::config(source, "`bench` must be a table"))?;
    const KEYS: [&str; 8] = [
        "suite",
        "controller",
        "agent",
        "yardsticks",
        "patients",
        "oracle_patients",
        "shards",
        "env",
    ];
    for k in t.keys() {
        if !KEYS.contains(&k.as_str()) {
            return Err(Error::config(
                source,
                format!("unknown key `bench.{k}` (expected {})", KEYS.join(", ")),
            ));
        }
    }
    let string = |k: &str| -> Result<Option<&str>> {
        match t.get(k) {
            None => Ok(None),
            Some(v) => v.as_str().map(Some).ok_or_else(|| {
                Error::config(source, format!("`bench.{k}` must be a string, found {v}"))
            }),
        }
    };
    let int = |k: &str, lo: i64, hi: i64| -> Result<Option<usize>> {
        match t.get(k) {
            None => Ok(None),
            Some(v) => v
                .as_integer()
                .filter(|i| (lo..=hi).contains(i))
                .map(|i| Some(i as usize))
                .ok_or_else(|| {
                    Error::config(
                        source,
                        format!("`bench.{k}` must be an integer from {lo} to {hi}, found {v}"),
                    )
                }),
        }
    };
    let suite: Suite = string("suite")?
        .ok_or_else(|| Error::config(source, "`bench.suite` is missing"))?
        .parse()
        .map_err(|e: Error| Error::config(source, format!("`bench.suite`: {e}")))?;
    let env = match string("env")? {
        None | Some("kinematic") => crate::env::EnvKind::Kinematic,
        Some("arm") => crate::env::EnvKind::Arm,
        Some(other) => {
            return Err(Error::config(
                source,
                format!("`bench.env` = {other:?}: expected \"kinematic\" or \"arm\""),
            ))
        }
    };
    let mode = match string("yardsticks")? {
        None => None,
        Some("tune") => Some(YardsticksMode::Tune),
        Some("recompute") => Some(YardsticksMode::Recompute),
        Some(other) => {
            return Err(Error::config(
                source,
                format!(
                    "`bench.yardsticks` = {other:?}: expected \"tune\" (tune them on the \
                     training patients, then score them as jobs) or \"recompute\" (score them \
                     again with the shipped parameters)"
                ),
            ))
        }
    };
    let controllers = strings_of(t, "controller", source)?;
    let agents = strings_of(t, "agent", source)?;
    if mode.is_some() && !controllers.is_empty() {
        return Err(Error::config(
            source,
            "`bench.controller` with `bench.yardsticks`: the yardsticks sweep scores every \
             yardstick already; leave `controller` out",
        ));
    }
    if mode.is_none() && controllers.is_empty() && agents.is_empty() {
        return Err(Error::config(
            source,
            "`bench` needs at least one of `controller` (a yardstick's name or a list), \
             `agent` (a run folder or a list: a learner's seeds) and `yardsticks` \
             (\"tune\" or \"recompute\")",
        ));
    }
    let patients = int("patients", 1, MAX_PATIENTS as i64)?.unwrap_or(suite.default_patients(env));
    let shards = int("shards", 1, patients as i64)?.unwrap_or(10.min(patients));
    // The yardsticks' parameters, fixed in the plan: every job scores
    // with the same ones whatever the shipped file says when it runs.
    let mut controller_params = None;
    let mut scored: Vec<(Option<Yardstick>, Option<PathBuf>, usize)> = Vec::new();
    for c in &controllers {
        let y = <Yardstick as clap::ValueEnum>::from_str(c, false)
            .ok()
            .filter(|y| suite.yardstick_names().contains(&y.name()))
            .ok_or_else(|| {
                Error::config(
                    source,
                    format!(
                        "`bench.controller` = {c:?}: not a yardstick of `{}` (its \
                         yardsticks: {})",
                        suite.name(),
                        suite.yardstick_names().join(", ")
                    ),
                )
            })?;
        scored.push((Some(y), None, patients));
    }
    if !agents.is_empty() || !controllers.is_empty() || mode == Some(YardsticksMode::Recompute) {
        // The shipped file: the scorecard's yardsticks (and the parameters
        // of the controllers and of a recompute).
        controller_params = Some(Yardsticks::load_for(suite, env)?.params);
    }
    let mut canonical = Vec::new();
    for a in &agents {
        let path = std::fs::canonicalize(a).map_err(|e| Error::Io {
            path: a.to_string(),
            message: format!("`bench.agent`: {e}"),
        })?;
        if canonical.contains(&path) {
            return Err(Error::config(
                source,
                format!("`bench.agent` lists {} twice", path.display()),
            ));
        }
        let probe = env.build(&suite.config(), None)?;
        crate::bench::agent_policy(&path, probe.env_ref())?;
        canonical.push(path.clone());
        scored.push((None, Some(path), patients));
    }
    let oracle_patients = match int("oracle_patients", 0, patients as i64)? {
        Some(_) if mode.is_none() => {
            return Err(Error::config(
                source,
                "`bench.oracle_patients` goes with `bench.yardsticks` (a controller \
                 `oracle` is scored on `patients`)",
            ))
        }
        Some(n) if n > 0 && !suite.has_oracle() => {
            return Err(Error::config(
                source,
                format!(
                    "`bench.oracle_patients` = {n}: the `{}` suite has no oracle (pass 0)",
                    suite.name()
                ),
            ))
        }
        Some(n) => n,
        None if suite.has_oracle() => crate::bench::ORACLE_PATIENTS.min(patients),
        None => 0,
    };
    let yardsticks = match mode {
        None => None,
        Some(mode) => {
            let params = match mode {
                YardsticksMode::Recompute => controller_params.clone().expect("loaded above"),
                YardsticksMode::Tune => {
                    eprintln!(
                        "tuning the {} yardsticks on {} training patients",
                        suite.name(),
                        suite.training_patients()
                    );
                    crate::bench::tune(suite)?
                }
            };
            Some(SweepYardsticks {
                mode,
                params,
                training_patients: suite.training_patients(),
                patients,
                oracle_patients,
            })
        }
    };
    let mut groups: Vec<(Option<Yardstick>, Option<PathBuf>, usize)> = Vec::new();
    if yardsticks.is_some() {
        groups.extend(
            suite
                .yardsticks()
                .iter()
                .map(|&y| (Some(y), None, patients)),
        );
        if oracle_patients > 0 {
            groups.push((Some(Yardstick::Oracle), None, oracle_patients));
        }
    }
    groups.extend(scored);
    let count: usize = groups.iter().map(|g| shards.min(g.2)).sum();
    if count > max_jobs {
        return Err(Error::invalid(
            "--max-jobs",
            max_jobs,
            format!("{source} plans {count} jobs; pass a larger --max-jobs to plan them"),
        ));
    }
    let mut jobs = Vec::with_capacity(count);
    for (controller, agent, n) in groups {
        let params = match (&yardsticks, controller) {
            (_, None) => None,
            (Some(y), Some(_)) => Some(y.params.clone()),
            (None, Some(_)) => controller_params.clone(),
        };
        let name = match (&controller, &agent) {
            (Some(y), _) => y.name().to_string(),
            (_, Some(a)) => format!("agent {}", a.display()),
            _ => unreachable!("a controller or an agent"),
        };
        let k_shards = shards.min(n);
        for k in 0..k_shards {
            let (first, end) = (k * n / k_shards, (k + 1) * n / k_shards);
            jobs.push(Job {
                index: jobs.len(),
                config_id: format!("bench {} {name}", suite.name()),
                preset: suite.preset().name().to_string(),
                seed: 0,
                overrides: BTreeMap::new(),
                eval_episodes: 0,
                bench: Some(BenchShard {
                    suite,
                    env,
                    controller,
                    agent: agent.clone(),
                    first_patient: first,
                    patients: end - first,
                    total_patients: n,
                    params: params.clone(),
                }),
            });
        }
    }
    Ok((jobs, yardsticks))
}

/// Score a bench job's shard: its per-patient scores, in the seeds' order.
pub(super) fn bench_shard(b: &BenchShard) -> Result<serde_json::Map<String, serde_json::Value>> {
    use crate::bench::{agent_policy, score, yardstick, Driven, Yardsticks};
    let params = match (&b.params, b.controller) {
        (Some(p), _) => p.clone(),
        // A plan without parameters (an agent's shard, or a plan of an
        // earlier version): the shipped file's.
        (None, Some(_)) => Yardsticks::load_for(b.suite, b.env)?.params,
        (None, None) => Default::default(),
    };
    let seeds: Vec<u64> =
        b.suite.held_out(b.first_patient + b.patients)[b.first_patient..].to_vec();
    let make = |e: &dyn crate::env::Env| -> Result<Driven> {
        match (&b.controller, &b.agent) {
            (Some(y), _) => yardstick(b.suite, *y, &params, e),
            (None, Some(a)) => Ok(Driven::Env(Box::new(agent_policy(a, e)?))),
            (None, None) => Err(Error::invalid("bench", "?", "no controller")),
        }
    };
    let scores = score(b.suite, b.env, &seeds, &make)?;
    let mut m = serde_json::Map::new();
    m.insert("patients".into(), json!(scores.len()));
    m.insert(
        "scores".into(),
        serde_json::to_value(&scores).map_err(|e| Error::invalid("scores", "?", e.to_string()))?,
    );
    Ok(m)
}
