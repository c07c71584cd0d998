//! The yardsticks by name, their tuned parameters and the tuning; the learned and untrained policies.

use super::*;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::agent::{Ddpg, Policy};
use crate::control::{ClinicalGeometry, ConstantAction, ConstantSpeed, Eq1};
use crate::env::Env;
use crate::env::EnvKind;
use crate::error::{Error, Result};
use crate::surgery::rules::{tune_hold, tune_mpc, ConstantPosition, Mpc, ReactiveRule, RuleParams};
use crate::surgery::{OperatingRoom, SurgeryController};

/// A named controller a suite is scored against.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Yardstick {
    /// The seed's Eq. 1 law (the seed's and clinical tasks).
    Eq1,
    /// The best constant blade speed, tuned on the training patients.
    Constant,
    /// The best constant action of the task's action space (what a policy
    /// that outputs one number does), tuned on the training patients over
    /// the actions `k / 32`: a fraction of the admissible speed on the
    /// seed's tasks, a hold position on the clinical and surgery tasks.
    ConstantAction,
    /// An untrained agent: the suite's preset's networks at their initial
    /// weights (training seed 0).
    Untrained,
    /// Clinical: PI regulation of the contact pressure, then hold.
    Pressure,
    /// Clinical: accepted practice, slow opening and a release every 5 min.
    Practice,
    /// Surgery: the best constant hold position, tuned on the training
    /// patients (the best constant action).
    Hold,
    /// Surgery: the 20 mmHg rule of practice (release when the retraction
    /// pressure passes 20 mmHg).
    #[value(name = "rule-20mmhg")]
    #[serde(rename = "rule-20mmhg")]
    Rule20Mmhg,
    /// Surgery: the reactive rule with its six freedoms tuned on the
    /// training patients.
    PopulationRule,
    /// Surgery: the model-predictive estimator (stiffness from the force),
    /// its hold offset and perfusion margin tuned on the training patients.
    Mpc,
    /// Surgery: the model-predictive estimator of two parameters, the
    /// fold's rest offset and the stiffness scale together
    /// (`surgery::rules::Mpc2`), tuned as `mpc` is (`surgery-v2`).
    Mpc2,
    /// Surgery: the release planner with a belief over the hidden
    /// tolerance (`surgery::belief::BeliefPlanner`): the tuned hold, and a
    /// release when the posterior probability of an infarct within its
    /// look-ahead passes its threshold, both tuned on the training patients
    /// (`surgery-v2`).
    BeliefPlanner,
    /// Surgery: the oracle, which knows the patient, the demand and the
    /// blood pressure in advance: the best open-loop schedule of hold
    /// positions its cross-entropy search (4 restarts of 30 generations of
    /// 30) finds on each patient, warm-started from the hold, the MPC and
    /// the population rule. A per-patient search, so scored on the first 50
    /// held-out patients only.
    Oracle,
}

impl Yardstick {
    /// The name on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Yardstick::Eq1 => "eq1",
            Yardstick::Constant => "constant",
            Yardstick::ConstantAction => "constant-action",
            Yardstick::Untrained => "untrained",
            Yardstick::Pressure => "pressure",
            Yardstick::Practice => "practice",
            Yardstick::Hold => "hold",
            Yardstick::Rule20Mmhg => "rule-20mmhg",
            Yardstick::PopulationRule => "population-rule",
            Yardstick::Mpc => "mpc",
            Yardstick::Mpc2 => "mpc2",
            Yardstick::BeliefPlanner => "belief-planner",
            Yardstick::Oracle => "oracle",
        }
    }
}

/// The yardsticks' tuned parameters of one suite.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TunedParams {
    /// The best constant speed, m/s (the seed's and clinical tasks).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub constant_speed_m_s: Option<f64>,
    /// The best constant normalised action, in `[0, 1]` (every suite).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub constant_action: Option<f64>,
    /// The best constant hold position, m (surgery).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hold_m: Option<f64>,
    /// The population rule's freedoms (surgery).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub population_rule: Option<RuleParams>,
    /// The MPC's hold offset, m, and perfusion margin, mmHg (surgery).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mpc_hold_offset_m: Option<f64>,
    /// See [`TunedParams::mpc_hold_offset_m`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mpc_rpp_margin_mmhg: Option<f64>,
    /// The two-parameter MPC's hold offset, m, and perfusion margin, mmHg
    /// (`surgery-v2`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mpc2_hold_offset_m: Option<f64>,
    /// See [`TunedParams::mpc2_hold_offset_m`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mpc2_rpp_margin_mmhg: Option<f64>,
    /// The belief planner's risk threshold and look-ahead (`surgery-v2`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub belief_planner: Option<crate::surgery::belief::BeliefParams>,
}

/// The controller of yardstick `y` on `env` (a `suite` environment) with
/// the tuned `params`; an error names a yardstick the suite does not have
/// or a parameter the file lacks.
pub fn yardstick(
    suite: Suite,
    y: Yardstick,
    params: &TunedParams,
    env: &dyn Env,
) -> Result<Driven> {
    if !(suite.yardsticks().contains(&y) || (y == Yardstick::Oracle && suite.has_oracle())) {
        return Err(Error::invalid(
            "--controller",
            y.name(),
            format!(
                "not a yardstick of the `{}` suite (its yardsticks: {})",
                suite.name(),
                suite.yardstick_names().join(", ")
            ),
        ));
    }
    let task = env.task().clone();
    let missing = |what: &str| {
        Error::invalid(
            "--controller",
            y.name(),
            format!(
                "the yardsticks file has no `{what}`: run `neuroretract bench tune {}`",
                suite.name()
            ),
        )
    };
    let area_m2 = suite.config().tissue.area_m2;
    let room = |c: Box<dyn SurgeryController>| Driven::Env(Box::new(OperatingRoom::new(c, env)));
    // The MPC with its tuned hold offset and perfusion margin.
    let mpc = || -> Result<Mpc> {
        Ok(Mpc::new(
            env.core().nominal_tissue().clone(),
            params
                .mpc_hold_offset_m
                .ok_or_else(|| missing("mpc_hold_offset_m"))?,
            params
                .mpc_rpp_margin_mmhg
                .ok_or_else(|| missing("mpc_rpp_margin_mmhg"))?,
        ))
    };
    Ok(match y {
        Yardstick::Eq1 => Driven::Env(Box::new(Eq1::for_task(&task))),
        Yardstick::Constant => Driven::Env(Box::new(ConstantSpeed {
            speed_m_s: params
                .constant_speed_m_s
                .ok_or_else(|| missing("constant_speed_m_s"))?,
            ts_s: task.ts_s,
        })),
        Yardstick::ConstantAction => Driven::Env(Box::new(ConstantAction {
            action: params
                .constant_action
                .ok_or_else(|| missing("constant_action"))?,
            task,
        })),
        Yardstick::Untrained => Driven::Env(Box::new(untrained_policy(suite, env)?)),
        Yardstick::Pressure | Yardstick::Practice => {
            let g = ClinicalGeometry::of(&task, area_m2).ok_or_else(|| missing("clinical task"))?;
            let horizon_s = task.horizon_steps as f64 * task.ts_s;
            if y == Yardstick::Pressure {
                Driven::Env(Box::new(crate::control::PressureRegulator::tuned(g)))
            } else {
                Driven::Env(Box::new(crate::control::Schedule::practice_tuned(
                    g, horizon_s,
                )))
            }
        }
        Yardstick::Hold => room(Box::new(ConstantPosition(
            params.hold_m.ok_or_else(|| missing("hold_m"))?,
        ))),
        Yardstick::Rule20Mmhg => room(Box::new(ReactiveRule::new(RuleParams::rule_20_mmhg()))),
        Yardstick::PopulationRule => room(Box::new(ReactiveRule::new(
            params
                .population_rule
                .ok_or_else(|| missing("population_rule"))?,
        ))),
        Yardstick::Mpc => room(Box::new(mpc()?)),
        Yardstick::Mpc2 => room(Box::new(crate::surgery::rules::Mpc2::new(
            env.core().nominal_tissue().clone(),
            params
                .mpc2_hold_offset_m
                .ok_or_else(|| missing("mpc2_hold_offset_m"))?,
            params
                .mpc2_rpp_margin_mmhg
                .ok_or_else(|| missing("mpc2_rpp_margin_mmhg"))?,
        ))),
        Yardstick::BeliefPlanner => {
            let spec = task
                .clinical
                .and_then(|c| c.surgery)
                .ok_or_else(|| missing("surgery task"))?;
            room(Box::new(crate::surgery::belief::BeliefPlanner::new(
                &spec,
                env.core().nominal_tissue().area_m2,
                params.hold_m.ok_or_else(|| missing("hold_m"))?,
                params
                    .belief_planner
                    .ok_or_else(|| missing("belief_planner"))?,
            )?))
        }
        Yardstick::Oracle => {
            let hold = params.hold_m.ok_or_else(|| missing("hold_m"))?;
            let rule = params
                .population_rule
                .ok_or_else(|| missing("population_rule"))?;
            Driven::Oracle(vec![
                Box::new(ConstantPosition(hold)),
                Box::new(mpc()?),
                Box::new(ReactiveRule::new(rule)),
            ])
        }
    })
}

/// The suite's preset's networks at their initial weights (seed 0): what
/// a learner starts from.
pub fn untrained_policy(suite: Suite, env: &dyn Env) -> Result<Policy> {
    use rand::SeedableRng;
    let train = crate::train::TrainConfig::preset(suite.preset());
    let act_dim = env.task().action_dim();
    let obs_dim = train.agent.history.input_dim_with(env.obs_dim(), act_dim);
    let agent = Ddpg::with_actions(
        obs_dim,
        act_dim,
        train.agent.clone(),
        &mut rand_chacha::ChaCha8Rng::seed_from_u64(0),
    );
    Policy::with_history(agent.actor, env.task(), train.agent.history)
}

/// A trained agent's policy from its run folder (or `.safetensors` file),
/// checked against the suite's observation.
pub fn agent_policy(path: &Path, env: &dyn Env) -> Result<Policy> {
    let file = if path.is_dir() {
        path.join("agent.safetensors")
    } else {
        path.to_path_buf()
    };
    let actor = crate::agent::checkpoint::load_actor(&file)?;
    let history = crate::agent::checkpoint::load_history(&file)?;
    let inputs = history.input_dim_with(env.obs_dim(), actor.act_dim());
    if actor.obs_dim() != inputs || actor.act_dim() != env.task().action_dim() {
        return Err(Error::invalid(
            format!("{}: actor", file.display()),
            format!("{} inputs, {} actions", actor.obs_dim(), actor.act_dim()),
            format!(
                "the suite's task gives {inputs} inputs and takes {} actions (was the agent \
                 trained on another task?)",
                env.task().action_dim()
            ),
        ));
    }
    Policy::with_history(actor, env.task(), history)
}

/// Tune `suite`'s yardsticks on its training patients (in the kinematic
/// model): the constant speed over a grid (seed's and clinical tasks), the
/// hold position, the population rule and the MPC's two freedoms (surgery),
/// each by the search the surgery study documented.
pub fn tune(suite: Suite) -> Result<TunedParams> {
    let config = suite.config();
    config.validate()?;
    let train = suite.training();
    let mut p = TunedParams {
        constant_action: Some(tune_constant_action(suite, &train)?),
        ..TunedParams::default()
    };
    match suite.family() {
        Family::Seed | Family::Clinical => {
            // 40 speeds, geometric from v_max / 100 to v_max.
            let v_max = config.task.v_max_m_s;
            let speeds: Vec<f64> = (0..40)
                .map(|k| v_max * 100f64.powf(k as f64 / 39.0) / 100.0)
                .collect();
            let mut best = (f64::INFINITY, v_max);
            for &v in &speeds {
                let make = move |e: &dyn Env| -> Result<Driven> {
                    Ok(Driven::Env(Box::new(ConstantSpeed {
                        speed_m_s: v,
                        ts_s: e.task().ts_s,
                    })))
                };
                let s = score(suite, EnvKind::Kinematic, &train, &make)?;
                let mean = s.iter().map(|s| s.j).sum::<f64>() / s.len() as f64;
                if mean < best.0 {
                    best = (mean, v);
                }
            }
            p.constant_speed_m_s = Some(best.1);
        }
        Family::Surgery => {
            let spec = config
                .task
                .clinical
                .and_then(|c| c.surgery)
                .expect("a surgery suite has a surgery spec");
            let w = suite.harm_weight_s().unwrap_or(0.0);
            p.hold_m = Some(tune_hold(&spec, &train, w).0);
            let mut env = crate::surgery::kinematic_env(&spec)?;
            let pop = crate::surgery::rules::tune(
                &mut env,
                &train,
                w,
                crate::surgery::rules::Search {
                    restarts: 3,
                    samples: 40,
                    refine: 4,
                    seed: 7,
                },
            );
            p.population_rule = Some(pop.params);
            let nominal = env.core().nominal_tissue().clone();
            let ((off, margin), _) = tune_mpc(&spec, &nominal, &train, w);
            p.mpc_hold_offset_m = Some(off);
            p.mpc_rpp_margin_mmhg = Some(margin);
            if suite.yardsticks().contains(&Yardstick::Mpc2) {
                let ((off, margin), _) =
                    crate::surgery::rules::tune_mpc2(&spec, &nominal, &train, w);
                p.mpc2_hold_offset_m = Some(off);
                p.mpc2_rpp_margin_mmhg = Some(margin);
            }
            if suite.yardsticks().contains(&Yardstick::BeliefPlanner) {
                let hold = p.hold_m.expect("tuned above");
                let grid =
                    crate::surgery::belief::tune_grid(&spec, nominal.area_m2, hold, &train, w)?;
                eprintln!("belief-planner grid on {} training patients:", train.len());
                eprintln!("| risk_threshold | lookahead_s | J mean (s) |");
                for (bp, j) in &grid {
                    eprintln!("| {} | {} | {j:.3} |", bp.risk_threshold, bp.lookahead_s);
                }
                p.belief_planner = Some(crate::surgery::belief::best_of(&grid));
            }
        }
    }
    Ok(p)
}

/// The actions the best constant action is chosen from: `k / 32`, `k` in
/// `0..=32` (each exactly `(u + 1) / 2` of a float `u` in `[-1, 1]`, the
/// Python environments' action).
pub fn constant_action_grid() -> Vec<f64> {
    (0..=32).map(|k| f64::from(k) / 32.0).collect()
}

/// The best constant action of `suite` on the training patients `seeds`:
/// the grid's action of least mean `J` (the first of equals). On the seed's
/// tasks, whose `J` does not count a target never reached (not moving at
/// all costs less than any opening), only the actions that succeed on the
/// most training patients compete.
pub fn tune_constant_action(suite: Suite, seeds: &[u64]) -> Result<f64> {
    let successes_count = suite.family() == Family::Seed;
    // (failures, mean J, action): the least wins.
    let mut best = (usize::MAX, f64::INFINITY, 0.0);
    for a in constant_action_grid() {
        let make = move |e: &dyn Env| -> Result<Driven> {
            Ok(Driven::Env(Box::new(ConstantAction {
                action: a,
                task: e.task().clone(),
            })))
        };
        let s = score(suite, EnvKind::Kinematic, seeds, &make)?;
        let mean = s.iter().map(|s| s.j).sum::<f64>() / s.len() as f64;
        let failures = if successes_count {
            s.iter().filter(|s| !s.success).count()
        } else {
            0
        };
        if (failures, mean) < (best.0, best.1) {
            best = (failures, mean, a);
        }
    }
    Ok(best.2)
}
