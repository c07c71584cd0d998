//! The `neuroretract` command line: one file per subcommand, each a thin
//! adapter over the library. Its public items are what the binary needs:
//! [`Cli`], [`run`], [`exit_code`], [`error_text`] (and the generated
//! [`reference_markdown`]).

pub(crate) mod bench;
#[cfg(feature = "crtk")]
pub(crate) mod crtk;
pub(crate) mod eval;
pub(crate) mod optimum;
pub(crate) mod replay;
pub(crate) mod sweep;
pub(crate) mod tissue;
pub(crate) mod train;
pub(crate) mod urdf_info;

use std::path::PathBuf;

use clap::{Parser, Subcommand};

use crate::config::Config;
use crate::error::Result;
use crate::task::Preset;

/// Robotic brain retraction: physics co-simulation, optimal control and DDPG.
#[derive(Debug, Parser)]
#[command(
    name = "neuroretract",
    version,
    about,
    after_help = "Exit codes: 0 success; 2 bad input (the file, field and value are named); \
                  1 a runtime failure (a result or recording that could not be written or \
                  sent once work had started)."
)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub(crate) command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub(crate) enum Command {
    /// Run a controller for one episode and report its cost against Eq. 1.
    Eval(eval::EvalArgs),
    /// Solve a task by dynamic programming and compare Eq. 1 with the optimum.
    Optimum(optimum::OptimumArgs),
    /// Show the links, joints and blade pose the co-simulation reads from a URDF.
    UrdfInfo(urdf_info::UrdfInfoArgs),
    /// The tissue model on its own (`tissue relax`: its relaxation curve).
    Tissue(tissue::TissueArgs),
    /// Train a DDPG agent on a preset.
    Train(train::TrainArgs),
    /// Sweeps of seeds x presets x settings: plan, run (locally or on
    /// Slurm), report.
    Sweep(sweep::SweepArgs),
    /// Score a controller on a suite's held-out patients beside its
    /// yardsticks (`bench SUITE`); tune the yardsticks (`bench tune SUITE`).
    Bench(bench::BenchArgs),
    /// Replay a recorded MCAP stream (measured force and pose, commanded
    /// velocity) through the task's safety shield: what it would have
    /// commanded, and when it would have stepped in; on a surgery log, also
    /// what the MPC yardstick would have commanded and its stiffness
    /// estimate.
    Replay(replay::ReplayArgs),
    /// The co-simulation as a CRTK device over ROS 2, and any controller
    /// with the shield in front of it as a CRTK client (the `crtk`
    /// feature; docs/crtk.md).
    #[cfg(feature = "crtk")]
    Crtk(crtk::CrtkArgs),
}

/// Options every task-running subcommand shares.
#[derive(Debug, clap::Args)]
pub(crate) struct TaskArgs {
    /// Task preset (for `train`, also its tuned training settings). Default
    /// `variational` (for `eval --agent DIR`, the run's own configuration).
    #[arg(long, value_enum)]
    pub preset: Option<Preset>,
    /// TOML file patching the preset (its own `preset` key wins); training
    /// keys go under `[train]` (a run's `config.toml` is such a file).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Override the target displacement, m.
    #[arg(long = "x-desired")]
    pub x_desired_m: Option<f64>,
}

impl TaskArgs {
    /// The request these options make ([`crate::run::Request`]).
    pub fn request(&self) -> crate::run::Request {
        crate::run::Request {
            preset: self.preset,
            file: self.config.clone(),
            x_desired_m: self.x_desired_m,
            ..Default::default()
        }
    }

    /// The validated configuration these options describe.
    pub fn resolve(&self) -> Result<Config> {
        Ok(self.request().resolve()?.config)
    }
}

/// The exit code for an error of [`run`]: the library's own errors say
/// ([`crate::Error::exit_code`]), a URDF or checkpoint that cannot be read
/// is bad input (2), anything else is a runtime failure (1).
pub fn exit_code(e: &anyhow::Error) -> u8 {
    for cause in e.chain() {
        if let Some(err) = cause.downcast_ref::<crate::Error>() {
            return err.exit_code();
        }
        if cause.is::<crate::arm::ArmError>() || cause.is::<crate::agent::CheckpointError>() {
            return 2;
        }
    }
    1
}

/// An error's message with its causes, each said once: a cause whose text
/// the message already holds (a file error that quotes the operating
/// system's) is not repeated.
pub fn error_text(e: &anyhow::Error) -> String {
    let mut text = e.to_string();
    for cause in e.chain().skip(1) {
        let c = cause.to_string();
        if !text.contains(&c) {
            text.push_str(": ");
            text.push_str(&c);
        }
    }
    text
}

/// Run the parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Eval(args) => eval::run(args),
        Command::Optimum(args) => optimum::run(args),
        Command::UrdfInfo(args) => urdf_info::run(args),
        Command::Tissue(args) => tissue::run(args),
        Command::Train(args) => train::run(args),
        Command::Sweep(args) => sweep::run(args),
        Command::Bench(args) => bench::run(args),
        Command::Replay(args) => replay::run(args),
        #[cfg(feature = "crtk")]
        Command::Crtk(args) => crtk::run(args),
    }
}

/// The command line's reference as Markdown: the help of `neuroretract`
/// and of every subcommand (what `--help` prints), each under a
/// `### \`neuroretract ...\`` heading, depth first in the order of `--help`.
/// `docs/cli.md` holds it between `<!-- cli-reference -->` markers, checked
/// by a test. Hidden commands (`crtk`, behind its feature) are left out.
pub fn reference_markdown() -> String {
    use clap::CommandFactory;
    fn walk(cmd: &mut clap::Command, path: &str, out: &mut String) {
        let help = cmd.render_long_help().to_string();
        out.push_str(&format!(
            "### `{path}`\n\n```text\n{}\n```\n\n",
            help.trim_end()
        ));
        let names: Vec<String> = cmd
            .get_subcommands()
            .filter(|s| s.get_name() != "help" && !s.is_hide_set())
            .map(|s| s.get_name().to_string())
            .collect();
        for name in names {
            let sub = cmd.find_subcommand_mut(&name).expect("listed above");
            walk(sub, &format!("{path} {name}"), out);
        }
    }
    // The same with and without the `crtk` feature: its commands are
    // documented in docs/crtk.md.
    let mut cmd = Cli::command();
    #[cfg(feature = "crtk")]
    {
        cmd = cmd.mut_subcommand("crtk", |c| c.hide(true));
    }
    cmd.build();
    let mut out = String::new();
    walk(&mut cmd, "neuroretract", &mut out);
    out
}
