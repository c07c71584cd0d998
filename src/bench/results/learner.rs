//! The DDPG learner on the seed's tasks against Eq. 1: `train --preset
//! NAME --seed N` on `variational` (seeds 0-4), `goal` (0, 1), `paper` (0)
//! and `robust` (0), and the robust agent evaluated on drawn tissues in the
//! kinematic model and through the arm. Written by `cargo run --release -p
//! experiments -- learner_seed_tasks` (`bench/results/learner.json`);
//! rendered as `docs/results/learner.md`.

use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::Provenance;
use crate::Result;

/// The report's file name in `bench/results/`.
pub const JSON: &str = "learner.json";

/// The learner's runs and the robust agent's evaluations.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LearnerReport {
    /// Where they ran.
    pub provenance: Provenance,
    /// One training run per preset and seed, each its own `train` command.
    pub runs: Vec<TrainRun>,
    /// The robust agent (`robust`, seed 0) on drawn tissues.
    pub robust: Vec<RobustEval>,
}

/// One `train --preset PRESET --seed SEED` run's `summary.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainRun {
    /// The preset.
    pub preset: String,
    /// The seed.
    pub seed: u64,
    /// Episodes run.
    pub episodes: usize,
    /// Why it stopped.
    pub stopped_by: String,
    /// The kept agent's greedy evaluation: mean of `J / J_eq1` over its
    /// targets.
    pub j_ratio: f64,
    /// Every evaluation episode succeeded.
    pub success: bool,
    /// The first evaluation episode's final displacement, m.
    pub x_end_m: f64,
    /// The run's wall time, s.
    pub wall_s: f64,
    /// Wall time to the first evaluation that met the preset's stop
    /// ratio, s.
    pub wall_s_to_target: Option<f64>,
}

/// `eval --agent RUN --randomize --episodes N [--env arm] --json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RobustEval {
    /// The environment.
    pub env: String,
    /// Episodes.
    pub episodes: u64,
    /// The agent's success rate.
    pub success_rate: f64,
    /// Eq. 1's on the same episodes.
    pub eq1_success_rate: f64,
    /// `J / J_eq1`, 5th percentile.
    pub j_ratio_p05: f64,
    /// Its median.
    pub j_ratio_p50: f64,
    /// Its 95th percentile.
    pub j_ratio_p95: f64,
    /// The peak contact pressure (over the substeps in the arm), mmHg.
    pub peak_pressure_mmhg: f64,
    /// Steps (arm: substeps) over the limit.
    pub limit_breaches: u64,
    /// NaN actions.
    pub nan_actions: u64,
    /// Faulted episodes.
    pub faulted_episodes: u64,
}

/// The page, from `learner.json` in `dir`.
pub fn page(dir: &Path) -> Result<String> {
    let r: LearnerReport = super::load(&dir.join(JSON))?;
    let mut s = String::from("# The learner on the seed's tasks\n\n");
    let _ = writeln!(s, "{}\n", r.provenance.line("bench/results/learner.json"));
    let _ = writeln!(
        s,
        "Each run is `neuroretract train --preset PRESET --seed SEED` with the preset's \
         defaults; its figures are its `summary.json`'s (the kept agent's greedy evaluation \
         against Eq. 1 on the same episodes; on `goal`, the mean over its 5 depths). What the \
         presets are is on [the seed's task](../task_seed.md) and [the learner's \
         page](../learner.md). The wall times are of a machine other builds shared.\n\n\
         | preset | seed | greedy `J/J_eq1` | every evaluation episode succeeds | x_end (first \
         evaluation episode) | episodes | stopped by | wall time to target | wall time |\n\
         |---|---:|---:|:---:|---:|---:|---|---:|---:|"
    );
    for t in &r.runs {
        let _ = writeln!(
            s,
            "| `{}` | {} | {:.4} | {} | {:.3} mm | {} | {} | {} | {:.1} s |",
            t.preset,
            t.seed,
            t.j_ratio,
            if t.success { "yes" } else { "no" },
            t.x_end_m * 1e3,
            t.episodes,
            t.stopped_by,
            t.wall_s_to_target
                .map_or("-".into(), |w| format!("{w:.1} s")),
            t.wall_s
        );
    }
    let _ = writeln!(
        s,
        "\nThe `robust` agent (seed 0) on drawn tissues, `eval --agent RUN --randomize \
         --episodes N [--env arm] --json`:\n\n\
         | environment | episodes | success | Eq. 1's success | `J/J_eq1` p05 / p50 / p95 | \
         peak pressure | limit breaches | NaN actions, faulted episodes |\n\
         |---|---:|---:|---:|---|---:|---:|---|"
    );
    for e in &r.robust {
        let _ = writeln!(
            s,
            "| {} | {} | {:.1}% | {:.1}% | {:.3} / {:.3} / {:.3} | {:.1} mmHg{} | {} | {}, {} |",
            e.env,
            e.episodes,
            100.0 * e.success_rate,
            100.0 * e.eq1_success_rate,
            e.j_ratio_p05,
            e.j_ratio_p50,
            e.j_ratio_p95,
            e.peak_pressure_mmhg,
            if e.env == "arm" {
                " (over the substeps)"
            } else {
                ""
            },
            e.limit_breaches,
            e.nan_actions,
            e.faulted_episodes
        );
    }
    Ok(s)
}
