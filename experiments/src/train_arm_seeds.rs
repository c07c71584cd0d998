//! The main job on every seed: `train_arm` (the README's command) run for
//! seeds 0-9, each through the arm at the five depths; prints a line per
//! seed (mean and worst `J/J_eq1`, every depth's success, which agent was
//! kept, the warm start's kinematic figure, the wall time) and the
//! summary over seeds, and writes the reports as JSON.
//!
//! `cargo run --release -p experiments -- train_arm_seeds [--seeds N] [--out DIR] [--force]`
//! and the main job's own `--episodes N`, `--warm-stop-j-ratio R`,
//! `--warm-patience N`, `--damped-warm-start`, `--arm-episodes N` (the
//! main job's defaults otherwise).
//! (`--out` default `runs/train_arm_seeds`; each seed's run folder is in it,
//! and `seeds.json`, the list of the main job's reports).

use std::path::PathBuf;

use neuroretract::train_arm::{run, TrainArmArgs, TrainArmReport};

/// The value after `flag` on the command line, parsed.
fn flag<T: std::str::FromStr>(flag: &str) -> anyhow::Result<Option<T>> {
    let args: Vec<String> = crate::args().collect();
    match args.iter().position(|a| a == flag) {
        None => Ok(None),
        Some(i) => {
            let v = args
                .get(i + 1)
                .ok_or_else(|| anyhow::anyhow!("{flag} needs a value"))?;
            v.parse()
                .map(Some)
                .map_err(|_| anyhow::anyhow!("{flag}: cannot read `{v}`"))
        }
    }
}

pub fn main() -> anyhow::Result<()> {
    let seeds: u64 = flag("--seeds")?.unwrap_or(10);
    let out: PathBuf = flag("--out")?.unwrap_or_else(|| PathBuf::from("runs/train_arm_seeds"));
    // Each seed's run folder is refused if it holds a run, unless --force.
    let force = crate::args().any(|a| a == "--force");
    let summary = out.join("seeds.json");
    let mut reports: Vec<(u64, TrainArmReport)> = Vec::new();
    println!("seed  mean J/J_eq1  worst J/J_eq1  all succeed  kept            kinematic  wall (s)");
    for seed in 0..seeds {
        let d = TrainArmArgs::default();
        let args = TrainArmArgs {
            seed,
            out: out.join(format!("seed{seed}")),
            episodes: flag("--episodes")?.unwrap_or(d.episodes),
            warm_stop_j_ratio: flag("--warm-stop-j-ratio")?.unwrap_or(d.warm_stop_j_ratio),
            warm_patience: flag("--warm-patience")?.unwrap_or(d.warm_patience),
            damped_warm_start: crate::args().any(|a| a == "--damped-warm-start"),
            arm_episodes: flag("--arm-episodes")?.unwrap_or(d.arm_episodes),
            force,
            ..d
        };
        let r = run(&args)?;
        println!(
            "{seed:>4}  {:>12.4}  {:>13.4}  {:>11}  {:<14}  {:>9}  {:>8.1}",
            r.mean_j_ratio,
            r.max_j_ratio,
            r.all_success,
            r.kept,
            r.kinematic
                .eval
                .as_ref()
                .map_or("-".into(), |e| format!("{:.4}", e.j_ratio)),
            r.wall_s
        );
        reports.push((seed, r));
    }
    let n = reports.len() as f64;
    let mean_of_means = reports.iter().map(|(_, r)| r.mean_j_ratio).sum::<f64>() / n;
    let worst = reports
        .iter()
        .map(|(_, r)| r.max_j_ratio)
        .fold(0.0, f64::max);
    let all = reports.iter().all(|(_, r)| r.all_success);
    let fine_tuned = reports
        .iter()
        .filter(|(_, r)| r.kept == "arm_fine_tuned")
        .count();
    println!(
        "over {} seeds: mean of the seeds' means {mean_of_means:.4}, worst depth {worst:.4}, \
         every depth succeeds: {all}, the arm's fine-tuning kept on {fine_tuned}",
        reports.len()
    );
    let json: Vec<serde_json::Value> = reports
        .iter()
        .map(|(seed, r)| serde_json::json!({ "seed": seed, "report": r }))
        .collect();
    std::fs::write(&summary, serde_json::to_string_pretty(&json)?)?;
    println!("wrote {}", summary.display());
    Ok(())
}
