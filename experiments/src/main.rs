//! neuroretract's experiments: each subcommand is one run that produces a
//! table of the docs, or a measurement of cost (checkpoints, recording,
//! sweeps). They live outside the library's examples so that `cargo test`
//! does not build them; `cargo clippy --workspace --all-targets` checks them.
//!
//! ```sh
//! cargo run --release -p experiments -- --help
//! cargo run --release -p experiments -- guard_search --quick
//! ```
//!
//! Everything after the experiment's name is that experiment's own options
//! (each module's doc lists them).

use std::process::ExitCode;
use std::sync::OnceLock;

mod arm_speed;
mod checkpoint_cost;
mod clinical_arm;
mod clinical_baselines;
mod clinical_robust_bounds;
mod guard_search;
mod learner_seed_tasks;
mod pressure_map_figures;
mod record_overhead;
mod shield_figures;
mod surgery_arm;
mod surgery_learner;
mod surgery_need;
mod surgery_v2_belief;
mod surgery_v2_learner_page;
mod surgery_v2_tuning;
mod sweep_bench;
mod tilt_control;
mod tilt_learner;
mod train_arm_seeds;

/// An experiment: its subcommand name, a line of help, and its entry point.
struct Experiment {
    name: &'static str,
    about: &'static str,
    run: fn() -> anyhow::Result<()>,
}

/// Adapts an entry point that reports nothing to the table's signature.
fn infallible(f: fn()) -> anyhow::Result<()> {
    f();
    Ok(())
}

const EXPERIMENTS: &[Experiment] = &[
    Experiment {
        name: "train_arm_seeds",
        about: "the main job (train_arm) on seeds 0-9 through the arm: mean and worst J/J_eq1",
        run: train_arm_seeds::main,
    },
    Experiment {
        name: "learner_seed_tasks",
        about: "DDPG on the seed's tasks against Eq. 1; the robust agent on drawn tissues (bench/results/learner.json)",
        run: learner_seed_tasks::main,
    },
    Experiment {
        name: "arm_speed",
        about: "the arm episode at 1 and 2 ms, with and without the map, alternated with MuJoCo's (bench/results/arm_speed.json)",
        run: arm_speed::main,
    },
    Experiment {
        name: "guard_search",
        about: "the arm's pressure guarantee, searched for its violation at full size",
        run: guard_search::main,
    },
    Experiment {
        name: "shield_figures",
        about: "the shield's test searches run whole, at the acceptance tier's sizes (bench/results/shield_suite.json)",
        run: shield_figures::main,
    },
    Experiment {
        name: "pressure_map_figures",
        about: "the contact map's validation and the peak-cell shield's searches and costs (bench/results/pressure_map.json)",
        run: pressure_map_figures::main,
    },
    Experiment {
        name: "surgery_need",
        about: "does the surgery task need a learner? the yardsticks on held-out patients",
        run: surgery_need::main,
    },
    Experiment {
        name: "surgery_v2_belief",
        about: "surgery-v2's belief planner: the posterior's spread after N flow readings, the tuning grid (training patients)",
        run: surgery_v2_belief::main,
    },
    Experiment {
        name: "surgery_v2_learner_page",
        about: "the results page of the DDPG with memory on surgery-v2, 5 seeds, from their bench scorecards",
        run: surgery_v2_learner_page::main,
    },
    Experiment {
        name: "surgery_v2_tuning",
        about: "surgery-v2's yardsticks on their training and held-out patients; the population rule retuned on more",
        run: surgery_v2_tuning::main,
    },
    Experiment {
        name: "surgery_learner",
        about: "DDPG and its refinements on the surgery benchmark beside the yardsticks",
        run: surgery_learner::main,
    },
    Experiment {
        name: "surgery_arm",
        about: "the surgery yardsticks through the rapier arm and on the kinematic model",
        run: surgery_arm::main,
    },
    Experiment {
        name: "tilt_control",
        about: "the blade's tilt as a control: square, best constant, evener, oracle",
        run: tilt_control::main,
    },
    Experiment {
        name: "tilt_learner",
        about: "the learner with the tilt as its second action, on held-out inclines",
        run: tilt_learner::main,
    },
    Experiment {
        name: "clinical_robust_bounds",
        about: "why no controller's median J ratio falls below 1 on clinical-robust; the longer horizons (bench/results/clinical_bounds.json)",
        run: clinical_robust_bounds::main,
    },
    Experiment {
        name: "clinical_baselines",
        about: "the clinical baselines' sweeps, the optimum and the agents (seeds 0-5), nominal and robust (bench/results/clinical.json)",
        run: clinical_baselines::main,
    },
    Experiment {
        name: "clinical_arm",
        about: "the clinical episode through the rapier arm: wall time, J against a finer reference (bench/results/clinical_arm.json)",
        run: clinical_arm::main,
    },
    Experiment {
        name: "checkpoint_cost",
        about: "size and write/read time of an exact-resume checkpoint per preset",
        run: checkpoint_cost::main,
    },
    Experiment {
        name: "record_overhead",
        about: "what recording costs: episodes per second with and without a recording",
        run: record_overhead::main,
    },
    Experiment {
        name: "sweep_bench",
        about: "the local sweep backend with 1 and 2 workers, and the speed-up",
        run: || infallible(sweep_bench::main),
    },
];

/// The process's arguments as the chosen experiment sees them: its own name
/// in place of the program's, then its options (`experiments NAME ARGS...`
/// reads as `NAME ARGS...`).
pub fn args() -> impl Iterator<Item = String> {
    static ARGS: OnceLock<Vec<String>> = OnceLock::new();
    ARGS.get_or_init(|| std::env::args().skip(1).collect())
        .clone()
        .into_iter()
}

/// A report's file (`--out`, by default `json` in `bench/results/`), refused
/// before the minutes of work when it exists and `--force` is not given, and
/// the provenance of this run (its command line, commit, machine, date).
/// Returns the file, whether `--force` was given, and the provenance.
pub fn report_target(
    json: &str,
) -> anyhow::Result<(
    std::path::PathBuf,
    bool,
    neuroretract::bench::results::Provenance,
)> {
    let out: std::path::PathBuf =
        flag("--out")?.unwrap_or_else(|| neuroretract::bench::results::dir().join(json));
    let force = args().any(|a| a == "--force");
    if out.exists() && !force {
        anyhow::bail!(
            "--out {}: already exists; pass --force to write over it",
            out.display()
        );
    }
    let command = std::iter::once("cargo run --release -p experiments --".to_string())
        .chain(args())
        .collect::<Vec<_>>()
        .join(" ");
    Ok((
        out,
        force,
        neuroretract::bench::results::Provenance::here(command),
    ))
}

/// The value after `flag` among the experiment's options, parsed (`None`
/// when the flag is absent; an error naming the flag and the value when it
/// cannot be read).
pub fn flag<T: std::str::FromStr>(flag: &str) -> anyhow::Result<Option<T>> {
    let args: Vec<String> = args().collect();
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

fn command() -> clap::Command {
    let mut cmd = clap::Command::new("experiments")
        .about("neuroretract's experiments: the runs behind the docs' tables")
        .subcommand_required(true)
        .arg_required_else_help(true);
    for e in EXPERIMENTS {
        cmd = cmd.subcommand(
            clap::Command::new(e.name)
                .about(e.about)
                .disable_help_flag(true)
                .arg(
                    clap::Arg::new("options")
                        .help("the experiment's own options (see its module's doc)")
                        .num_args(0..)
                        .trailing_var_arg(true)
                        .allow_hyphen_values(true),
                ),
        );
    }
    cmd
}

fn main() -> ExitCode {
    let matches = command().get_matches();
    let Some((name, _)) = matches.subcommand() else {
        return ExitCode::from(2);
    };
    let Some(e) = EXPERIMENTS.iter().find(|e| e.name == name) else {
        return ExitCode::from(2);
    };
    match (e.run)() {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("experiments {name}: {err:#}");
            ExitCode::FAILURE
        }
    }
}
