//! The main job: train one `goal` agent (every depth from 5 to 15 mm),
//! evaluate it in the rapier arm against the Eq. 1 law, and write
//! `runs/train_arm/` (agent, config, summary, recording, figures). A thin
//! adapter over [`neuroretract::run::main_job`]: the options in, the table
//! out; exit 2 on bad input, 1 on a failure while running (as the CLI).
//!
//! ```sh
//! cargo run --release --example train_arm
//! rerun runs/train_arm/recording.rrd
//! ```

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use neuroretract::record::SinkArgs;
use neuroretract::run::main_job::{defaults, results_table, run, Options};

/// Train a goal agent and evaluate it in the arm against Eq. 1.
#[derive(Debug, Parser)]
#[command(name = "train_arm")]
struct Cli {
    /// The one seed every random draw derives from.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output folder (agent.safetensors, config.toml, summary.json,
    /// recording.rrd, figures).
    #[arg(long, default_value = "runs/train_arm")]
    out: PathBuf,
    /// Most warm-start episodes on the kinematic environment.
    #[arg(long, default_value_t = defaults::EPISODES)]
    episodes: usize,
    /// The warm start stops at the first greedy evaluation whose mean
    /// `J/J_eq1` over the five depths (on the kinematic model) is at most
    /// this.
    #[arg(long, default_value_t = defaults::WARM_STOP_J_RATIO)]
    warm_stop_j_ratio: f64,
    /// The warm start stops after this many evaluations (every 5 episodes)
    /// without a better one; the best evaluated agent is kept.
    #[arg(long, default_value_t = defaults::WARM_PATIENCE)]
    warm_patience: usize,
    /// Warm-start on a kinematic model that carries the arm fold's damping
    /// force (measured worse than without).
    #[arg(long)]
    damped_warm_start: bool,
    /// Training episodes in the arm co-simulation after the warm start (0:
    /// none; the kept agent is the best by the arm's evaluation, the warm
    /// start included).
    #[arg(long, default_value_t = defaults::ARM_EPISODES)]
    arm_episodes: usize,
    /// Greedy evaluation in the arm every this many arm episodes.
    #[arg(long, default_value_t = defaults::ARM_EVAL_EVERY)]
    arm_eval_every: usize,
    /// rapier's physics step in the arm, s (`[arm] physics_step_s`): 0.001
    /// (the default) or up to 0.002, twice as fast.
    #[arg(long, default_value_t = defaults::PHYSICS_STEP_S)]
    physics_step_s: f64,
    /// Overwrite an existing run in `--out`.
    #[arg(long)]
    force: bool,
    /// Where to record (default: `OUT/recording.rrd`).
    #[command(flatten)]
    sink: SinkArgs,
    /// Also write the final evaluation's episodes in the arm as an MCAP
    /// file of ROS 2 messages (docs/recording.md); refused if it exists
    /// unless --force.
    #[arg(long, value_name = "FILE.mcap")]
    mcap: Option<PathBuf>,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let options = Options {
        seed: cli.seed,
        out: cli.out,
        episodes: cli.episodes,
        warm_stop_j_ratio: cli.warm_stop_j_ratio,
        warm_patience: cli.warm_patience,
        damped_warm_start: cli.damped_warm_start,
        arm_episodes: cli.arm_episodes,
        arm_eval_every: cli.arm_eval_every,
        physics_step_s: cli.physics_step_s,
        force: cli.force,
        sink: cli.sink,
        mcap: cli.mcap,
    };
    match run(&options) {
        Ok(report) => {
            print!("{}", results_table(&report));
            for f in &report.files {
                println!("  wrote {}", f.display());
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("train_arm: error: {}", neuroretract::cli::error_text(&e));
            ExitCode::from(neuroretract::cli::exit_code(&e))
        }
    }
}
