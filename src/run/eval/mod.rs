//! Evaluation: episodes of a controller on a task, each beside the seed's
//! Eq. 1 law on the same seed, and a typed report of them. `neuroretract
//! eval` is a thin adapter over [`eval`] (its arguments in, the report
//! printed, the episodes recorded).

use std::path::PathBuf;

use crate::config::Config;
use crate::control::{
    ClinicalGeometry, ConstantSpeed, Controller, Eq1, PressureRegulator, Schedule,
};
use crate::env::Env;
use crate::env::EnvKind;
use crate::error::{Error, Result};

mod episodes;
mod report;

pub use episodes::{evaluate, EvaluatedEpisode, RegionHarms, FILMED_EPISODES, MAX_EPISODES};

pub use report::{
    AggregateClinical, AggregateRegion, AggregateReport, ArmFigures, EpisodeClinical,
    EpisodeRegion, EpisodeReport, MapFigures, Ratio, Report, ReportBody,
};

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
    /// Surgery yardstick (`surgery-v2`): the release planner with a belief
    /// over the hidden tolerance.
    BeliefPlanner,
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
            ControllerKind::BeliefPlanner => Y::BeliefPlanner,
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
        if config.task.tilt_max_rad().is_none() {
            return Err(Error::invalid(
                "--tilt-gain",
                gain,
                "needs a task with the tilt control ([task.tilt] max_rad in --config)",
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
