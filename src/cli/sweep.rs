//! `neuroretract sweep`: the command-line adapter over [`crate::run::sweep`]
//! (the engine, the sweep file and the job layout are documented there).

use std::path::PathBuf;

use crate::error::Error;
use crate::run::sweep::{report_table, run_job, run_workers};

/// Options of `sweep`.
#[derive(Debug, clap::Args)]
pub struct SweepArgs {
    /// What to do.
    #[command(subcommand)]
    pub command: SweepCommand,
}

/// The sweep subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum SweepCommand {
    /// Expand a sweep file into numbered jobs in `--out`.
    Plan {
        /// The sweep file (TOML: `preset`, `seeds`, optional `[grid]`, `eval_episodes`).
        file: PathBuf,
        /// The sweep folder to create.
        #[arg(long)]
        out: PathBuf,
        /// Replace an existing plan in `--out` (its results are removed).
        #[arg(long)]
        force: bool,
        /// Refuse a sweep of more jobs than this (counted before any is built).
        #[arg(long, default_value_t = crate::run::sweep::DEFAULT_MAX_JOBS)]
        max_jobs: usize,
    },
    /// Run one job (`--index`) or every missing job over `--workers` processes.
    Run {
        /// The sweep folder.
        dir: PathBuf,
        /// The job to run.
        #[arg(long, conflicts_with = "workers")]
        index: Option<usize>,
        /// Run every job without a result over this many processes.
        #[arg(long)]
        workers: Option<usize>,
        /// Run a job again even if it has a result.
        #[arg(long)]
        force: bool,
    },
    /// Write a Slurm array script for the sweep, and submit it when `sbatch` exists.
    Slurm {
        /// The sweep folder.
        dir: PathBuf,
        /// CPUs per job.
        #[arg(long, default_value_t = 1)]
        cpus: u32,
        /// Memory per job, MB.
        #[arg(long, default_value_t = 2000)]
        mem_mb: u32,
        /// Time limit per job, minutes.
        #[arg(long, default_value_t = 30)]
        time_min: u32,
        /// Write the script only.
        #[arg(long)]
        no_submit: bool,
        /// Replace an existing `slurm.sh`.
        #[arg(long)]
        force: bool,
    },
    /// Aggregate the results per configuration.
    Report {
        /// The sweep folder.
        dir: PathBuf,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
        /// Replace an existing `report.json` and `report.png`.
        #[arg(long)]
        force: bool,
    },
}

/// Run `sweep`.
pub fn run(args: SweepArgs) -> anyhow::Result<()> {
    match args.command {
        SweepCommand::Plan {
            file,
            out,
            force,
            max_jobs,
        } => {
            let jobs = crate::run::sweep::plan_at_most(&file, &out, force, max_jobs)?;
            println!("{} jobs planned in {}", jobs.len(), out.display());
        }
        SweepCommand::Run {
            dir,
            index,
            workers,
            force,
        } => match (index, workers) {
            (Some(i), _) => {
                let line = run_job(&dir, i, force)?;
                println!("{line}");
            }
            (None, Some(n)) => {
                let exe = std::env::current_exe().map_err(|e| Error::Io {
                    path: "the neuroretract binary".into(),
                    message: e.to_string(),
                })?;
                let report = run_workers(&exe, &dir, n, force)?;
                eprintln!("{report}");
            }
            (None, None) => {
                return Err(
                    Error::invalid("sweep run", "", "needs --index I or --workers N").into(),
                )
            }
        },
        SweepCommand::Slurm {
            dir,
            cpus,
            mem_mb,
            time_min,
            no_submit,
            force,
        } => crate::run::sweep::slurm(
            &dir,
            crate::run::sweep::SlurmResources {
                cpus,
                mem_mb,
                time_min,
            },
            no_submit,
            force,
        )?,
        SweepCommand::Report { dir, json, force } => {
            let report = crate::run::sweep::report(&dir, force)?;
            if json {
                println!("{}", serde_json::to_string(&report)?);
            } else {
                print!("{}", report_table(&report));
            }
        }
    }
    Ok(())
}
