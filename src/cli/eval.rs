//! `neuroretract eval`: episodes of a controller, their cost against Eq. 1.
//! A thin adapter over [`crate::run::eval`]: the arguments in, the typed
//! report printed, the episodes recorded.

use super::TaskArgs;
use crate::config::Config;
use crate::env::Env;
use crate::env::EnvKind;
use crate::record::{figure_path, RecordOptions, Recorder, Scene, SinkArgs};
use crate::run::eval::{ControllerKind, EvaluatedEpisode, Request};

/// Options of `eval`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// The task.
    #[command(flatten)]
    pub task: TaskArgs,
    /// Controller.
    /// Default `eq1`, or `agent` when `--agent` is given.
    #[arg(long, value_enum)]
    pub controller: Option<ControllerKind>,
    /// Environment.
    #[arg(long, value_enum, default_value = "kinematic")]
    pub env: EnvKind,
    /// Speed of the constant controller, m/s (default: the task's v_max).
    #[arg(long = "speed")]
    pub speed_m_s: Option<f64>,
    /// Run folder (or `.safetensors` file) of the agent for `--controller agent`.
    #[arg(long)]
    pub agent: Option<std::path::PathBuf>,
    /// Arm URDF for `--env arm` (default: the project's `urdf/retractor_arm.urdf`).
    #[arg(long)]
    pub urdf: Option<std::path::PathBuf>,
    /// Seed of the first episode (target draw, tissue draw, noise); episode
    /// `k` uses `seed + k`.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Episodes to run; more than one prints an aggregate.
    #[arg(long, default_value_t = 1)]
    pub episodes: u64,
    /// Draw a new tissue and sensor noise every episode (the config's
    /// `[randomization]` ranges).
    #[arg(long)]
    pub randomize: bool,
    /// Also solve each episode's tissue by dynamic programming (elastic
    /// tissue only) and report the gap to the optimum.
    #[arg(long)]
    pub dp_gap: bool,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
    /// Even out the blade's tilt with `control::TiltEvener` at this gain
    /// (rad/s per unit end-row imbalance) around the controller; needs a
    /// task with the tilt control (`[task.tilt] max_rad`).
    #[arg(long)]
    pub tilt_gain: Option<f64>,
    /// Where to record the episodes (none by default): episode `2k` is the
    /// controller's `k`-th, `2k + 1` the Eq. 1 law's on the same seed. A
    /// file recording gets `NAME_episode.png` (the first episode against
    /// Eq. 1) beside it.
    #[command(flatten)]
    pub sink: SinkArgs,
    /// Also write the episodes as an MCAP file of ROS 2 messages (CRTK
    /// topics, for Foxglove, PlotJuggler, rerun; docs/recording.md): the
    /// controller's under `/neuroretract`, the Eq. 1 law's on the same
    /// seeds under `/neuroretract/eq1`.
    #[arg(long, value_name = "FILE.mcap")]
    pub mcap: Option<std::path::PathBuf>,
    /// Write over an existing `--record` file and its figures, or `--mcap` file.
    #[arg(long)]
    pub force: bool,
    /// Clinical tasks: skip the reference optimum's search (a few seconds;
    /// `J_opt` is then null).
    #[arg(long)]
    pub no_optimum: bool,
}

/// The task to evaluate: with `--agent DIR` and neither `--config` nor
/// `--preset`, the run's own `config.toml` (the task the agent was trained
/// on); an explicit `--preset` that differs from the run's is refused.
fn agent_task(args: &EvalArgs) -> crate::Result<Config> {
    let run_config = args
        .agent
        .as_ref()
        .map(|a| {
            if a.is_dir() {
                a.join("config.toml")
            } else {
                a.with_file_name("config.toml")
            }
        })
        .filter(|p| p.is_file());
    let Some(run_config) = run_config.filter(|_| args.task.config.is_none()) else {
        return args.task.resolve();
    };
    let run = TaskArgs {
        preset: None,
        config: Some(run_config.clone()),
        x_desired_m: args.task.x_desired_m,
    }
    .resolve()?;
    if let Some(p) = args.task.preset.filter(|p| *p != run.preset) {
        return Err(crate::Error::invalid(
            "--preset",
            p.name(),
            format!(
                "the agent was trained on `{}` ({}); drop --preset to evaluate that task, \
                 or give --config for another",
                run.preset.name(),
                run_config.display()
            ),
        ));
    }
    Ok(run)
}

/// Run `eval`.
pub fn run(args: EvalArgs) -> anyhow::Result<()> {
    let controller = ControllerKind::resolve(args.controller, args.agent.as_deref())?;
    let config = agent_task(&args)?;
    args.sink.validate()?;
    if let Some(record) = &args.sink.record {
        crate::run::dir::refuse_existing_recording(record, args.force)?;
    }
    if let Some(path) = &args.mcap {
        crate::record::check_mcap_target("--mcap", path, args.force)?;
    }
    let request = Request {
        controller,
        env: args.env,
        speed_m_s: args.speed_m_s,
        agent: args.agent.clone(),
        urdf: args.urdf.clone(),
        seed: args.seed,
        episodes: args.episodes,
        randomize: args.randomize,
        dp_gap: args.dp_gap,
        tilt_gain: args.tilt_gain,
        clinical_optimum: !args.no_optimum,
        film: args.sink.sink().is_some() || args.mcap.is_some(),
    };
    let mut evaluation = crate::run::eval::eval(config, &request)?;
    if let Some(sink) = args.sink.sink() {
        record(
            sink,
            &evaluation.config,
            &evaluation.results,
            &controller.label(),
            evaluation.env.as_mut(),
        )?;
    }
    if let Some(path) = &args.mcap {
        write_mcap(path, args.force, controller, &args, &mut evaluation)?;
    }
    let report = serde_json::to_value(&evaluation.report)?;
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        for (k, v) in report.as_object().into_iter().flatten() {
            println!("{k:>24}  {v}");
        }
    }
    Ok(())
}

/// Record `results` to `sink` and, for a file, draw the first episode
/// against Eq. 1 beside it: the arm in 3D when the episodes were filmed
/// there, else the kinematic model's blade and fold.
fn record(
    sink: crate::record::Sink,
    config: &Config,
    results: &[EvaluatedEpisode],
    label: &str,
    env: &mut dyn Env,
) -> crate::Result<()> {
    let scene = match env.as_arm_mut() {
        Some(arm) => crate::record::arm_scene(arm.world()),
        None => Scene::kinematic(),
    };
    let mut recorder = Recorder::open(sink, scene, RecordOptions::for_task(&config.task))?;
    for (k, e) in (0_u64..).zip(results) {
        let (r_frames, eq1_frames) = e.frames.clone().unzip();
        recorder.record_episode(2 * k, &e.rollout, r_frames)?;
        recorder.record_episode(2 * k + 1, &e.eq1, eq1_frames)?;
    }
    if let (Some(path), Some(first)) = (recorder.finish()?, results.first()) {
        crate::record::plot::episode_figure(
            &figure_path(&path, "episode"),
            &first.rollout,
            label,
            &first.eq1,
        )?;
    }
    Ok(())
}

/// Write the evaluation's episodes to `path` as MCAP: episode `k` of the
/// controller under `/neuroretract` beside the Eq. 1 law's under
/// `/neuroretract/eq1` (its frames on `/neuroretract/eq1/tf`), the pairs
/// laid end to end.
fn write_mcap(
    path: &std::path::Path,
    force: bool,
    controller: ControllerKind,
    args: &EvalArgs,
    evaluation: &mut crate::run::eval::Evaluation,
) -> crate::Result<()> {
    use crate::record::{McapEpisode, McapLayout, DEFAULT_NAMESPACE};
    let layout = match evaluation.env.as_arm_mut() {
        Some(arm) => McapLayout::arm(arm.world()),
        None => McapLayout::kinematic(),
    };
    let comparison = format!("{DEFAULT_NAMESPACE}/eq1");
    let groups = evaluation
        .results
        .iter()
        .map(|e| {
            let (r_frames, eq1_frames) = match &e.frames {
                Some((r, q)) => (Some(r.as_slice()), Some(q.as_slice())),
                None => (None, None),
            };
            vec![
                McapEpisode::new(DEFAULT_NAMESPACE, &e.rollout, r_frames),
                McapEpisode::new(&comparison, &e.eq1, eq1_frames).with_own_tf(),
            ]
        })
        .collect();
    let metadata = crate::record::mcap_metadata(
        &evaluation.config,
        &layout,
        &[
            ("controller", controller.name()),
            ("env", args.env.name().to_string()),
            ("seed", args.seed.to_string()),
            ("episodes", evaluation.results.len().to_string()),
            ("eq1_namespace", comparison.clone()),
        ],
    );
    crate::record::write_mcap(
        path,
        force,
        &crate::record::lay_end_to_end(groups),
        &layout,
        &metadata,
    )
}
