//! `neuroretract eval`: episodes of a controller, their cost against Eq. 1.

use std::time::Instant;

use serde_json::json;

use super::TaskArgs;
use crate::config::Config;
use crate::control::{
    optimum, rollout, ClinicalGeometry, ConstantSpeed, Controller, DpGrid, Eq1, PressureRegulator,
    Rollout, Schedule,
};
use crate::env::{ArmEpisodeStats, Env};
use crate::record::{figure_path, RecordOptions, Recorder, Scene, SinkArgs};
use crate::run::EnvKind;

/// Which controller to evaluate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ControllerKind {
    /// The seed's Eq. 1 law.
    Eq1,
    /// Constant speed (`--speed`), stopping at the target.
    Constant,
    /// A trained agent (`--agent DIR`, its `agent.safetensors`).
    Agent,
    /// Clinical: PI regulation of the contact pressure, then hold (tuned).
    Pressure,
    /// Clinical: accepted practice, slow opening, release every 5 min (tuned).
    Practice,
    /// Clinical: the reference optimum's release schedule (searched first).
    Optimum,
    /// A bench yardstick (`neuroretract bench`), its parameters from the
    /// yardsticks file of the suite whose task this is: the best constant
    /// action of the task's action space.
    ConstantAction,
    /// Surgery yardstick: the best constant hold position.
    Hold,
    /// Surgery yardstick: the 20 mmHg rule of practice.
    #[value(name = "rule-20mmhg")]
    Rule20Mmhg,
    /// Surgery yardstick: the reactive rule tuned on the training patients.
    PopulationRule,
    /// Surgery yardstick: the model-predictive estimator.
    Mpc,
    /// Bench yardstick: the suite's preset's networks at their initial
    /// weights.
    Untrained,
}

impl ControllerKind {
    /// The bench yardstick this controller is, if it is one.
    fn yardstick(self) -> Option<crate::bench::Yardstick> {
        use crate::bench::Yardstick as Y;
        Some(match self {
            ControllerKind::ConstantAction => Y::ConstantAction,
            ControllerKind::Hold => Y::Hold,
            ControllerKind::Rule20Mmhg => Y::Rule20Mmhg,
            ControllerKind::PopulationRule => Y::PopulationRule,
            ControllerKind::Mpc => Y::Mpc,
            ControllerKind::Untrained => Y::Untrained,
            _ => return None,
        })
    }

    /// The name in `--controller`.
    fn name(self) -> String {
        use clap::ValueEnum;
        self.to_possible_value().map_or_else(
            || format!("{self:?}").to_lowercase(),
            |v| v.get_name().to_string(),
        )
    }
}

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
    /// task with the tilt control (`[task] tilt_max_rad`).
    #[arg(long)]
    pub tilt_gain: Option<f64>,
    /// Where to record the episodes (none by default): episode `2k` is the
    /// controller's `k`-th, `2k + 1` the Eq. 1 law's on the same seed. A
    /// file recording gets `NAME_episode.png` (the first episode against
    /// Eq. 1) beside it.
    #[command(flatten)]
    pub sink: SinkArgs,
    /// Write over an existing `--record` file and its figures.
    #[arg(long)]
    pub force: bool,
    /// Clinical tasks: skip the reference optimum's search (a few seconds;
    /// `J_opt` is then null).
    #[arg(long)]
    pub no_optimum: bool,
}

/// One evaluated episode beside the Eq. 1 law on the same environment.
#[derive(Debug, Clone)]
pub struct Evaluated {
    /// The controller's episode.
    pub rollout: Rollout,
    /// The Eq. 1 law's episode with the same seed.
    pub eq1: Rollout,
    /// The arm's 3D frames of both episodes, when filmed (recording an arm).
    pub frames: Option<(Vec<crate::record::Frame>, Vec<crate::record::Frame>)>,
    /// Time spent stepping the controller's episode, s.
    pub wall_s: f64,
    /// The DP optimum on this episode's tissue, if asked and applicable.
    pub j_opt: Option<f64>,
    /// The arm's tracking of the controller's episode (arm only).
    pub arm: Option<ArmEpisodeStats>,
    /// Clinical tasks: the best successful `J` of the tuned baselines (Eq. 1,
    /// pressure PI, practice) on the same seed (the same patient).
    pub best_baseline_j: Option<f64>,
    /// Clinical tasks: whether this patient's fully relaxed pressure at the
    /// working window's lower edge is within the limit
    /// ([`crate::tissue::Tissue::relaxed_pressure_pa`]). When it is not, no controller
    /// that only advances can hold the exposure for ever under the limit.
    pub relaxed_openable: Option<bool>,
    /// The controller's episode's worst cell under the blade
    /// ([`crate::pressure_map`]): the map of this episode's tissue at the
    /// default resolution, scaled to the lumped pressure at every step.
    pub worst_cell: crate::pressure_map::WorstCell,
    /// Clinical tasks: the harm of the worst region under the blade (the
    /// blade's mean pressure is the books', in `rollout.clinical`).
    pub region_harm: Option<RegionHarms>,
}

/// An episode's harm under the blade by region ([`crate::pressure_map::worst_region_harm`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RegionHarms {
    /// The worst region (the peak cell's pressure at every step).
    pub worst: crate::pressure_map::RegionHarm,
    /// One cell is the peak at every depth: `worst` is that cell's harm
    /// (otherwise an upper bound over cells).
    pub one_peak_cell: bool,
    /// Surgery: the human criterion on the worst region (its longest low
    /// stretch past the patient's own limit): 0 or 1.
    pub worst_infarct_criterion: Option<f64>,
}

/// The contact map `eval` reports on: the defaults, on the shield's cells
/// when it certifies the peak cell, else on the harm's when the books score
/// the worst region.
fn map_config(task: &crate::task::Task) -> crate::pressure_map::MapConfig {
    let default = crate::pressure_map::MapConfig::default();
    let cell_m = task
        .shield_peak_cell_m
        .or(task.clinical.and_then(|c| c.harm_cell_m))
        .unwrap_or(default.cell_m);
    crate::pressure_map::MapConfig { cell_m, ..default }
}

/// What the shield certifies: `mean` (the blade's mean pressure) or
/// `peak_cell` (the contact map's, `task.shield_peak_cell_m`).
fn shield_certifies(task: &crate::task::Task) -> &'static str {
    if task.shield_peak_cell_m.is_some() {
        "peak_cell"
    } else {
        "mean"
    }
}

/// Depths of the per-episode table of the map's peak-to-mean ratio.
const MAP_TABLE_DEPTHS: usize = 8;

/// The worst cell of `r` on `tissue` with the default map, and on a
/// clinical task the harm by region (`env` after the episode: its books'
/// ischaemia parameters and procedure).
fn episode_worst_cell(
    tissue: &crate::tissue::Tissue,
    r: &Rollout,
    env: &dyn Env,
) -> (crate::pressure_map::WorstCell, Option<RegionHarms>) {
    use crate::pressure_map::{worst_cell, worst_region_harm, RatioTable, WorstCell};
    let max_x = r.steps.iter().map(|s| s.x_m).fold(0.0, f64::max);
    let cfg = map_config(env.task());
    // With the tilt control the episode's own records hold the map at the
    // blade's tilt on the fold (its peak cell at each step's end): the
    // figures are read from them, on a ratio of 1.
    let tilted = r.steps.iter().any(|s| s.peak_cell_pa.is_some());
    let peak_of = |s: &crate::control::StepRecord| s.peak_cell_pa.unwrap_or(s.pressure_pa);
    let table =
        (max_x > 0.0 && !tilted).then(|| RatioTable::new(tissue, &cfg, max_x, MAP_TABLE_DEPTHS));
    let cell = if tilted {
        r.steps
            .iter()
            .filter(|s| s.x_m > 0.0 && s.pressure_pa > 0.0)
            .fold(WorstCell::default(), |w, s| {
                let peak = peak_of(s);
                if peak > w.peak_cell_pa {
                    WorstCell {
                        peak_cell_pa: peak,
                        mean_pa: s.pressure_pa,
                        peak_over_mean: peak / s.pressure_pa,
                        depth_m: s.x_m,
                    }
                } else {
                    w
                }
            })
    } else {
        table.as_ref().map_or_else(Default::default, |t| {
            worst_cell(t, r.steps.iter().map(|s| (s.x_m, s.peak_pressure_pa)))
        })
    };
    let core = env.core();
    let region = core.ischaemia_params().map(|params| {
        let procedure = core.procedure();
        let threshold = core.task().clinical.and_then(|c| c.surgery).map_or(
            crate::task::SurgerySpec::default().rpp_threshold_mmhg,
            |s| s.rpp_threshold_mmhg,
        );
        let map = |t: f64| procedure.map_or(params.map_mmhg, |p| p.map_mmhg(t));
        // Without the tilt control `peak_of` is the step's pressure.
        let steps = r.steps.iter().map(|s| (s.t_s, s.x_m, peak_of(s)));
        let uniform = RatioTable::uniform(&cfg);
        let table = table.as_ref().unwrap_or(&uniform);
        let worst = worst_region_harm(table, &params, map, threshold, steps);
        RegionHarms {
            worst,
            // A tilted blade's peak moves between cells.
            one_peak_cell: !tilted && table.one_peak_cell(),
            worst_infarct_criterion: procedure
                .map(|p| f64::from(u8::from(worst.longest_low_rpp_s > p.rpp_duration_s))),
        }
    });
    (cell, region)
}

/// One episode of `controller` on `seed`, filmed in 3D when `film` and
/// `env` is the arm co-simulation.
fn run_episode(
    env: &mut dyn Env,
    controller: &mut dyn Controller,
    seed: u64,
    film: bool,
) -> (Rollout, Option<Vec<crate::record::Frame>>) {
    match env.as_arm_mut().filter(|_| film) {
        Some(arm) => {
            let (r, frames) = crate::record::filmed_rollout(arm, controller, seed, None);
            (r, Some(frames))
        }
        None => (rollout(env, controller, seed), None),
    }
}

/// The most episodes one `eval` runs (`--episodes`).
pub const MAX_EPISODES: u64 = 10_000;

/// Episodes of an arm evaluation whose 3D frames a recording keeps (the
/// others are recorded as time series only).
pub const FILMED_EPISODES: u64 = 10;

/// Run `controller` and the Eq. 1 law for `episodes` seeds (in the arm
/// co-simulation the first [`FILMED_EPISODES`] filmed in 3D when `film`).
#[allow(clippy::too_many_arguments)]
pub fn evaluate(
    env: &mut dyn Env,
    controller: &mut dyn Controller,
    first_seed: u64,
    episodes: u64,
    dp_gap: bool,
    clinical_j_opt: Option<f64>,
    area_m2: f64,
    film: bool,
) -> Vec<Evaluated> {
    let task = env.task().clone();
    (0..episodes)
        .map(|k| {
            let seed = first_seed.wrapping_add(k);
            let start = Instant::now();
            // Filmed in the arm when recording (the 3D frames of both runs),
            // the first `FILMED_EPISODES` only: frames are kept in memory.
            let film = film && k < FILMED_EPISODES;
            let (r, r_frames) = run_episode(env, controller, seed, film);
            let wall_s = start.elapsed().as_secs_f64();
            let arm = env.arm_stats();
            let (worst_cell, region_harm) = {
                let nominal = env.core().nominal_tissue().clone();
                episode_worst_cell(env.tissue().unwrap_or(&nominal), &r, &*env)
            };
            let (eq1, eq1_frames) = run_episode(env, &mut Eq1::for_task(&task), seed, film);
            let j_opt = if task.clinical.is_some() {
                clinical_j_opt
            } else {
                (dp_gap && env.tissue().is_some_and(|t| t.viscoelastic.is_none())).then(|| {
                    optimum(&task, env.tissue().unwrap(), r.x_d_m, DpGrid::default()).j_opt
                })
            };
            // Only an aggregate reports it: one episode skips the baselines.
            let best_baseline_j = ClinicalGeometry::of(&task, area_m2)
                .filter(|_| episodes > 1)
                .map(|g| {
                    let horizon_s = task.horizon_steps as f64 * task.ts_s;
                    let pi = rollout(env, &mut PressureRegulator::tuned(g), seed);
                    let practice = rollout(env, &mut Schedule::practice_tuned(g, horizon_s), seed);
                    [&eq1, &pi, &practice]
                        .iter()
                        .filter(|b| b.success)
                        .map(|b| b.j)
                        .fold(f64::INFINITY, f64::min)
                });
            let relaxed_openable = task.clinical.as_ref().zip(env.tissue()).map(|(c, t)| {
                t.relaxed_pressure_pa(c.exposure_m - c.exposure_tolerance_m)
                    <= task.pressure_limit_pa
            });
            Evaluated {
                rollout: r,
                eq1,
                frames: r_frames.zip(eq1_frames),
                wall_s,
                j_opt,
                arm,
                best_baseline_j,
                relaxed_openable,
                worst_cell,
                region_harm,
            }
        })
        .collect()
}

/// Refuse, by name, an option that does not apply to the chosen controller,
/// environment or task (it would otherwise be ignored silently).
fn refuse_inapplicable(
    args: &EvalArgs,
    controller: ControllerKind,
    config: &Config,
) -> crate::Result<()> {
    let refuse =
        |flag: &str, value: String, reason: String| Err(crate::Error::invalid(flag, value, reason));
    if let (Some(speed), false) = (args.speed_m_s, controller == ControllerKind::Constant) {
        return refuse(
            "--speed",
            speed.to_string(),
            format!("only with --controller constant, not {controller:?}").to_lowercase(),
        );
    }
    if let (Some(urdf), false) = (&args.urdf, args.env == EnvKind::Arm) {
        return refuse(
            "--urdf",
            urdf.display().to_string(),
            "only with --env arm".into(),
        );
    }
    if args.dp_gap {
        let elastic = !config.tissue.viscoelastic;
        if config.task.clinical.is_some() || !elastic {
            return refuse(
                "--dp-gap",
                "true".into(),
                format!(
                    "the dynamic-programming optimum is for the elastic, non-clinical tasks; \
                     the `{}` task {}",
                    config.preset.name(),
                    if config.task.clinical.is_some() {
                        "is clinical (its reference optimum is reported without --dp-gap)"
                    } else {
                        "has a viscoelastic tissue"
                    }
                ),
            );
        }
    }
    Ok(())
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
    let controller_kind = match (args.controller, &args.agent) {
        (None, Some(_)) | (Some(ControllerKind::Agent), _) => ControllerKind::Agent,
        (None, None) => ControllerKind::Eq1,
        (Some(other), Some(dir)) => {
            return Err(crate::Error::invalid(
                "--agent",
                dir.display().to_string(),
                format!(
                    "is for --controller agent, not --controller {}",
                    format!("{other:?}").to_lowercase()
                ),
            )
            .into())
        }
        (Some(other), None) => other,
    };
    let mut config = agent_task(&args)?;
    // The bench suite whose task this is (before --randomize changes it).
    let suite = crate::bench::suite_of(&config);
    args.sink.validate()?;
    if args.randomize {
        config.randomization.enabled = true;
    }
    if !(1..=MAX_EPISODES).contains(&args.episodes) {
        return Err(crate::Error::invalid(
            "--episodes",
            args.episodes,
            format!(
                "must be from 1 to {MAX_EPISODES} (each episode's traces are kept in memory \
                 for the report)"
            ),
        )
        .into());
    }
    refuse_inapplicable(&args, controller_kind, &config)?;
    if let Some(record) = &args.sink.record {
        crate::run::dir::refuse_existing_recording(record, args.force)?;
    }
    let mut env = args.env.build(&config, args.urdf.as_deref())?.boxed();
    let mut controller: Box<dyn Controller> = match controller_kind {
        ControllerKind::Eq1 => Box::new(Eq1::for_task(&config.task)),
        ControllerKind::Constant => {
            let v_max = config.task.v_max_m_s;
            let speed = args.speed_m_s.unwrap_or(v_max);
            if !(speed.is_finite() && speed > 0.0 && speed <= v_max) {
                return Err(crate::Error::invalid(
                    "--speed",
                    speed.to_string(),
                    format!(
                        "must be a positive speed in m/s, at most the task's \
                         task.v_max_m_s = {v_max}"
                    ),
                )
                .into());
            }
            Box::new(ConstantSpeed {
                speed_m_s: speed,
                ts_s: config.task.ts_s,
            })
        }
        ControllerKind::Agent => {
            let Some(dir) = &args.agent else {
                return Err(crate::Error::invalid(
                    "--agent",
                    "(missing)",
                    "--controller agent needs --agent DIR (a run folder)",
                )
                .into());
            };
            let path = if dir.is_dir() {
                dir.join("agent.safetensors")
            } else {
                dir.clone()
            };
            let actor = crate::agent::checkpoint::load_actor(&path)?;
            let history = crate::agent::checkpoint::load_history(&path)?;
            let inputs = history.input_dim_with(env.obs_dim(), actor.act_dim());
            if actor.obs_dim() != inputs {
                return Err(crate::Error::invalid(format!("{}: actor input", path.display()), actor.obs_dim().to_string(), format!(
                        "the {} task observes {} features, {inputs} inputs with the agent's memory window (was the agent trained on another preset?)",
                        config.preset.name(),
                        env.obs_dim(),
                    ))
                .into());
            }
            Box::new(crate::agent::Policy::with_history(
                actor,
                env.task(),
                history,
            )?)
        }
        ControllerKind::Pressure | ControllerKind::Practice | ControllerKind::Optimum => {
            let area = config.tissue.area_m2;
            let Some(g) = crate::control::ClinicalGeometry::of(&config.task, area) else {
                return Err(crate::Error::invalid(
                    "--controller",
                    format!("{controller_kind:?}").to_lowercase(),
                    "a clinical baseline needs a clinical task (--preset clinical)",
                )
                .into());
            };
            let horizon_s = config.task.horizon_steps as f64 * config.task.ts_s;
            match controller_kind {
                ControllerKind::Pressure => Box::new(crate::control::PressureRegulator::tuned(g)),
                ControllerKind::Practice => {
                    Box::new(crate::control::Schedule::practice_tuned(g, horizon_s))
                }
                _ => {
                    let o = clinical_reference(&config)?;
                    Box::new(o.best.controller(g))
                }
            }
        }
        kind => {
            let y = kind
                .yardstick()
                .expect("every other controller is a yardstick");
            let Some(suite) = suite else {
                return Err(crate::Error::invalid(
                    "--controller",
                    kind.name(),
                    "a bench yardstick, tuned for the bench suites' tasks only, and this task \
                     is none of them (they are the presets variational, goal, robust, clinical, \
                     clinical-robust and surgery, and assets/surgery_deep.toml, unchanged)",
                )
                .into());
            };
            let file = crate::bench::Yardsticks::load_for(suite, EnvKind::Kinematic)?;
            match crate::bench::yardstick(suite, y, &file.params, env.as_ref())? {
                crate::bench::Driven::Env(c) => c,
                crate::bench::Driven::Oracle(_) => unreachable!("the oracle is not offered"),
            }
        }
    };
    if let Some(gain) = args.tilt_gain {
        if config.task.tilt_max_rad.is_none() {
            return Err(crate::Error::invalid(
                "--tilt-gain",
                gain,
                "needs a task with the tilt control ([task] tilt_max_rad in --config)",
            )
            .into());
        }
        if !(gain.is_finite() && gain >= 0.0) {
            return Err(crate::Error::invalid(
                "--tilt-gain",
                gain,
                "must be a finite number >= 0 (rad/s per unit imbalance)",
            )
            .into());
        }
        controller = Box::new(crate::control::TiltEvener::new(
            controller,
            gain,
            &config.task,
        ));
    }
    // The clinical optimum applies to the nominal tissue (not to drawn patients).
    let clinical_j_opt =
        if config.task.clinical.is_some() && !config.randomization.enabled && !args.no_optimum {
            Some(clinical_reference(&config)?.j_opt)
        } else {
            None
        };
    let results = evaluate(
        env.as_mut(),
        controller.as_mut(),
        args.seed,
        args.episodes,
        args.dp_gap,
        clinical_j_opt,
        config.tissue.area_m2,
        args.sink.sink().is_some(),
    );
    if let Some(sink) = args.sink.sink() {
        let name = controller_kind.name();
        let label = match controller_kind {
            ControllerKind::Eq1 => "Eq. 1",
            ControllerKind::Constant => "constant speed",
            ControllerKind::Agent => "agent",
            ControllerKind::Pressure => "pressure PI",
            ControllerKind::Practice => "practice",
            ControllerKind::Optimum => "optimum",
            _ => name.as_str(),
        };
        record(sink, &config, &results, label, env.as_mut())?;
    }
    let ratio = Ratio::of(controller_kind, &config.task);
    let mut report = if results.len() == 1 {
        episode_json(&results[0], env.as_ref(), ratio)
    } else {
        aggregate_json(&results, &config.task, ratio)
    };
    if let Some(map) = report.as_object_mut() {
        map.insert("controller".into(), json!(controller_kind.name()));
        map.insert(
            "J_ratio_reference".into(),
            json!(match ratio {
                Ratio::Eq1 => "J / J_eq1: the seed's Eq. 1 law on the same seed",
                Ratio::Itself =>
                    "none: the controller is Eq. 1, the reference itself (J_ratio is null)",
                Ratio::NotOnTask =>
                    "none: Eq. 1 is no yardstick of the surgery task (J_ratio is null); \
                     compare controllers with `neuroretract bench`",
            }),
        );
    }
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
    results: &[Evaluated],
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
        crate::plot::episode_figure(
            &figure_path(&path, "episode"),
            &first.rollout,
            label,
            &first.eq1,
        )?;
    }
    Ok(())
}

/// What `J_ratio` compares with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ratio {
    /// `J / J_eq1`: the seed's and the clinical tasks, for a controller
    /// other than Eq. 1.
    Eq1,
    /// None: the controller is Eq. 1 itself.
    Itself,
    /// None: Eq. 1 is no yardstick of the task (surgery).
    NotOnTask,
}

impl Ratio {
    fn of(kind: ControllerKind, task: &crate::task::Task) -> Self {
        if task.clinical.and_then(|c| c.surgery).is_some() {
            Ratio::NotOnTask
        } else if kind == ControllerKind::Eq1 {
            Ratio::Itself
        } else {
            Ratio::Eq1
        }
    }

    /// `j / j_eq1`, or None where there is no ratio.
    fn value(self, j: f64, j_eq1: f64) -> Option<f64> {
        (self == Ratio::Eq1).then(|| j / j_eq1)
    }
}

/// The JSON of one episode: `J`, `J_eq1`, `J_ratio`, ... in SI units.
pub fn episode_json(e: &Evaluated, env: &dyn Env, ratio: Ratio) -> serde_json::Value {
    let r = &e.rollout;
    let mut report = json!({
        "x_d": r.x_d_m,
        "J": r.j,
        "J_eq1": e.eq1.j,
        "J_ratio": ratio.value(r.j, e.eq1.j),
        "J_star": env.core().j_star(),
        "J_opt": e.j_opt,
        "x_end": r.x_end_m,
        "success": r.success,
        "termination": r.termination,
        "peak_force_N": r.peak_force_n,
        "peak_pressure_Pa": r.peak_pressure_pa,
        "peak_pressure_mmHg": crate::tissue::pa_to_mmhg(r.peak_pressure_pa),
        "peak_cell_pressure_Pa": e.worst_cell.peak_cell_pa,
        "peak_cell_pressure_mmHg": crate::tissue::pa_to_mmhg(e.worst_cell.peak_cell_pa),
        "mean_pressure_Pa": e.worst_cell.mean_pa,
        "map_peak_over_mean": e.worst_cell.peak_over_mean,
        "map_cell_m": map_config(env.task()).cell_m,
        "map_cells": map_config(env.task()).cells(),
        "shield_certifies": shield_certifies(env.task()),
        "episode_return": r.episode_return,
        "steps": r.steps.len(),
        "nan_actions": r.nan_actions,
        "shield_interventions": r.interventions,
        "shield_retreats": r.shield_retreats,
        "limit_breaches": r.limit_breaches,
        "faulted": r.faulted,
        "wall_s": e.wall_s,
    });
    if let (Some(h), Some(map)) = (&e.region_harm, report.as_object_mut()) {
        map.insert(
            "worst_region".into(),
            json!({
                "peak_ischaemic_load": h.worst.peak_load_min,
                "infarct_probability": h.worst.infarct_probability,
                "longest_low_rpp_s": h.worst.longest_low_rpp_s,
                "infarct_criterion": h.worst_infarct_criterion,
                "one_peak_cell": h.one_peak_cell,
            }),
        );
    }
    if let (Some(c), Some(map)) = (&r.clinical, report.as_object_mut()) {
        map.insert("ischaemic_dose".into(), json!(c.ischaemic_dose_min));
        map.insert("peak_ischaemic_load".into(), json!(c.peak_load_min));
        map.insert("infarct_probability".into(), json!(c.infarct_probability));
        map.insert("injury".into(), json!(c.injury));
        map.insert("lost_time_s".into(), json!(c.lost_time_s));
        map.insert("work_s".into(), json!(c.work_s));
        map.insert("releases".into(), json!(c.releases));
        map.insert("demand_s".into(), json!(c.demand_s));
        map.insert("longest_low_rpp_s".into(), json!(c.longest_low_rpp_s));
        map.insert("infarct_criterion".into(), json!(c.infarct_criterion));
    }
    if let (Some(st), Some(map)) = (e.arm, report.as_object_mut()) {
        map.insert("track_rms_mm_s".into(), json!(st.track_rms_mm_s));
        map.insert("lateral_max_mm".into(), json!(st.lateral_max_mm));
        map.insert("orientation_max_deg".into(), json!(st.orientation_max_deg));
        map.insert(
            "force_sensor_err_rel".into(),
            json!(st.force_sensor_err_rel),
        );
        map.insert("fold_gap_max_mm".into(), json!(st.fold_gap_max_mm));
    }
    report
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i]
}

/// The JSON of many episodes: success rate, `J_ratio` distribution, peak
/// pressure, shield interventions.
pub fn aggregate_json(
    results: &[Evaluated],
    task: &crate::task::Task,
    ratio: Ratio,
) -> serde_json::Value {
    let pressure_limit_pa = task.pressure_limit_pa;
    let n = results.len() as f64;
    let mut ratios: Vec<f64> = results
        .iter()
        .filter_map(|e| ratio.value(e.rollout.j, e.eq1.j))
        .collect();
    ratios.sort_by(f64::total_cmp);
    let of_ratios = |q: f64| (!ratios.is_empty()).then(|| percentile(&ratios, q));
    let mut gaps: Vec<f64> = results
        .iter()
        .filter_map(|e| e.j_opt.map(|o| e.rollout.j / o))
        .collect();
    gaps.sort_by(f64::total_cmp);
    let peak = results
        .iter()
        .map(|e| e.rollout.peak_pressure_pa)
        .fold(0.0, f64::max);
    let worst = results.iter().map(|e| e.worst_cell).fold(
        crate::pressure_map::WorstCell::default(),
        |a, b| {
            if b.peak_cell_pa > a.peak_cell_pa {
                b
            } else {
                a
            }
        },
    );
    let count = |f: &dyn Fn(&Evaluated) -> bool| results.iter().filter(|e| f(e)).count();
    let beats = count(&|e| e.rollout.j < e.eq1.j);
    let mut over_baseline: Vec<f64> = results
        .iter()
        // Only patients on which some baseline succeeds have a yardstick.
        .filter_map(|e| {
            e.best_baseline_j
                .filter(|b| b.is_finite())
                .map(|b| e.rollout.j / b)
        })
        .collect();
    over_baseline.sort_by(f64::total_cmp);
    let mut js: Vec<f64> = results.iter().map(|e| e.rollout.j).collect();
    js.sort_by(f64::total_cmp);
    let clinical: Vec<&crate::env::ClinicalOutcome> = results
        .iter()
        .filter_map(|e| e.rollout.clinical.as_ref())
        .collect();
    let mut report = json!({
        "episodes": results.len(),
        "J_mean": js.iter().sum::<f64>() / n,
        "J_p05": percentile(&js, 0.05),
        "J_p50": percentile(&js, 0.5),
        "J_p95": percentile(&js, 0.95),
        "success_rate": count(&|e| e.rollout.success) as f64 / n,
        "eq1_success_rate": count(&|e| e.eq1.success) as f64 / n,
        "J_ratio": of_ratios(0.5),
        "J_ratio_p05": of_ratios(0.05),
        "J_ratio_p50": of_ratios(0.5),
        "J_ratio_p95": of_ratios(0.95),
        "J_ratio_max": ratios.last().copied(),
        "beats_eq1_fraction": beats as f64 / n,
        "J_over_J_opt_p50": percentile(&gaps, 0.5),
        "J_over_J_opt_p95": percentile(&gaps, 0.95),
        "dp_episodes": gaps.len(),
        "peak_pressure_Pa": peak,
        "peak_pressure_mmHg": crate::tissue::pa_to_mmhg(peak),
        "pressure_limit_Pa": pressure_limit_pa,
        "peak_cell_pressure_Pa": worst.peak_cell_pa,
        "peak_cell_pressure_mmHg": crate::tissue::pa_to_mmhg(worst.peak_cell_pa),
        "mean_pressure_Pa": worst.mean_pa,
        "map_peak_over_mean": worst.peak_over_mean,
        "map_cell_m": map_config(task).cell_m,
        "map_cells": map_config(task).cells(),
        "shield_certifies": shield_certifies(task),
        "over_pressure_limit_episodes": count(&|e| e.rollout.peak_pressure_pa > pressure_limit_pa),
        "peak_cell_over_limit_episodes": count(&|e| e.worst_cell.peak_cell_pa > pressure_limit_pa),
        "shield_interventions": results.iter().map(|e| e.rollout.interventions).sum::<usize>(),
        "shield_retreats": results.iter().map(|e| e.rollout.shield_retreats).sum::<usize>(),
        "limit_breaches": results.iter().map(|e| e.rollout.limit_breaches).sum::<u64>(),
        "nan_actions": results.iter().map(|e| e.rollout.nan_actions).sum::<usize>(),
        "faulted_episodes": count(&|e| e.rollout.faulted),
        "wall_s": results.iter().map(|e| e.wall_s).sum::<f64>(),
    });
    if let (false, Some(map)) = (clinical.is_empty(), report.as_object_mut()) {
        let m = clinical.len() as f64;
        map.insert(
            "J_over_best_baseline_p05".into(),
            json!(percentile(&over_baseline, 0.05)),
        );
        map.insert(
            "J_over_best_baseline_p50".into(),
            json!(percentile(&over_baseline, 0.5)),
        );
        map.insert(
            "J_over_best_baseline_p95".into(),
            json!(percentile(&over_baseline, 0.95)),
        );
        map.insert("baseline_episodes".into(), json!(over_baseline.len()));
        let harms: Vec<&RegionHarms> = results
            .iter()
            .filter_map(|e| e.region_harm.as_ref())
            .collect();
        let h = harms.len().max(1) as f64;
        map.insert(
            "worst_region".into(),
            json!({
                "infarct_probability_mean": harms.iter().map(|r| r.worst.infarct_probability).sum::<f64>() / h,
                "injury_rate": harms.iter().filter(|r| r.worst.infarct_probability >= 0.5).count() as f64 / h,
                "infarct_criterion_rate": harms.iter().filter_map(|r| r.worst_infarct_criterion).sum::<f64>() / h,
                "longest_low_rpp_s_max": harms.iter().map(|r| r.worst.longest_low_rpp_s).fold(0.0, f64::max),
                "one_peak_cell_episodes": harms.iter().filter(|r| r.one_peak_cell).count(),
            }),
        );
        let openable: Vec<&Evaluated> = results
            .iter()
            .filter(|e| e.relaxed_openable == Some(true))
            .collect();
        map.insert("relaxed_openable_episodes".into(), json!(openable.len()));
        map.insert(
            "success_rate_relaxed_openable".into(),
            json!(
                openable.iter().filter(|e| e.rollout.success).count() as f64
                    / openable.len().max(1) as f64
            ),
        );
        map.insert(
            "beats_best_baseline_fraction".into(),
            json!(over_baseline.iter().filter(|r| **r < 1.0).count() as f64 / m),
        );
        map.insert(
            "injury_rate".into(),
            json!(clinical.iter().filter(|c| c.injury).count() as f64 / m),
        );
        map.insert(
            "lost_time_s_mean".into(),
            json!(clinical.iter().map(|c| c.lost_time_s).sum::<f64>() / m),
        );
        map.insert(
            "infarct_criterion_rate".into(),
            json!(clinical.iter().map(|c| c.infarct_criterion).sum::<f64>() / m),
        );
        map.insert(
            "longest_low_rpp_s_max".into(),
            json!(clinical
                .iter()
                .map(|c| c.longest_low_rpp_s)
                .fold(0.0, f64::max)),
        );
        map.insert(
            "releases_mean".into(),
            json!(clinical.iter().map(|c| c.releases as f64).sum::<f64>() / m),
        );
        map.insert(
            "nan_steps".into(),
            json!(results
                .iter()
                .flat_map(|e| &e.rollout.steps)
                .filter(|s| !(s.x_m.is_finite() && s.pressure_pa.is_finite()))
                .count()),
        );
    }
    report
}

/// The clinical reference optimum of a configuration on its nominal tissue
/// in the kinematic model (the schedule search of
/// [`crate::control::clinical_optimum`]: up to 3 releases, 4 restarts each).
pub fn clinical_reference(config: &Config) -> crate::Result<crate::control::ClinicalOptimum> {
    let tissue = config.tissue.build()?;
    let mut env = crate::env::KinematicEnv::new(config.task.clone(), tissue);
    crate::control::clinical_optimum(&mut env, config.tissue.area_m2, 3, 4, 0).ok_or_else(|| {
        crate::Error::invalid(
            "preset",
            config.preset.name(),
            "the clinical optimum needs a clinical task",
        )
    })
}
