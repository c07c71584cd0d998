//! Evaluation: episodes of a controller on a task, each beside the seed's
//! Eq. 1 law on the same seed, and a typed report of them. `neuroretract
//! eval` is a thin adapter over [`eval`] (its arguments in, the report
//! printed, the episodes recorded).

use std::path::PathBuf;
use std::time::Instant;

use serde::Serialize;

use crate::config::Config;
use crate::control::{
    optimum, rollout, ClinicalGeometry, ConstantSpeed, Controller, DpGrid, Eq1, PressureRegulator,
    Rollout, Schedule,
};
use crate::env::EnvKind;
use crate::env::{ArmEpisodeStats, Env};
use crate::error::{Error, Result};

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
    pub fn yardstick(self) -> Option<crate::bench::Yardstick> {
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
    pub fn name(self) -> String {
        use clap::ValueEnum;
        self.to_possible_value().map_or_else(
            || format!("{self:?}").to_lowercase(),
            |v| v.get_name().to_string(),
        )
    }
}

impl ControllerKind {
    /// The controller an evaluation runs: `controller`, or `agent` when
    /// only `agent` is given, or `eq1` when neither is. An agent folder
    /// beside another controller is refused.
    pub fn resolve(controller: Option<Self>, agent: Option<&std::path::Path>) -> Result<Self> {
        match (controller, agent) {
            (None, Some(_)) | (Some(ControllerKind::Agent), _) => Ok(ControllerKind::Agent),
            (None, None) => Ok(ControllerKind::Eq1),
            (Some(other), Some(dir)) => Err(Error::invalid(
                "--agent",
                dir.display().to_string(),
                format!(
                    "is for --controller agent, not --controller {}",
                    other.name()
                ),
            )),
            (Some(other), None) => Ok(other),
        }
    }

    /// The label of this controller in a recording's figure.
    pub fn label(self) -> String {
        match self {
            ControllerKind::Eq1 => "Eq. 1".into(),
            ControllerKind::Constant => "constant speed".into(),
            ControllerKind::Agent => "agent".into(),
            ControllerKind::Pressure => "pressure PI".into(),
            ControllerKind::Practice => "practice".into(),
            ControllerKind::Optimum => "optimum".into(),
            other => other.name(),
        }
    }
}

/// What to evaluate, beside the task's configuration: the controller, the
/// environment and the episodes. The names of the errors are the command
/// line's options (`--speed`, `--episodes`, ...).
#[derive(Clone, Debug)]
pub struct Request {
    /// The controller ([`ControllerKind::resolve`]).
    pub controller: ControllerKind,
    /// The environment.
    pub env: EnvKind,
    /// The constant controller's speed, m/s (default: the task's `v_max`).
    pub speed_m_s: Option<f64>,
    /// The agent's run folder or `.safetensors` file (`agent` only).
    pub agent: Option<PathBuf>,
    /// The arm's URDF (`arm` only; default: the packaged arm).
    pub urdf: Option<PathBuf>,
    /// Seed of the first episode; episode `k` uses `seed + k`.
    pub seed: u64,
    /// Episodes, 1 to [`MAX_EPISODES`].
    pub episodes: u64,
    /// Draw a new tissue and sensor noise every episode (the config's
    /// `[randomization]` ranges).
    pub randomize: bool,
    /// Solve each episode's tissue by dynamic programming (elastic,
    /// non-clinical tasks) and report the gap.
    pub dp_gap: bool,
    /// Wrap the controller in [`crate::control::TiltEvener`] at this gain,
    /// rad/s per unit end-row imbalance (tasks with the tilt control).
    pub tilt_gain: Option<f64>,
    /// Clinical tasks: search the reference optimum on the nominal tissue
    /// (a few seconds) for `J_opt`.
    pub clinical_optimum: bool,
    /// Keep the arm's 3D frames of the first [`FILMED_EPISODES`] episodes
    /// (for a recording).
    pub film: bool,
}

impl Request {
    /// Eq. 1 for one episode from seed 0 on the kinematic model.
    pub fn new(controller: ControllerKind) -> Self {
        Request {
            controller,
            env: EnvKind::Kinematic,
            speed_m_s: None,
            agent: None,
            urdf: None,
            seed: 0,
            episodes: 1,
            randomize: false,
            dp_gap: false,
            tilt_gain: None,
            clinical_optimum: true,
            film: false,
        }
    }

    /// Refuse, by name, an option that does not apply to the controller,
    /// environment or task (it would otherwise be ignored silently).
    fn refuse_inapplicable(&self, config: &Config) -> Result<()> {
        let refuse =
            |flag: &str, value: String, reason: String| Err(Error::invalid(flag, value, reason));
        if !(1..=MAX_EPISODES).contains(&self.episodes) {
            return Err(Error::invalid(
                "--episodes",
                self.episodes,
                format!(
                    "must be from 1 to {MAX_EPISODES} (each episode's traces are kept in memory \
                     for the report)"
                ),
            ));
        }
        if let (Some(speed), false) = (self.speed_m_s, self.controller == ControllerKind::Constant)
        {
            return refuse(
                "--speed",
                speed.to_string(),
                format!("only with --controller constant, not {:?}", self.controller)
                    .to_lowercase(),
            );
        }
        if let (Some(urdf), false) = (&self.urdf, self.env == EnvKind::Arm) {
            return refuse(
                "--urdf",
                urdf.display().to_string(),
                "only with --env arm".into(),
            );
        }
        if self.dp_gap {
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
}

/// The controller of `request` on `config`'s task in `env`. `suite` is the
/// bench suite whose task this is (before any randomisation was switched
/// on), for the yardsticks.
pub fn build_controller(
    request: &Request,
    config: &Config,
    suite: Option<crate::bench::Suite>,
    env: &dyn Env,
) -> Result<Box<dyn Controller>> {
    let kind = request.controller;
    let mut controller: Box<dyn Controller> = match kind {
        ControllerKind::Eq1 => Box::new(Eq1::for_task(&config.task)),
        ControllerKind::Constant => {
            let v_max = config.task.v_max_m_s;
            let speed = request.speed_m_s.unwrap_or(v_max);
            if !(speed.is_finite() && speed > 0.0 && speed <= v_max) {
                return Err(Error::invalid(
                    "--speed",
                    speed.to_string(),
                    format!(
                        "must be a positive speed in m/s, at most the task's \
                         task.v_max_m_s = {v_max}"
                    ),
                ));
            }
            Box::new(ConstantSpeed {
                speed_m_s: speed,
                ts_s: config.task.ts_s,
            })
        }
        ControllerKind::Agent => {
            let Some(dir) = &request.agent else {
                return Err(Error::invalid(
                    "--agent",
                    "(missing)",
                    "--controller agent needs --agent DIR (a run folder)",
                ));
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
                return Err(Error::invalid(
                    format!("{}: actor input", path.display()),
                    actor.obs_dim().to_string(),
                    format!(
                        "the {} task observes {} features, {inputs} inputs with the agent's \
                         memory window (was the agent trained on another preset?)",
                        config.preset.name(),
                        env.obs_dim(),
                    ),
                ));
            }
            Box::new(crate::agent::Policy::with_history(
                actor,
                env.task(),
                history,
            )?)
        }
        ControllerKind::Pressure | ControllerKind::Practice | ControllerKind::Optimum => {
            let area = config.tissue.area_m2;
            let Some(g) = ClinicalGeometry::of(&config.task, area) else {
                return Err(Error::invalid(
                    "--controller",
                    kind.name(),
                    "a clinical baseline needs a clinical task (--preset clinical)",
                ));
            };
            let horizon_s = config.task.horizon_steps as f64 * config.task.ts_s;
            match kind {
                ControllerKind::Pressure => Box::new(PressureRegulator::tuned(g)),
                ControllerKind::Practice => Box::new(Schedule::practice_tuned(g, horizon_s)),
                _ => Box::new(clinical_reference(config)?.best.controller(g)),
            }
        }
        kind => {
            let y = kind
                .yardstick()
                .expect("every other controller is a yardstick");
            let Some(suite) = suite else {
                return Err(Error::invalid(
                    "--controller",
                    kind.name(),
                    "a bench yardstick, tuned for the bench suites' tasks only, and this task \
                     is none of them (they are the presets variational, goal, robust, clinical, \
                     clinical-robust and surgery, and assets/surgery_deep.toml, unchanged)",
                ));
            };
            let file = crate::bench::Yardsticks::load_for(suite, EnvKind::Kinematic)?;
            match crate::bench::yardstick(suite, y, &file.params, env)? {
                crate::bench::Driven::Env(c) => c,
                crate::bench::Driven::Oracle(_) => unreachable!("the oracle is not offered"),
            }
        }
    };
    if let Some(gain) = request.tilt_gain {
        if config.task.tilt_max_rad.is_none() {
            return Err(Error::invalid(
                "--tilt-gain",
                gain,
                "needs a task with the tilt control ([task] tilt_max_rad in --config)",
            ));
        }
        if !(gain.is_finite() && gain >= 0.0) {
            return Err(Error::invalid(
                "--tilt-gain",
                gain,
                "must be a finite number >= 0 (rad/s per unit imbalance)",
            ));
        }
        controller = Box::new(crate::control::TiltEvener::new(
            controller,
            gain,
            &config.task,
        ));
    }
    Ok(controller)
}

/// An evaluation: its episodes, its report, and the environment after them
/// (for a recording's scene).
pub struct Evaluation {
    /// The configuration evaluated (randomisation as requested).
    pub config: Config,
    /// The episodes, in seed order.
    pub results: Vec<EvaluatedEpisode>,
    /// The report of them.
    pub report: Report,
    /// The environment they ran in.
    pub env: Box<dyn Env>,
}

/// Evaluate `request` on `config`: build the environment and the
/// controller, run the episodes (each beside Eq. 1 on the same seed), and
/// report them.
pub fn eval(mut config: Config, request: &Request) -> Result<Evaluation> {
    // The bench suite whose task this is (before randomize changes it).
    let suite = crate::bench::suite_of(&config);
    if request.randomize {
        config.randomization.enabled = true;
    }
    request.refuse_inapplicable(&config)?;
    let mut env = request.env.build(&config, request.urdf.as_deref())?.boxed();
    let mut controller = build_controller(request, &config, suite, env.as_ref())?;
    // The clinical optimum applies to the nominal tissue (not to drawn patients).
    let clinical_j_opt = if config.task.clinical.is_some()
        && !config.randomization.enabled
        && request.clinical_optimum
    {
        Some(clinical_reference(&config)?.j_opt)
    } else {
        None
    };
    let results = evaluate(
        env.as_mut(),
        controller.as_mut(),
        request.seed,
        request.episodes,
        request.dp_gap,
        clinical_j_opt,
        config.tissue.area_m2,
        request.film,
    );
    let report = Report::new(request.controller, &results, env.as_ref());
    Ok(Evaluation {
        config,
        results,
        report,
        env,
    })
}

/// One evaluated episode beside the Eq. 1 law on the same environment.
#[derive(Debug, Clone)]
pub struct EvaluatedEpisode {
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

/// An episode's harm under the blade by region ([`crate::ischaemia::worst_region_harm`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RegionHarms {
    /// The worst region (the peak cell's pressure at every step).
    pub worst: crate::ischaemia::RegionHarm,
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
    use crate::ischaemia::worst_region_harm;
    use crate::pressure_map::{worst_cell, RatioTable, WorstCell};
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
        let arterial_mmhg =
            |t: f64| procedure.map_or(params.mean_arterial_mmhg, |p| p.mean_arterial_mmhg(t));
        // Without the tilt control `peak_of` is the step's pressure.
        let steps = r.steps.iter().map(|s| (s.t_s, s.x_m, peak_of(s)));
        let uniform = RatioTable::uniform(&cfg);
        let table = table.as_ref().unwrap_or(&uniform);
        let worst = worst_region_harm(
            |x_m, p_pa| table.peak_cell_pa(x_m, p_pa),
            &params,
            arterial_mmhg,
            threshold,
            steps,
        );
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
) -> Vec<EvaluatedEpisode> {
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
            EvaluatedEpisode {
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
    /// The ratio a report of `kind` on `task` gives.
    pub fn of(kind: ControllerKind, task: &crate::task::Task) -> Self {
        if task.clinical.and_then(|c| c.surgery).is_some() {
            Ratio::NotOnTask
        } else if kind == ControllerKind::Eq1 {
            Ratio::Itself
        } else {
            Ratio::Eq1
        }
    }

    /// `j / j_eq1`, or None where there is no ratio.
    pub fn value(self, j: f64, j_eq1: f64) -> Option<f64> {
        (self == Ratio::Eq1).then(|| j / j_eq1)
    }
}

/// The report of an evaluation: one episode's figures, or the aggregate of
/// many, with the controller's name and what `J_ratio` compares with. Its
/// JSON (`eval --json`) is this type serialised; SI units, pressures also
/// in mmHg; a figure that does not apply is null.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Report {
    /// The controller's name in `--controller`.
    pub controller: String,
    /// What `J_ratio` compares with, in words.
    #[serde(rename = "J_ratio_reference")]
    pub j_ratio_reference: &'static str,
    /// The figures.
    #[serde(flatten)]
    pub body: ReportBody,
}

/// One episode's figures or many episodes' aggregate.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(untagged)]
pub enum ReportBody {
    /// One episode.
    Episode(Box<EpisodeReport>),
    /// More than one.
    Aggregate(Box<AggregateReport>),
}

impl Report {
    /// The report of `results`, run with `controller` in `env`.
    pub fn new(controller: ControllerKind, results: &[EvaluatedEpisode], env: &dyn Env) -> Self {
        let ratio = Ratio::of(controller, env.task());
        let body = if let [one] = results {
            ReportBody::Episode(Box::new(EpisodeReport::new(one, env, ratio)))
        } else {
            ReportBody::Aggregate(Box::new(AggregateReport::new(results, env.task(), ratio)))
        };
        Report {
            controller: controller.name(),
            j_ratio_reference: ratio.reference(),
            body,
        }
    }
}

impl Ratio {
    /// What the ratio compares with, in words.
    pub fn reference(self) -> &'static str {
        match self {
            Ratio::Eq1 => "J / J_eq1: the seed's Eq. 1 law on the same seed",
            Ratio::Itself => {
                "none: the controller is Eq. 1, the reference itself (J_ratio is null)"
            }
            Ratio::NotOnTask => {
                "none: Eq. 1 is no yardstick of the surgery task (J_ratio is null); \
                 compare controllers with `neuroretract bench`"
            }
        }
    }
}

/// The contact map's figures of a report ([`crate::pressure_map`]).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MapFigures {
    /// The worst cell's pressure, Pa.
    #[serde(rename = "peak_cell_pressure_Pa")]
    pub peak_cell_pressure_pa: f64,
    /// The same, mmHg.
    #[serde(rename = "peak_cell_pressure_mmHg")]
    pub peak_cell_pressure_mmhg: f64,
    /// The blade's mean pressure when the worst cell was reached, Pa.
    #[serde(rename = "mean_pressure_Pa")]
    pub mean_pressure_pa: f64,
    /// The worst cell's pressure over the mean.
    pub map_peak_over_mean: f64,
    /// The map's cell side, m.
    pub map_cell_m: f64,
    /// The map's cells across and along the blade.
    pub map_cells: (usize, usize),
    /// What the shield certifies: `mean` or `peak_cell`.
    pub shield_certifies: &'static str,
}

impl MapFigures {
    fn new(worst: &crate::pressure_map::WorstCell, task: &crate::task::Task) -> Self {
        let cfg = map_config(task);
        MapFigures {
            peak_cell_pressure_pa: worst.peak_cell_pa,
            peak_cell_pressure_mmhg: crate::tissue::pa_to_mmhg(worst.peak_cell_pa),
            mean_pressure_pa: worst.mean_pa,
            map_peak_over_mean: worst.peak_over_mean,
            map_cell_m: cfg.cell_m,
            map_cells: cfg.cells(),
            shield_certifies: shield_certifies(task),
        }
    }
}

/// One episode's report.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EpisodeReport {
    /// The target, m.
    pub x_d: f64,
    /// The cost.
    #[serde(rename = "J")]
    pub j: f64,
    /// Eq. 1's cost on the same seed.
    #[serde(rename = "J_eq1")]
    pub j_eq1: f64,
    /// `J / J_eq1`, where it applies ([`Ratio`]).
    #[serde(rename = "J_ratio")]
    pub j_ratio: Option<f64>,
    /// The closed-form optimum's cost on the nominal tissue.
    #[serde(rename = "J_star")]
    pub j_star: f64,
    /// The DP optimum (`--dp-gap`) or the clinical reference optimum.
    #[serde(rename = "J_opt")]
    pub j_opt: Option<f64>,
    /// Where the blade ended, m.
    pub x_end: f64,
    /// The task's success.
    pub success: bool,
    /// Why the episode ended early, if it did.
    pub termination: Option<crate::task::Termination>,
    /// Largest force, N.
    #[serde(rename = "peak_force_N")]
    pub peak_force_n: f64,
    /// Largest mean contact pressure, Pa.
    #[serde(rename = "peak_pressure_Pa")]
    pub peak_pressure_pa: f64,
    /// The same, mmHg.
    #[serde(rename = "peak_pressure_mmHg")]
    pub peak_pressure_mmhg: f64,
    /// The contact map's figures.
    #[serde(flatten)]
    pub map: MapFigures,
    /// The sum of the rewards.
    pub episode_return: f64,
    /// Steps run.
    pub steps: usize,
    /// Non-finite actions replaced by a stop.
    pub nan_actions: usize,
    /// Steps the shield changed.
    pub shield_interventions: usize,
    /// Steps the shield retreated.
    pub shield_retreats: usize,
    /// Steps over the pressure limit.
    pub limit_breaches: u64,
    /// The environment faulted.
    pub faulted: bool,
    /// Wall time of the controller's episode, s.
    pub wall_s: f64,
    /// Clinical tasks: the harm of the worst region under the blade.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub worst_region: Option<EpisodeRegion>,
    /// Clinical tasks: the books.
    #[serde(flatten)]
    pub clinical: Option<EpisodeClinical>,
    /// The arm: its tracking.
    #[serde(flatten)]
    pub arm: Option<ArmFigures>,
}

/// One episode's worst region under the blade.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct EpisodeRegion {
    /// Its peak ischaemic load, min.
    pub peak_ischaemic_load: f64,
    /// Its infarct probability.
    pub infarct_probability: f64,
    /// Its longest stretch of low perfusion, s.
    pub longest_low_rpp_s: f64,
    /// Surgery: the human criterion on it, 0 or 1.
    pub infarct_criterion: Option<f64>,
    /// One cell is the peak at every depth.
    pub one_peak_cell: bool,
}

/// One clinical episode's books ([`crate::env::ClinicalOutcome`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct EpisodeClinical {
    /// Ischaemic dose, min.
    pub ischaemic_dose: f64,
    /// Peak ischaemic load, min.
    pub peak_ischaemic_load: f64,
    /// Infarct probability.
    pub infarct_probability: f64,
    /// The probability is at least one half.
    pub injury: bool,
    /// Time the exposure was short of the demand, s.
    pub lost_time_s: f64,
    /// Time the exposure was held, s.
    pub work_s: f64,
    /// Releases.
    pub releases: usize,
    /// Time the surgeon demanded the exposure, s.
    pub demand_s: f64,
    /// Longest stretch of low perfusion, s.
    pub longest_low_rpp_s: f64,
    /// Surgery: the human infarct criterion, 0 or 1.
    pub infarct_criterion: f64,
}

/// The arm's tracking of one episode ([`ArmEpisodeStats`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ArmFigures {
    /// RMS of measured minus commanded blade speed, mm/s.
    pub track_rms_mm_s: f64,
    /// Largest distance of the blade from the retraction line, mm.
    pub lateral_max_mm: f64,
    /// Largest orientation error, degrees.
    pub orientation_max_deg: f64,
    /// Relative error of the force sensor.
    pub force_sensor_err_rel: f64,
    /// Largest gap between the blade and the fold, mm.
    pub fold_gap_max_mm: f64,
}

impl EpisodeReport {
    fn new(e: &EvaluatedEpisode, env: &dyn Env, ratio: Ratio) -> Self {
        let r = &e.rollout;
        EpisodeReport {
            x_d: r.x_d_m,
            j: r.j,
            j_eq1: e.eq1.j,
            j_ratio: ratio.value(r.j, e.eq1.j),
            j_star: env.core().j_star(),
            j_opt: e.j_opt,
            x_end: r.x_end_m,
            success: r.success,
            termination: r.termination,
            peak_force_n: r.peak_force_n,
            peak_pressure_pa: r.peak_pressure_pa,
            peak_pressure_mmhg: crate::tissue::pa_to_mmhg(r.peak_pressure_pa),
            map: MapFigures::new(&e.worst_cell, env.task()),
            episode_return: r.episode_return,
            steps: r.steps.len(),
            nan_actions: r.nan_actions,
            shield_interventions: r.interventions,
            shield_retreats: r.shield_retreats,
            limit_breaches: r.limit_breaches,
            faulted: r.faulted,
            wall_s: e.wall_s,
            worst_region: e.region_harm.map(|h| EpisodeRegion {
                peak_ischaemic_load: h.worst.peak_load_min,
                infarct_probability: h.worst.infarct_probability,
                longest_low_rpp_s: h.worst.longest_low_rpp_s,
                infarct_criterion: h.worst_infarct_criterion,
                one_peak_cell: h.one_peak_cell,
            }),
            clinical: r.clinical.as_ref().map(|c| EpisodeClinical {
                ischaemic_dose: c.ischaemic_dose_min,
                peak_ischaemic_load: c.peak_load_min,
                infarct_probability: c.infarct_probability,
                injury: c.injury,
                lost_time_s: c.lost_time_s,
                work_s: c.work_s,
                releases: c.releases,
                demand_s: c.demand_s,
                longest_low_rpp_s: c.longest_low_rpp_s,
                infarct_criterion: c.infarct_criterion,
            }),
            arm: e.arm.map(|st| ArmFigures {
                track_rms_mm_s: st.track_rms_mm_s,
                lateral_max_mm: st.lateral_max_mm,
                orientation_max_deg: st.orientation_max_deg,
                force_sensor_err_rel: st.force_sensor_err_rel,
                fold_gap_max_mm: st.fold_gap_max_mm,
            }),
        }
    }
}

/// Many episodes' report.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AggregateReport {
    /// Episodes run.
    pub episodes: usize,
    /// Mean cost.
    #[serde(rename = "J_mean")]
    pub j_mean: f64,
    /// 5th percentile of the cost.
    #[serde(rename = "J_p05")]
    pub j_p05: f64,
    /// Median cost.
    #[serde(rename = "J_p50")]
    pub j_p50: f64,
    /// 95th percentile of the cost.
    #[serde(rename = "J_p95")]
    pub j_p95: f64,
    /// Fraction of successes.
    pub success_rate: f64,
    /// Eq. 1's fraction of successes on the same seeds.
    pub eq1_success_rate: f64,
    /// The median of `J / J_eq1`, where it applies.
    #[serde(rename = "J_ratio")]
    pub j_ratio: Option<f64>,
    /// Its 5th percentile.
    #[serde(rename = "J_ratio_p05")]
    pub j_ratio_p05: Option<f64>,
    /// Its median.
    #[serde(rename = "J_ratio_p50")]
    pub j_ratio_p50: Option<f64>,
    /// Its 95th percentile.
    #[serde(rename = "J_ratio_p95")]
    pub j_ratio_p95: Option<f64>,
    /// Its largest value.
    #[serde(rename = "J_ratio_max")]
    pub j_ratio_max: Option<f64>,
    /// Fraction of episodes cheaper than Eq. 1's.
    pub beats_eq1_fraction: f64,
    /// Median of `J / J_opt` over the episodes with an optimum.
    #[serde(rename = "J_over_J_opt_p50")]
    pub j_over_j_opt_p50: Option<f64>,
    /// Its 95th percentile.
    #[serde(rename = "J_over_J_opt_p95")]
    pub j_over_j_opt_p95: Option<f64>,
    /// Episodes with an optimum.
    pub dp_episodes: usize,
    /// Largest mean contact pressure, Pa.
    #[serde(rename = "peak_pressure_Pa")]
    pub peak_pressure_pa: f64,
    /// The same, mmHg.
    #[serde(rename = "peak_pressure_mmHg")]
    pub peak_pressure_mmhg: f64,
    /// The task's pressure limit, Pa.
    #[serde(rename = "pressure_limit_Pa")]
    pub pressure_limit_pa: f64,
    /// The contact map's figures of the worst episode.
    #[serde(flatten)]
    pub map: MapFigures,
    /// Episodes whose mean pressure passed the limit.
    pub over_pressure_limit_episodes: usize,
    /// Episodes whose worst cell passed the limit.
    pub peak_cell_over_limit_episodes: usize,
    /// Steps the shield changed, all episodes.
    pub shield_interventions: usize,
    /// Steps the shield retreated, all episodes.
    pub shield_retreats: usize,
    /// Steps over the limit, all episodes.
    pub limit_breaches: u64,
    /// Non-finite actions, all episodes.
    pub nan_actions: usize,
    /// Episodes whose environment faulted.
    pub faulted_episodes: usize,
    /// Wall time of the controller's episodes, s.
    pub wall_s: f64,
    /// Clinical tasks: the books.
    #[serde(flatten)]
    pub clinical: Option<AggregateClinical>,
}

/// Many clinical episodes' books.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AggregateClinical {
    /// 5th percentile of `J` over the best successful baseline's (Eq. 1,
    /// pressure PI, practice) on the same patient.
    #[serde(rename = "J_over_best_baseline_p05")]
    pub j_over_best_baseline_p05: Option<f64>,
    /// Its median.
    #[serde(rename = "J_over_best_baseline_p50")]
    pub j_over_best_baseline_p50: Option<f64>,
    /// Its 95th percentile.
    #[serde(rename = "J_over_best_baseline_p95")]
    pub j_over_best_baseline_p95: Option<f64>,
    /// Patients on which some baseline succeeds.
    pub baseline_episodes: usize,
    /// The worst region under the blade.
    pub worst_region: AggregateRegion,
    /// Patients whose fully relaxed pressure at the window's lower edge is
    /// within the limit.
    pub relaxed_openable_episodes: usize,
    /// The fraction of successes among them.
    pub success_rate_relaxed_openable: f64,
    /// Fraction of patients cheaper than the best baseline.
    pub beats_best_baseline_fraction: f64,
    /// Fraction of patients injured.
    pub injury_rate: f64,
    /// Mean lost time, s.
    pub lost_time_s_mean: f64,
    /// Surgery: the fraction meeting the human infarct criterion.
    pub infarct_criterion_rate: f64,
    /// Longest stretch of low perfusion, s.
    pub longest_low_rpp_s_max: f64,
    /// Mean releases.
    pub releases_mean: f64,
    /// Steps with a non-finite depth or pressure.
    pub nan_steps: usize,
}

/// Many episodes' worst regions.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct AggregateRegion {
    /// Mean infarct probability.
    pub infarct_probability_mean: f64,
    /// Fraction with a probability of at least one half.
    pub injury_rate: f64,
    /// Surgery: fraction meeting the human criterion.
    pub infarct_criterion_rate: f64,
    /// Longest stretch of low perfusion, s.
    pub longest_low_rpp_s_max: f64,
    /// Episodes with one peak cell at every depth.
    pub one_peak_cell_episodes: usize,
}

/// The value at quantile `p` of `sorted` (nearest rank), None when empty.
fn percentile(sorted: &[f64], p: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    Some(sorted[i])
}

impl AggregateReport {
    fn new(results: &[EvaluatedEpisode], task: &crate::task::Task, ratio: Ratio) -> Self {
        let pressure_limit_pa = task.pressure_limit_pa;
        let n = results.len() as f64;
        let sorted = |mut v: Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v
        };
        let ratios = sorted(
            results
                .iter()
                .filter_map(|e| ratio.value(e.rollout.j, e.eq1.j))
                .collect(),
        );
        let gaps = sorted(
            results
                .iter()
                .filter_map(|e| e.j_opt.map(|o| e.rollout.j / o))
                .collect(),
        );
        let js = sorted(results.iter().map(|e| e.rollout.j).collect());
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
        let count = |f: &dyn Fn(&EvaluatedEpisode) -> bool| results.iter().filter(|e| f(e)).count();
        let quantile = |v: &[f64], p: f64| percentile(v, p).unwrap_or(f64::NAN);
        AggregateReport {
            episodes: results.len(),
            j_mean: js.iter().sum::<f64>() / n,
            j_p05: quantile(&js, 0.05),
            j_p50: quantile(&js, 0.5),
            j_p95: quantile(&js, 0.95),
            success_rate: count(&|e| e.rollout.success) as f64 / n,
            eq1_success_rate: count(&|e| e.eq1.success) as f64 / n,
            j_ratio: percentile(&ratios, 0.5),
            j_ratio_p05: percentile(&ratios, 0.05),
            j_ratio_p50: percentile(&ratios, 0.5),
            j_ratio_p95: percentile(&ratios, 0.95),
            j_ratio_max: ratios.last().copied(),
            beats_eq1_fraction: count(&|e| e.rollout.j < e.eq1.j) as f64 / n,
            j_over_j_opt_p50: percentile(&gaps, 0.5),
            j_over_j_opt_p95: percentile(&gaps, 0.95),
            dp_episodes: gaps.len(),
            peak_pressure_pa: peak,
            peak_pressure_mmhg: crate::tissue::pa_to_mmhg(peak),
            pressure_limit_pa,
            map: MapFigures::new(&worst, task),
            over_pressure_limit_episodes: count(&|e| {
                e.rollout.peak_pressure_pa > pressure_limit_pa
            }),
            peak_cell_over_limit_episodes: count(&|e| {
                e.worst_cell.peak_cell_pa > pressure_limit_pa
            }),
            shield_interventions: results.iter().map(|e| e.rollout.interventions).sum(),
            shield_retreats: results.iter().map(|e| e.rollout.shield_retreats).sum(),
            limit_breaches: results.iter().map(|e| e.rollout.limit_breaches).sum(),
            nan_actions: results.iter().map(|e| e.rollout.nan_actions).sum(),
            faulted_episodes: count(&|e| e.rollout.faulted),
            wall_s: results.iter().map(|e| e.wall_s).sum(),
            clinical: AggregateClinical::new(results),
        }
    }
}

impl AggregateClinical {
    /// None when no episode is clinical.
    fn new(results: &[EvaluatedEpisode]) -> Option<Self> {
        let clinical: Vec<&crate::env::ClinicalOutcome> = results
            .iter()
            .filter_map(|e| e.rollout.clinical.as_ref())
            .collect();
        if clinical.is_empty() {
            return None;
        }
        let m = clinical.len() as f64;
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
        let harms: Vec<&RegionHarms> = results
            .iter()
            .filter_map(|e| e.region_harm.as_ref())
            .collect();
        let h = harms.len().max(1) as f64;
        let openable: Vec<&EvaluatedEpisode> = results
            .iter()
            .filter(|e| e.relaxed_openable == Some(true))
            .collect();
        Some(AggregateClinical {
            j_over_best_baseline_p05: percentile(&over_baseline, 0.05),
            j_over_best_baseline_p50: percentile(&over_baseline, 0.5),
            j_over_best_baseline_p95: percentile(&over_baseline, 0.95),
            baseline_episodes: over_baseline.len(),
            worst_region: AggregateRegion {
                infarct_probability_mean: harms
                    .iter()
                    .map(|r| r.worst.infarct_probability)
                    .sum::<f64>()
                    / h,
                injury_rate: harms
                    .iter()
                    .filter(|r| r.worst.infarct_probability >= 0.5)
                    .count() as f64
                    / h,
                infarct_criterion_rate: harms
                    .iter()
                    .filter_map(|r| r.worst_infarct_criterion)
                    .sum::<f64>()
                    / h,
                longest_low_rpp_s_max: harms
                    .iter()
                    .map(|r| r.worst.longest_low_rpp_s)
                    .fold(0.0, f64::max),
                one_peak_cell_episodes: harms.iter().filter(|r| r.one_peak_cell).count(),
            },
            relaxed_openable_episodes: openable.len(),
            success_rate_relaxed_openable: openable.iter().filter(|e| e.rollout.success).count()
                as f64
                / openable.len().max(1) as f64,
            beats_best_baseline_fraction: over_baseline.iter().filter(|r| **r < 1.0).count() as f64
                / m,
            injury_rate: clinical.iter().filter(|c| c.injury).count() as f64 / m,
            lost_time_s_mean: clinical.iter().map(|c| c.lost_time_s).sum::<f64>() / m,
            infarct_criterion_rate: clinical.iter().map(|c| c.infarct_criterion).sum::<f64>() / m,
            longest_low_rpp_s_max: clinical
                .iter()
                .map(|c| c.longest_low_rpp_s)
                .fold(0.0, f64::max),
            releases_mean: clinical.iter().map(|c| c.releases as f64).sum::<f64>() / m,
            nan_steps: results
                .iter()
                .flat_map(|e| &e.rollout.steps)
                .filter(|s| !(s.x_m.is_finite() && s.pressure_pa.is_finite()))
                .count(),
        })
    }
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
