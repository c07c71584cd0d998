//! The sweep engine: seeds x presets x settings as independent jobs, run
//! in-process, over a process pool or as a Slurm array, and reported.
//! `neuroretract sweep` is its command-line adapter.
//!
//!
//! - `sweep plan SWEEP.toml --out DIR` expands the grid into numbered jobs,
//!   one resolved `jobs/I.toml` each (a run's `config.toml` plus the seed):
//!   job `I` is fully determined by `I`.
//! - `sweep run DIR --index I` trains job `I` (in-process), evaluates the
//!   trained agent on its own task and writes one JSON line to
//!   `results/I.json`, atomically. A finished job is a no-op unless
//!   `--force`; a failed job records its error in its line.
//! - `sweep run DIR --workers N` runs the missing jobs over N processes
//!   (a process pool: each worker is this binary with `--index`).
//! - `sweep slurm DIR` writes an `sbatch --array` script with
//!   `SLURM_ARRAY_TASK_ID` as the index, and submits it when `sbatch` exists.
//! - `sweep report DIR` aggregates the lines per configuration: mean and
//!   95% interval of `J_ratio`, the success rate and wall time; a table,
//!   `report.json` and `report.png`.
//!
//! The sweep file:
//!
//! ```toml
//! preset = ["variational", "goal"]   # a string or a list
//! seeds = [0, 1, 2]
//! eval_episodes = 10                 # optional, default 10
//! [grid]                             # optional: dotted config keys -> values
//! "train.agent.tau" = [0.005, 0.01]
//! ```
//!
//! Or a bench run split into jobs of consecutive held-out patients (the
//! oracle's per-patient searches, a suite through the arm), whose report is
//! the one scorecard of all of them (`crate::bench`):
//!
//! ```toml
//! [bench]
//! suite = "surgery-deep"
//! controller = "oracle"    # a yardstick's name or a list of them,
//!                          # and/or agent = "RUN_DIR" or a list (a learner's seeds),
//!                          # and/or yardsticks = "tune" or "recompute"
//! patients = 1000          # optional, the suite's default
//! shards = 20              # optional, default 10 (per controller)
//! env = "kinematic"        # optional
//! oracle_patients = 50     # optional, with `yardsticks`
//! ```
//!
//! `yardsticks = "tune"` tunes the suite's yardsticks when the sweep is
//! planned and scores every one as jobs; the report writes them as a
//! yardsticks file (`DIR/yardsticks.json`): `bench tune` spread over jobs.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::config::Config;
use crate::error::{Error, Result};
use crate::run::dir as run_dir;
use crate::run::trial::MAX_EVAL_EPISODES;
use crate::task::Preset;
use crate::train::TrainConfig;

mod bench;
mod report;
mod run;

use bench::{bench_shard, plan_bench};
pub use bench::{BenchShard, SweepYardsticks, YardsticksMode};

pub use report::{report, report_table};
pub use run::{run_job, run_workers, slurm, SlurmResources};

/// One planned job.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Job {
    /// Its index, from 0.
    pub index: usize,
    /// Its configuration (the preset and grid values, without the seed).
    pub config_id: String,
    /// The preset.
    pub preset: String,
    /// The training seed.
    pub seed: u64,
    /// The grid's values for this job, dotted key -> value.
    pub overrides: BTreeMap<String, toml::Value>,
    /// Evaluation episodes of the trained agent.
    pub eval_episodes: u64,
    /// A bench job: its shard of the patients (no training).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bench: Option<BenchShard>,
}

/// The plan file, `DIR/plan.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct Plan {
    jobs: Vec<Job>,
    /// A bench sweep's yardsticks, when it scores them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    yardsticks: Option<SweepYardsticks>,
}

/// A string or a list of strings.
fn presets_of(v: &toml::Value, source: &str) -> Result<Vec<Preset>> {
    let names: Vec<&toml::Value> = match v {
        toml::Value::Array(a) => a.iter().collect(),
        other => vec![other],
    };
    let mut out = Vec::new();
    for n in names {
        let s = n.as_str().ok_or_else(|| {
            Error::config(
                source,
                format!("`preset` entries must be strings, found {n}"),
            )
        })?;
        out.push(s.parse::<Preset>()?);
    }
    if out.is_empty() {
        return Err(Error::config(
            source,
            "`preset` must name at least one preset",
        ));
    }
    Ok(out)
}

/// The resolved task and training settings of a job, validated.
pub(crate) fn job_config(job: &Job, source: &str) -> Result<(Config, TrainConfig)> {
    let preset: Preset = job.preset.parse()?;
    crate::run::resolve::resolve_overrides(preset, &job.overrides, source)
}

/// Expand `file` into `out/plan.json` and `out/jobs/I.toml`.
pub fn plan(file: &Path, out: &Path, force: bool) -> Result<Vec<Job>> {
    plan_at_most(file, out, force, DEFAULT_MAX_JOBS)
}

/// The cap on a plan's jobs unless `--max-jobs` raises it.
pub const DEFAULT_MAX_JOBS: usize = 10_000;

/// [`plan`], refusing a sweep of more than `max_jobs` jobs: the count is the
/// product of the presets, the grid's axes and the seeds, taken before
/// anything is built.
pub(crate) fn plan_at_most(
    file: &Path,
    out: &Path,
    force: bool,
    max_jobs: usize,
) -> Result<Vec<Job>> {
    let source = file.display().to_string();
    let text = std::fs::read_to_string(file).map_err(|e| Error::Io {
        path: source.clone(),
        message: e.to_string(),
    })?;
    let table: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| Error::config(source.clone(), e.message().to_string()))?;
    for k in table.keys() {
        if !["preset", "seeds", "grid", "eval_episodes", "bench"].contains(&k.as_str()) {
            return Err(Error::config(
                source.clone(),
                format!(
                    "unknown key `{k}` (expected preset, seeds, eval_episodes, [grid]; or \
                     [bench])"
                ),
            ));
        }
    }
    if let Some(b) = table.get("bench") {
        if let Some(k) = table.keys().find(|k| *k != "bench") {
            return Err(Error::config(
                source.clone(),
                format!("`{k}` is a training sweep's key: a [bench] sweep has only [bench]"),
            ));
        }
        let (jobs, yardsticks) = plan_bench(b, &source, max_jobs)?;
        let texts: Vec<String> = jobs
            .iter()
            .map(|j| {
                let b = j.bench.as_ref().expect("a bench job");
                format!(
                    "{}\n# sweep job {}: bench {} on {}, held-out patients {}..{}\n",
                    b.suite.config().to_toml(),
                    j.index,
                    b.name(),
                    b.suite.name(),
                    b.first_patient,
                    b.first_patient + b.patients
                )
            })
            .collect();
        write_plan(out, force, &jobs, yardsticks, &texts, &text)?;
        return Ok(jobs);
    }
    let presets = presets_of(
        table.get("preset").ok_or_else(|| {
            Error::config(
                source.clone(),
                "missing `preset` (a name or a list of names)",
            )
        })?,
        &source,
    )?;
    let seeds: Vec<u64> = match table.get("seeds") {
        None => vec![0],
        Some(toml::Value::Array(a)) => a
            .iter()
            .map(|v| {
                v.as_integer()
                    .filter(|i| *i >= 0)
                    .map(|i| i as u64)
                    .ok_or_else(|| {
                        Error::config(
                            source.clone(),
                            format!("`seeds` entries must be integers >= 0, found {v}"),
                        )
                    })
            })
            .collect::<Result<_>>()?,
        Some(v) => {
            return Err(Error::config(
                source.clone(),
                format!("`seeds` must be a list of integers, found {v}"),
            ))
        }
    };
    if seeds.is_empty() {
        return Err(Error::config(
            source.clone(),
            "`seeds` must list at least one seed",
        ));
    }
    let eval_episodes = match table.get("eval_episodes") {
        None => 10,
        Some(v) => v
            .as_integer()
            .filter(|&i| (1..=MAX_EVAL_EPISODES as i64).contains(&i))
            .ok_or_else(|| {
                Error::config(
                    source.clone(),
                    format!(
                        "`eval_episodes` must be an integer from 1 to {MAX_EVAL_EPISODES}, \
                         found {v}"
                    ),
                )
            })? as u64,
    };
    // The grid: dotted keys in file order (BTreeMap: sorted, deterministic).
    let mut axes: Vec<(String, Vec<toml::Value>)> = Vec::new();
    if let Some(g) = table.get("grid") {
        let g = g.as_table().ok_or_else(|| {
            Error::config(
                source.clone(),
                "`grid` must be a table of dotted keys -> lists",
            )
        })?;
        for (k, v) in g {
            let values = match v {
                toml::Value::Array(a) if !a.is_empty() => a.clone(),
                toml::Value::Array(_) => {
                    return Err(Error::config(
                        source.clone(),
                        format!("grid key `{k}` has no values"),
                    ))
                }
                other => vec![other.clone()],
            };
            axes.push((k.clone(), values));
        }
    }
    let count = axes
        .iter()
        .map(|(_, v)| v.len())
        .chain([presets.len(), seeds.len()])
        .try_fold(1_usize, usize::checked_mul);
    match count {
        Some(n) if n <= max_jobs => {}
        _ => {
            let factors: Vec<String> = [("presets", presets.len()), ("seeds", seeds.len())]
                .into_iter()
                .map(|(k, n)| format!("{n} {k}"))
                .chain(
                    axes.iter()
                        .map(|(k, v)| format!("{} values of `{k}`", v.len())),
                )
                .collect();
            return Err(Error::invalid(
                "--max-jobs",
                max_jobs,
                format!(
                    "{source} plans {} jobs ({}); pass a larger --max-jobs to plan them",
                    count.map_or_else(|| "more than 2^64".to_string(), |n| n.to_string()),
                    factors.join(" x ")
                ),
            ));
        }
    }
    let mut combos: Vec<BTreeMap<String, toml::Value>> = vec![BTreeMap::new()];
    for (k, values) in &axes {
        combos = combos
            .into_iter()
            .flat_map(|c| {
                values.iter().map(move |v| {
                    let mut c = c.clone();
                    c.insert(k.clone(), v.clone());
                    c
                })
            })
            .collect();
    }
    let mut jobs = Vec::new();
    for preset in &presets {
        for overrides in &combos {
            let config_id = std::iter::once(preset.name().to_string())
                .chain(overrides.iter().map(|(k, v)| format!("{k}={v}")))
                .collect::<Vec<_>>()
                .join(" ");
            for &seed in &seeds {
                jobs.push(Job {
                    index: jobs.len(),
                    config_id: config_id.clone(),
                    preset: preset.name().to_string(),
                    seed,
                    overrides: overrides.clone(),
                    eval_episodes,
                    bench: None,
                });
            }
        }
    }
    // Validate every job before writing anything.
    let mut resolved = Vec::new();
    for job in &jobs {
        let (config, train_cfg) = job_config(job, &format!("{source} (job {})", job.index))?;
        let mut text = run_dir::config_toml(&config, &train_cfg);
        text.push_str(&format!("\n# sweep job {}: seed {}\n", job.index, job.seed));
        resolved.push(text);
    }
    write_plan(out, force, &jobs, None, &resolved, &text)?;
    Ok(jobs)
}

/// Write the plan of `jobs` to `out`: `jobs/I.toml` (`texts[I]`),
/// `plan.json` and the sweep file's `text` as `sweep.toml`.
fn write_plan(
    out: &Path,
    force: bool,
    jobs: &[Job],
    yardsticks: Option<SweepYardsticks>,
    texts: &[String],
    text: &str,
) -> Result<()> {
    if out.join("plan.json").exists() && !force {
        return Err(Error::invalid(
            "--out",
            out.display(),
            "already holds a sweep plan; pass --force to replace it",
        ));
    }
    run_dir::prepare_folder(out)?;
    let results = out.join("results");
    if force && results.exists() {
        std::fs::remove_dir_all(&results).map_err(|e| Error::Io {
            path: results.display().to_string(),
            message: e.to_string(),
        })?;
    }
    for sub in ["jobs", "results", "runs"] {
        run_dir::prepare_folder(&out.join(sub))?;
    }
    for (job, text) in jobs.iter().zip(texts) {
        run_dir::write_atomic(
            &out.join("jobs").join(format!("{}.toml", job.index)),
            text.as_bytes(),
        )?;
    }
    run_dir::write_json(
        &out.join("plan.json"),
        &Plan {
            jobs: jobs.to_vec(),
            yardsticks,
        },
    )?;
    run_dir::write_atomic(&out.join("sweep.toml"), text.as_bytes())?;
    Ok(())
}

fn load_plan(dir: &Path) -> Result<Vec<Job>> {
    Ok(load_plan_file(dir)?.jobs)
}

fn load_plan_file(dir: &Path) -> Result<Plan> {
    let path = dir.join("plan.json");
    let text = std::fs::read_to_string(&path).map_err(|e| Error::Io {
        path: path.display().to_string(),
        message: format!("not a sweep folder (run `sweep plan` first): {e}"),
    })?;
    let plan: Plan = serde_json::from_str(&text)
        .map_err(|e| Error::config(path.display().to_string(), e.to_string()))?;
    Ok(plan)
}

fn result_path(dir: &Path, index: usize) -> PathBuf {
    dir.join("results").join(format!("{index}.json"))
}

/// Job `index`'s recorded result line when its `status` is `ok`; `None`
/// when it has none, failed, or the record cannot be read.
fn ok_result(dir: &Path, index: usize) -> Option<String> {
    let text = std::fs::read_to_string(result_path(dir, index)).ok()?;
    let line = text.trim();
    let v: serde_json::Value = serde_json::from_str(line).ok()?;
    (v.get("status")?.as_str()? == "ok").then(|| line.to_string())
}
