//! The DDPG learner on the seed's tasks against Eq. 1: `neuroretract train
//! --preset NAME --seed N` (the command line's own path, each run in its
//! folder under `--runs`) on `variational` seeds 0-4, `goal` seeds 0 and 1,
//! `paper` seed 0 and `robust` seed 0; then the robust agent evaluated on
//! 1000 drawn tissues in the kinematic model and 100 through the arm
//! (`eval --agent RUN --randomize`). Writes the typed report
//! `bench/results/learner.json`, which `neuroretract bench pages` renders as
//! `docs/results/learner.md`. A few minutes on 2 cores.
//!
//! `cargo run --release -p experiments -- learner_seed_tasks [--out FILE]
//! [--runs DIR] [--force]` (`--force` also lets `train` write over the runs
//! in `--runs`, default `runs/learner_seed_tasks`).

use std::path::{Path, PathBuf};

use clap::Parser;
use neuroretract::bench::results::learner::{LearnerReport, RobustEval, TrainRun};
use neuroretract::env::EnvKind;
use neuroretract::run::eval::{eval, ControllerKind, Request};
use neuroretract::task::Preset;

use crate::flag;

/// `neuroretract train --preset PRESET --seed SEED --out DIR`, and its
/// `summary.json`.
fn train(preset: &str, seed: u64, dir: &Path, force: bool) -> anyhow::Result<TrainRun> {
    let dir_s = dir.display().to_string();
    let seed_s = seed.to_string();
    let mut argv = vec![
        "neuroretract",
        "train",
        "--preset",
        preset,
        "--seed",
        &seed_s,
        "--out",
        &dir_s,
    ];
    if force {
        argv.push("--force");
    }
    let cli = neuroretract::cli::Cli::try_parse_from(&argv)?;
    neuroretract::cli::run(cli)?;
    let path = dir.join("summary.json");
    let text =
        std::fs::read_to_string(&path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let v: serde_json::Value = serde_json::from_str(&text)?;
    let num = |v: &serde_json::Value, k: &str| {
        v[k].as_f64()
            .ok_or_else(|| anyhow::anyhow!("{}: no number `{k}`", path.display()))
    };
    let e = &v["eval"];
    let run = TrainRun {
        preset: preset.into(),
        seed,
        episodes: num(&v, "episodes")? as usize,
        stopped_by: match &v["stopped_by"] {
            serde_json::Value::String(s) => s.clone(),
            other => other.to_string(),
        },
        j_ratio: num(e, "J_ratio")?,
        success: e["success"].as_bool().unwrap_or(false),
        x_end_m: num(e, "x_end")?,
        wall_s: num(&v, "wall_s")?,
        wall_s_to_target: v["wall_s_to_target"].as_f64(),
    };
    println!("{run:?}");
    Ok(run)
}

/// The robust agent in `agent` on `episodes` drawn tissues in `env`.
fn robust_eval(agent: &Path, env: EnvKind, episodes: u64) -> anyhow::Result<RobustEval> {
    let request = Request {
        env,
        agent: Some(agent.to_path_buf()),
        episodes,
        randomize: true,
        ..Request::new(ControllerKind::Agent)
    };
    let e = eval(
        neuroretract::config::Config::preset(Preset::Robust),
        &request,
    )?;
    let v = serde_json::to_value(&e.report)?;
    let num = |k: &str| {
        v[k].as_f64()
            .ok_or_else(|| anyhow::anyhow!("eval's report has no number `{k}`"))
    };
    let r = RobustEval {
        env: env.name().into(),
        episodes,
        success_rate: num("success_rate")?,
        eq1_success_rate: num("eq1_success_rate")?,
        j_ratio_p05: num("J_ratio_p05")?,
        j_ratio_p50: num("J_ratio_p50")?,
        j_ratio_p95: num("J_ratio_p95")?,
        peak_pressure_mmhg: num("peak_pressure_mmHg")?,
        limit_breaches: num("limit_breaches")? as u64,
        nan_actions: num("nan_actions")? as u64,
        faulted_episodes: num("faulted_episodes")? as u64,
    };
    println!("{r:?}");
    Ok(r)
}

pub fn main() -> anyhow::Result<()> {
    let (out, force, provenance) =
        crate::report_target(neuroretract::bench::results::learner::JSON)?;
    let runs: PathBuf = flag("--runs")?.unwrap_or_else(|| PathBuf::from("runs/learner_seed_tasks"));
    let plan: &[(&str, &[u64])] = &[
        ("variational", &[0, 1, 2, 3, 4]),
        ("goal", &[0, 1]),
        ("paper", &[0]),
        ("robust", &[0]),
    ];
    let mut trained = Vec::new();
    for &(preset, seeds) in plan {
        for &seed in seeds {
            let dir = runs.join(format!("{preset}-seed{seed}"));
            trained.push(train(preset, seed, &dir, force)?);
        }
    }
    let agent = runs.join("robust-seed0");
    let robust = vec![
        robust_eval(&agent, EnvKind::Kinematic, 1000)?,
        robust_eval(&agent, EnvKind::Arm, 100)?,
    ];
    let report = LearnerReport {
        provenance,
        runs: trained,
        robust,
    };
    neuroretract::bench::results::write(&out, &report, force, "--out")?;
    println!("wrote {}", out.display());
    Ok(())
}
