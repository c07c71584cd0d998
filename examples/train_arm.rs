//! The main job: train one `goal` agent (every depth from 5 to 15 mm) with
//! the rapier arm in the loop, evaluate it in the arm against the Eq. 1 law,
//! and write `runs/train_arm/` (agent, config, summary, recording, figures).
//!
//! ```sh
//! cargo run --release --example train_arm
//! rerun runs/train_arm/recording.rrd
//! ```

use clap::Parser;
use neuroretract::train_arm::{results_table, run, TrainArmArgs};

/// Train a goal agent with the arm in the loop and evaluate it in the arm.
#[derive(Debug, Parser)]
#[command(name = "train_arm")]
struct Cli {
    #[command(flatten)]
    args: TrainArmArgs,
}

fn main() {
    let cli = Cli::parse();
    match run(&cli.args) {
        Ok(report) => {
            print!("{}", results_table(&report));
            for f in &report.files {
                println!("  wrote {}", f.display());
            }
        }
        Err(e) => {
            eprintln!("train_arm: error: {e:#}");
            std::process::exit(2);
        }
    }
}
