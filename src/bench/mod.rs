//! `neuroretract bench`: score a controller on a suite's held-out patients
//! beside every yardstick of the suite, on the same patients.
//!
//! A [`Suite`] names a task, its training patients (episode seeds
//! `0..TRAINING_PATIENTS`, on which the yardsticks are tuned) and its
//! held-out patients (seeds from [`HELD_OUT_FIRST_SEED`], on which every
//! controller is scored). A [`Yardstick`] is a named controller of the
//! suite's family, its free parameters tuned once on the training patients
//! by [`tune`] and kept, with their per-patient scores, in a file
//! ([`Yardsticks`], `bench/SUITE.json` in the repository): scoring one
//! controller does not rerun them.
//!
//! A controller of the environment's observation (Eq. 1, the constant
//! laws, a learned policy, a policy in Python) runs on [`PatientEpisode`],
//! which keeps the same books as [`crate::control::rollout`] and scores
//! surgery as [`crate::surgery::run`] does; the surgery yardsticks, which
//! read what the operating room shows, run on [`crate::surgery::run`].
//! Patients are spread over the machine's available parallelism, one
//! environment per thread; the scores do not depend on the thread count.

pub mod scorecard;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::agent::{Ddpg, Policy};
use crate::config::Config;
use crate::control::{
    ClinicalGeometry, ConstantAction, ConstantSpeed, Controller, EpisodeTally, Eq1,
};
use crate::env::EnvKind;
use crate::env::{Env, Obs};
use crate::error::{Error, Result};
use crate::surgery::rules::{tune_hold, tune_mpc, ConstantPosition, Mpc, ReactiveRule, RuleParams};
use crate::surgery::{OperatingRoom, SurgeryController, SurgerySpec};
use crate::task::Preset;

pub use scorecard::{ControllerScore, Scorecard, Stat, Wins};

/// The first held-out patient's episode seed: every suite scores on seeds
/// `HELD_OUT_FIRST_SEED..HELD_OUT_FIRST_SEED + n`, apart from the training
/// seeds and from the seeds training runs draw.
pub const HELD_OUT_FIRST_SEED: u64 = 1_000_000;

/// The training patients, episode seeds `0..TRAINING_PATIENTS`, on which the
/// yardsticks are tuned (every suite but `surgery-v2`).
pub const TRAINING_PATIENTS: u64 = 100;

/// `surgery-v2`'s training patients: its hidden tolerance (a sensitivity
/// spread 7.5) makes an infarct a rare event of the few most sensitive
/// patients, which 100 training patients may not hold at all. Tuned on
/// 100, the population rule had no infarct there and 3.4% on the held-out
/// patients; tuned by the same search on 400, 0.2%, as the hold
/// (`cargo run --release -p experiments -- surgery_v2_tuning --retune 400`).
pub const SURGERY_V2_TRAINING_PATIENTS: u64 = 400;

/// The held-out patients the oracle is solved for by `bench tune` (a
/// per-patient search of [`ORACLE_SEARCH`]: minutes per hundred patients).
pub const ORACLE_PATIENTS: usize = 50;

/// The oracle's search: (restarts, generations, population) of its
/// cross-entropy method, as the surgery study ran it.
pub const ORACLE_SEARCH: (usize, usize, usize) = (4, 30, 30);

/// The most patients one bench run scores.
pub const MAX_PATIENTS: usize = 100_000;

/// A benchmark suite: a task and its patients.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Suite {
    /// The seed's task: open the fold 10 mm (the `variational` preset).
    Seed,
    /// Targets drawn from 5-15 mm (the `goal` preset).
    Goal,
    /// As `goal`, with a tissue and sensor noise drawn per patient.
    Robust,
    /// The clinical task: a 15-min hold with releases and ischaemia.
    Clinical,
    /// As `clinical`, the patient's tissue and blood pressure drawn.
    ClinicalRobust,
    /// The surgery benchmark: a 60-min procedure (the `surgery` preset).
    Surgery,
    /// The surgery benchmark's deep variant: exposures of 8-14 mm under a
    /// 60 mmHg ceiling (`SurgerySpec::deep_phases`).
    SurgeryDeep,
    /// The surgery benchmark with the literature's hidden state
    /// (`SurgerySpec::literature`): procedures of 14-290 min, a hidden
    /// ischaemic tolerance with a slow flow monitor, the fold's drift and a
    /// drifting force sensor; harm reported under every model of
    /// `ischaemia::models`.
    SurgeryV2,
}

/// Which episode loop and yardsticks a suite has.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Family {
    /// The seed's tasks: reach a target displacement.
    Seed,
    /// The clinical hold.
    Clinical,
    /// The surgery procedure.
    Surgery,
}

impl Suite {
    /// Every suite.
    pub const ALL: [Suite; 8] = [
        Suite::Seed,
        Suite::Goal,
        Suite::Robust,
        Suite::Clinical,
        Suite::ClinicalRobust,
        Suite::Surgery,
        Suite::SurgeryDeep,
        Suite::SurgeryV2,
    ];

    /// The suite's name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Suite::Seed => "seed",
            Suite::Goal => "goal",
            Suite::Robust => "robust",
            Suite::Clinical => "clinical",
            Suite::ClinicalRobust => "clinical-robust",
            Suite::Surgery => "surgery",
            Suite::SurgeryDeep => "surgery-deep",
            Suite::SurgeryV2 => "surgery-v2",
        }
    }

    /// The suite's task, tissue and randomisation.
    pub fn config(self) -> Config {
        match self {
            Suite::Seed => Config::preset(Preset::Variational),
            Suite::Goal => Config::preset(Preset::Goal),
            Suite::Robust => Config::preset(Preset::Robust),
            Suite::Clinical => Config::preset(Preset::Clinical),
            Suite::ClinicalRobust => Config::preset(Preset::ClinicalRobust),
            Suite::Surgery => Config::preset(Preset::Surgery),
            Suite::SurgeryDeep => crate::surgery::config(&SurgerySpec::deep_phases()),
            Suite::SurgeryV2 => crate::surgery::config(&SurgerySpec::literature()),
        }
    }

    /// The preset the suite's agents train on.
    pub fn preset(self) -> Preset {
        self.config().preset
    }

    /// The suite's family.
    pub fn family(self) -> Family {
        match self {
            Suite::Seed | Suite::Goal | Suite::Robust => Family::Seed,
            Suite::Clinical | Suite::ClinicalRobust => Family::Clinical,
            Suite::Surgery | Suite::SurgeryDeep | Suite::SurgeryV2 => Family::Surgery,
        }
    }

    /// The suite's yardsticks, in the scorecard's order.
    pub fn yardsticks(self) -> &'static [Yardstick] {
        use Yardstick::*;
        if self == Suite::SurgeryV2 {
            return &[
                Hold,
                ConstantAction,
                Rule20Mmhg,
                PopulationRule,
                Mpc,
                Mpc2,
                Untrained,
            ];
        }
        match self.family() {
            Family::Seed => &[Eq1, Constant, ConstantAction, Untrained],
            Family::Clinical => &[Eq1, Constant, ConstantAction, Pressure, Practice, Untrained],
            Family::Surgery => &[
                Hold,
                ConstantAction,
                Rule20Mmhg,
                PopulationRule,
                Mpc,
                Untrained,
            ],
        }
    }

    /// The suite has an oracle (the surgery suites: a per-patient search
    /// of the procedure, which is deterministic in its seed).
    pub fn has_oracle(self) -> bool {
        self.family() == Family::Surgery
    }

    /// Every yardstick `--controller` accepts on the suite: its
    /// scorecard's, then the oracle where it has one.
    pub fn yardstick_names(self) -> Vec<&'static str> {
        let mut v: Vec<&'static str> = self.yardsticks().iter().map(|y| y.name()).collect();
        if self.has_oracle() {
            v.push(Yardstick::Oracle.name());
        }
        v
    }

    /// The patients scored by default: 1000 in the kinematic model, 20
    /// through the arm (each arm episode is a physics simulation).
    pub fn default_patients(self, env: EnvKind) -> usize {
        match env {
            EnvKind::Kinematic => 1000,
            EnvKind::Arm => 20,
        }
    }

    /// The held-out patients' episode seeds, `n` of them.
    pub fn held_out(self, n: usize) -> Vec<u64> {
        (HELD_OUT_FIRST_SEED..HELD_OUT_FIRST_SEED + n as u64).collect()
    }

    /// The training patients' episode seeds.
    pub fn training(self) -> Vec<u64> {
        (0..self.training_patients()).collect()
    }

    /// How many training patients the suite's yardsticks are tuned on
    /// (episode seeds `0..n`): [`TRAINING_PATIENTS`], or
    /// [`SURGERY_V2_TRAINING_PATIENTS`] on `surgery-v2`.
    pub fn training_patients(self) -> u64 {
        match self {
            Suite::SurgeryV2 => SURGERY_V2_TRAINING_PATIENTS,
            _ => TRAINING_PATIENTS,
        }
    }

    /// The lost time a certain infarct costs in the suite's score, s (the
    /// clinical and surgery tasks).
    pub fn harm_weight_s(self) -> Option<f64> {
        self.config().task.clinical.map(|c| c.harm_weight_s)
    }
}

/// The suite whose task, tissue and randomisation `config` is, if any
/// (the preset or file unchanged).
pub fn suite_of(config: &Config) -> Option<Suite> {
    Suite::ALL.into_iter().find(|s| s.config() == *config)
}

impl std::str::FromStr for Suite {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Suite::ALL
            .into_iter()
            .find(|x| x.name() == s)
            .ok_or_else(|| {
                Error::invalid(
                    "SUITE",
                    s,
                    format!(
                        "unknown suite (expected one of: {})",
                        Suite::ALL.map(Suite::name).join(", ")
                    ),
                )
            })
    }
}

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
}

/// One patient's result.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PatientScore {
    /// The episode seed (the patient).
    pub seed: u64,
    /// The suite's cost `J`: the seed's Eq. 3 cost for the seed's tasks,
    /// lost working time plus the weighted harm for the clinical and
    /// surgery tasks, s.
    pub j: f64,
    /// The episode succeeded: the target reached without a fault (seed's
    /// tasks), the hold completed (clinical), no infarct by the criterion
    /// and no non-finite reading (surgery).
    pub success: bool,
    /// Working time lost, s (clinical and surgery).
    pub lost_s: Option<f64>,
    /// Infarct probability by the human criterion (surgery).
    pub infarct_criterion: Option<f64>,
    /// Infarct probability by the dose model (clinical and surgery).
    pub infarct_dose_model: Option<f64>,
    /// Steps whose true pressure passed the limit.
    pub breaches: u64,
    /// Peak true pressure, Pa.
    pub peak_pressure_pa: f64,
    /// The infarct probability of each harm model of
    /// [`crate::ischaemia::models::HarmModel::ALL`] (`surgery-v2`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub harm_models: Option<[f64; 3]>,
}

/// A suite's yardsticks as shipped: their tuned parameters, with the
/// command and commit that produced them, and their scores on the
/// default held-out patients.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Yardsticks {
    /// The suite.
    pub suite: Suite,
    /// The command that produced this file.
    pub command: String,
    /// The commit it was produced at (`git describe`; "unknown" outside a
    /// checkout).
    pub commit: String,
    /// The training patients the parameters were tuned on (seeds `0..n`).
    pub training_patients: u64,
    /// The tuned parameters.
    pub params: TunedParams,
    /// The environment the scores were taken in.
    pub env: EnvKind,
    /// Each yardstick's per-patient scores on the held-out patients from
    /// [`HELD_OUT_FIRST_SEED`], in the suite's order.
    pub scores: Vec<ScoreColumns>,
    /// The oracle's per-patient scores on the first held-out patients
    /// (surgery suites; [`ORACLE_PATIENTS`] by default).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub oracle: Option<ScoreColumns>,
}

/// One yardstick's per-patient scores, a column per field (the file stays
/// small): patient `k` is episode seed `first_seed + k`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScoreColumns {
    /// The yardstick.
    pub yardstick: Yardstick,
    /// The first patient's seed.
    pub first_seed: u64,
    /// [`PatientScore::j`] of each patient.
    pub j: Vec<f64>,
    /// [`PatientScore::success`].
    pub success: Vec<bool>,
    /// [`PatientScore::lost_s`], where the suite has it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lost_s: Option<Vec<f64>>,
    /// [`PatientScore::infarct_criterion`], where the suite has it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub infarct_criterion: Option<Vec<f64>>,
    /// [`PatientScore::infarct_dose_model`], where the suite has it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub infarct_dose_model: Option<Vec<f64>>,
    /// [`PatientScore::breaches`].
    pub breaches: Vec<u64>,
    /// [`PatientScore::peak_pressure_pa`].
    pub peak_pressure_pa: Vec<f64>,
    /// [`PatientScore::harm_models`], one column per model of
    /// [`crate::ischaemia::models::HarmModel::ALL`], where the suite has it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub harm_models: Option<[Vec<f64>; 3]>,
}

impl ScoreColumns {
    /// The columns of `scores` (consecutive seeds from the first).
    pub fn of(yardstick: Yardstick, scores: &[PatientScore]) -> Self {
        let opt = |f: &dyn Fn(&PatientScore) -> Option<f64>| -> Option<Vec<f64>> {
            scores.iter().map(f).collect()
        };
        Self {
            yardstick,
            first_seed: scores.first().map_or(HELD_OUT_FIRST_SEED, |s| s.seed),
            j: scores.iter().map(|s| s.j).collect(),
            success: scores.iter().map(|s| s.success).collect(),
            lost_s: opt(&|s| s.lost_s),
            infarct_criterion: opt(&|s| s.infarct_criterion),
            infarct_dose_model: opt(&|s| s.infarct_dose_model),
            breaches: scores.iter().map(|s| s.breaches).collect(),
            peak_pressure_pa: scores.iter().map(|s| s.peak_pressure_pa).collect(),
            harm_models: (0..3)
                .map(|m| scores.iter().map(|s| s.harm_models.map(|h| h[m])).collect())
                .collect::<Option<Vec<Vec<f64>>>>()
                .and_then(|v| <[Vec<f64>; 3]>::try_from(v).ok()),
        }
    }

    /// The per-patient scores, or an error naming the column whose length
    /// differs from `j`'s.
    pub fn patients(&self, path: &Path) -> Result<Vec<PatientScore>> {
        let n = self.j.len();
        if self.first_seed.checked_add(n as u64).is_none() {
            return Err(Error::config(
                path.display().to_string(),
                format!(
                    "yardstick `{}`: first_seed {} + {n} patients passes the last seed",
                    self.yardstick.name(),
                    self.first_seed
                ),
            ));
        }
        let lens = [
            ("success", Some(self.success.len())),
            ("lost_s", self.lost_s.as_ref().map(Vec::len)),
            (
                "infarct_criterion",
                self.infarct_criterion.as_ref().map(Vec::len),
            ),
            (
                "infarct_dose_model",
                self.infarct_dose_model.as_ref().map(Vec::len),
            ),
            ("breaches", Some(self.breaches.len())),
            ("peak_pressure_pa", Some(self.peak_pressure_pa.len())),
            (
                "harm_models[0]",
                self.harm_models.as_ref().map(|h| h[0].len()),
            ),
            (
                "harm_models[1]",
                self.harm_models.as_ref().map(|h| h[1].len()),
            ),
            (
                "harm_models[2]",
                self.harm_models.as_ref().map(|h| h[2].len()),
            ),
        ];
        if let Some((name, Some(len))) = lens.iter().find(|(_, l)| l.is_some_and(|l| l != n)) {
            return Err(Error::config(
                path.display().to_string(),
                format!(
                    "yardstick `{}`: column `{name}` has {len} patients, `j` has {n}",
                    self.yardstick.name()
                ),
            ));
        }
        Ok((0..n)
            .map(|k| PatientScore {
                seed: self.first_seed + k as u64,
                j: self.j[k],
                success: self.success[k],
                lost_s: self.lost_s.as_ref().map(|v| v[k]),
                infarct_criterion: self.infarct_criterion.as_ref().map(|v| v[k]),
                infarct_dose_model: self.infarct_dose_model.as_ref().map(|v| v[k]),
                breaches: self.breaches[k],
                peak_pressure_pa: self.peak_pressure_pa[k],
                harm_models: self
                    .harm_models
                    .as_ref()
                    .map(|h| [h[0][k], h[1][k], h[2][k]]),
            })
            .collect())
    }
}

/// Where a suite's yardsticks file lives in the repository.
pub fn yardsticks_path(suite: Suite, env: EnvKind) -> PathBuf {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("bench");
    match env {
        EnvKind::Kinematic => dir.join(format!("{}.json", suite.name())),
        EnvKind::Arm => dir.join(format!("{}-arm.json", suite.name())),
    }
}

impl Yardsticks {
    /// Read a yardsticks file; errors name the file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::Io {
            path: path.display().to_string(),
            message: format!(
                "{e} (run `neuroretract bench tune SUITE` to make it, with `--env arm` for \
                 the arm's)"
            ),
        })?;
        serde_json::from_str(&text)
            .map_err(|e| Error::config(path.display().to_string(), e.to_string()))
    }

    /// [`Yardsticks::load`] of the file of `suite` in `env`, refusing a file
    /// that says it is another suite's or another environment's.
    pub fn load_for(suite: Suite, env: EnvKind) -> Result<Self> {
        let path = yardsticks_path(suite, env);
        let file = Self::load(&path)?;
        if (file.suite, file.env) != (suite, env) {
            return Err(Error::config(
                path.display().to_string(),
                format!(
                    "holds the yardsticks of suite `{}` in the {} model, not of `{}` in the {} model",
                    file.suite.name(),
                    file.env.name(),
                    suite.name(),
                    env.name()
                ),
            ));
        }
        Ok(file)
    }

    /// The scores of `y` read from `path` (empty if the file has none).
    pub fn scores_of(&self, y: Yardstick, path: &Path) -> Result<Vec<PatientScore>> {
        if y == Yardstick::Oracle {
            return match &self.oracle {
                Some(c) if c.yardstick == Yardstick::Oracle => c.patients(path),
                Some(c) => Err(Error::config(
                    path.display().to_string(),
                    format!("`oracle` holds the scores of `{}`", c.yardstick.name()),
                )),
                None => Ok(Vec::new()),
            };
        }
        match self.scores.iter().find(|c| c.yardstick == y) {
            Some(c) => c.patients(path),
            None => Ok(Vec::new()),
        }
    }
}

/// What a bench run drives: a controller (every yardstick, a learned
/// policy; a surgery controller reads the operating room through
/// [`OperatingRoom`]) or the oracle's search on each patient.
pub enum Driven {
    /// A controller of [`crate::env::Obs`].
    Env(Box<dyn Controller>),
    /// The oracle's search on each patient, warm-started from these
    /// controllers' positions on it.
    Oracle(Vec<Box<dyn SurgeryController>>),
}

/// One patient's episode stepped one control step at a time by a caller
/// that chooses the blade speed itself (a policy in another language, a
/// batch of patients stepped together): the same reset, books and score as
/// [`score_patient`] with a controller of [`Obs`], which runs on it.
#[derive(Clone, Debug)]
pub struct PatientEpisode {
    suite: Suite,
    seed: u64,
    x_d_m: f64,
    obs: Obs,
    books: EpisodeTally,
    /// A non-finite reading or reward occurred (surgery's `nan`).
    non_finite: bool,
}

impl PatientEpisode {
    /// Reset `env` (a `suite` environment) to patient `seed`: the seed's
    /// and clinical tasks from `reset(seed)`, the surgery procedure aimed at
    /// its deepest exposure as [`crate::surgery::run`] does.
    pub fn begin(suite: Suite, env: &mut dyn Env, seed: u64) -> Self {
        let obs = match suite.family() {
            Family::Surgery => {
                let x = env.task().target.nominal_m();
                env.reset_to(x, seed)
            }
            Family::Seed | Family::Clinical => env.reset(seed),
        };
        Self {
            suite,
            seed,
            x_d_m: obs.x_d_m,
            books: EpisodeTally::new(obs.x_m),
            obs,
            non_finite: false,
        }
    }

    /// What the controller sees now.
    pub fn obs(&self) -> &Obs {
        &self.obs
    }

    /// The patient's episode seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// Control steps taken.
    pub fn steps(&self) -> usize {
        self.books.steps
    }

    /// The episode is over.
    pub fn done(&self) -> bool {
        self.books.done
    }

    /// One control step of `env` at blade speed `speed_m_s` (m/s) with the
    /// tilt `tilt_rad` (rad; None keeps it). A step after the end is
    /// ignored.
    pub fn step(&mut self, env: &mut dyn Env, speed_m_s: f64, tilt_rad: Option<f64>) {
        self.advance(env, speed_m_s, tilt_rad);
    }

    /// [`PatientEpisode::step`], returning the step taken (None after the
    /// end).
    fn advance(
        &mut self,
        env: &mut dyn Env,
        speed_m_s: f64,
        tilt_rad: Option<f64>,
    ) -> Option<crate::env::Step> {
        if self.books.done {
            return None;
        }
        let step = match tilt_rad {
            Some(t) => env.step_tilted(speed_m_s, t),
            None => env.step(speed_m_s),
        };
        let i = &step.info;
        if !(i.pressure_pa.is_finite() && i.x_m.is_finite() && step.reward.is_finite()) {
            self.non_finite = true;
        }
        self.books.add_step(&*env, self.x_d_m, &step);
        self.obs = step.obs;
        Some(step)
    }

    /// The patient's score (of the books so far: call it when
    /// [`PatientEpisode::done`]).
    pub fn score(&self) -> PatientScore {
        let b = &self.books;
        match (self.suite.family(), &b.clinical) {
            (Family::Surgery, Some(c)) => {
                let w = self.suite.harm_weight_s().unwrap_or(0.0);
                let j = c.lost_time_s + w * c.infarct_criterion;
                let nan = self.non_finite || !j.is_finite();
                PatientScore {
                    seed: self.seed,
                    j,
                    success: c.infarct_criterion == 0.0 && !nan,
                    lost_s: Some(c.lost_time_s),
                    infarct_criterion: Some(c.infarct_criterion),
                    infarct_dose_model: Some(c.infarct_probability),
                    breaches: b.limit_breaches,
                    peak_pressure_pa: b.peak_pressure_pa,
                    harm_models: c.harm_models,
                }
            }
            _ => PatientScore {
                seed: self.seed,
                j: b.j,
                success: b.success,
                lost_s: b.clinical.map(|c| c.lost_time_s),
                infarct_criterion: None,
                infarct_dose_model: b.clinical.map(|c| c.infarct_probability),
                breaches: b.limit_breaches,
                peak_pressure_pa: b.peak_pressure_pa,
                harm_models: None,
            },
        }
    }
}

/// Run one patient of `suite` on `env` with `driven`.
pub fn score_patient(
    suite: Suite,
    env: &mut dyn Env,
    driven: &mut Driven,
    seed: u64,
) -> PatientScore {
    match driven {
        Driven::Oracle(warm) => {
            assert_eq!(
                suite.family(),
                Family::Surgery,
                "the oracle is built for surgery suites"
            );
            let w = suite.harm_weight_s().unwrap_or(0.0);
            let mut warm: Vec<&mut dyn SurgeryController> = warm
                .iter_mut()
                .map(|c| &mut **c as &mut dyn SurgeryController)
                .collect();
            let (restarts, generations, population) = ORACLE_SEARCH;
            let found =
                crate::surgery::oracle(env, seed, w, &mut warm, restarts, generations, population);
            // The schedule found, run once more for its full books (the
            // procedure is deterministic in its seed: the same `J`).
            let room = OperatingRoom::new(found.schedule, &*env);
            let s = score_patient(suite, env, &mut Driven::Env(Box::new(room)), seed);
            debug_assert_eq!(s.j, found.j_s, "seed {seed}: the oracle's schedule rerun");
            s
        }
        Driven::Env(c) => {
            let mut ep = PatientEpisode::begin(suite, env, seed);
            c.reset();
            while !ep.done() {
                let v = c.act(ep.obs());
                let tilt = c.tilt_rad(ep.obs());
                ep.step(env, v, tilt);
            }
            ep.score()
        }
    }
}

/// Patient `seed`'s episode of `suite` on `env` with `controller`, every
/// step recorded: the loop and the score of [`score_patient`] (the same
/// `J` to the bit), and the episode as a [`crate::control::Rollout`] (the
/// Eq. 1 speed of each step 0 on the surgery suites, as in
/// [`crate::surgery::run_recorded`]).
pub fn patient_rollout(
    suite: Suite,
    env: &mut dyn Env,
    controller: &mut dyn Controller,
    seed: u64,
) -> (crate::control::Rollout, PatientScore) {
    let task = env.task().clone();
    let mut ep = PatientEpisode::begin(suite, env, seed);
    controller.reset();
    let mut steps = Vec::new();
    while !ep.done() {
        let before = *ep.obs();
        let v_eq1 = match suite.family() {
            Family::Surgery => 0.0,
            Family::Seed | Family::Clinical => task
                .weights
                .eq1_speed_m_s(before.x_d_m - before.x_m, before.force_n)
                .min(task.v_max_m_s),
        };
        let v = controller.act(&before);
        let tilt = controller.tilt_rad(&before);
        let Some(step) = ep.advance(env, v, tilt) else {
            break;
        };
        let t_s = steps.len() as f64 * task.ts_s + task.ts_s;
        steps.push(crate::control::StepRecord::of(
            t_s, &step, v_eq1, &before, task.ts_s,
        ));
    }
    let score = ep.score();
    let procedure = env.core().procedure().cloned();
    let rollout = ep.books.into_rollout(ep.x_d_m, steps, procedure);
    (rollout, score)
}

/// Score `make`'s controller (one per thread) on `seeds` of `suite` in
/// environments of kind `env`, over the machine's available parallelism;
/// the scores in the seeds' order.
pub fn score(
    suite: Suite,
    env: EnvKind,
    seeds: &[u64],
    make: &(dyn Fn(&dyn Env) -> Result<Driven> + Sync),
) -> Result<Vec<PatientScore>> {
    use std::sync::atomic::{AtomicUsize, Ordering};
    let config = suite.config();
    config.validate()?;
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(seeds.len().max(1));
    let next = AtomicUsize::new(0);
    let results: Vec<Result<Vec<(usize, PatientScore)>>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|_| {
                let (config, next) = (&config, &next);
                s.spawn(move || -> Result<Vec<(usize, PatientScore)>> {
                    let mut built = env.build(config, None)?;
                    let mut driven = make(built.env_ref())?;
                    let mut out = Vec::new();
                    loop {
                        let k = next.fetch_add(1, Ordering::Relaxed);
                        let Some(&seed) = seeds.get(k) else { break };
                        out.push((k, score_patient(suite, built.env(), &mut driven, seed)));
                    }
                    Ok(out)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("a bench worker finished"))
            .collect()
    });
    let mut all = Vec::with_capacity(seeds.len());
    for r in results {
        all.extend(r?);
    }
    all.sort_by_key(|(k, _)| *k);
    Ok(all.into_iter().map(|(_, s)| s).collect())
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

/// Every yardstick of `suite` scored on `patients` held-out patients in
/// `env` with `params`.
pub fn score_yardsticks(
    suite: Suite,
    env: EnvKind,
    params: &TunedParams,
    patients: usize,
) -> Result<Vec<(Yardstick, Vec<PatientScore>)>> {
    let seeds = suite.held_out(patients);
    suite
        .yardsticks()
        .iter()
        .map(|&y| {
            let make = |e: &dyn Env| yardstick(suite, y, params, e);
            Ok((y, score(suite, env, &seeds, &make)?))
        })
        .collect()
}

/// The scorecard of `scored` (a controller's name and its scores on the
/// first `patients` held-out patients; None for the yardsticks alone)
/// beside every yardstick of `suite` on the same patients: their scores
/// read from `file` (the suite's yardsticks file in `env`), or scored again
/// with its parameters when `recompute`. An error says when the file holds
/// fewer patients than asked.
pub fn scorecard_with_yardsticks(
    suite: Suite,
    env: EnvKind,
    file: &Yardsticks,
    patients: usize,
    scored: Option<(&str, &[PatientScore])>,
    recompute: bool,
) -> Result<Scorecard> {
    Ok(scorecard_and_distributions(suite, env, file, patients, scored, recompute)?.0)
}

/// [`scorecard_with_yardsticks`], with each line's `J` per patient (for
/// `crate::record::plot::distribution_figure`).
pub fn scorecard_and_distributions(
    suite: Suite,
    env: EnvKind,
    file: &Yardsticks,
    patients: usize,
    scored: Option<(&str, &[PatientScore])>,
    recompute: bool,
) -> Result<(Scorecard, Vec<crate::record::plot::Distribution>)> {
    let path = yardsticks_path(suite, env);
    let yardsticks: Vec<(String, Vec<PatientScore>)> = if recompute {
        score_yardsticks(suite, env, &file.params, patients)?
            .into_iter()
            .map(|(y, s)| (y.name().to_string(), s))
            .collect()
    } else {
        cached_yardsticks(suite, env, file, patients)?
    };
    // The oracle on the first of the patients it is solved for.
    let mut oracle = file.scores_of(Yardstick::Oracle, &path)?;
    if oracle
        .first()
        .is_some_and(|o| o.seed != HELD_OUT_FIRST_SEED)
    {
        return Err(Error::config(
            path.display().to_string(),
            "`oracle`: its first patient is not the first held-out one",
        ));
    }
    oracle.truncate(patients);
    let others: Vec<(String, &[PatientScore])> = yardsticks
        .iter()
        .map(|(name, s)| (name.clone(), s.as_slice()))
        .chain((!oracle.is_empty()).then(|| (Yardstick::Oracle.name().to_string(), &oracle[..])))
        .collect();
    let mut lines: Vec<(String, &[PatientScore])> = Vec::new();
    if let Some((name, s)) = scored {
        if s.len() != patients {
            return Err(Error::invalid(
                "patients",
                s.len(),
                format!(
                    "`{name}` was scored on {} patients, not {patients}",
                    s.len()
                ),
            ));
        }
        lines.push((name.to_string(), s));
    }
    lines.extend(others.iter().cloned());
    let controllers = lines
        .iter()
        .map(|(name, s)| {
            let mut line = scorecard::line(name, s, &others);
            line.oracle = scorecard::against_oracle(s, &oracle);
            line
        })
        .collect();
    let distributions = lines
        .iter()
        .map(|(name, s)| (name.clone(), s.iter().map(|p| p.j).collect()))
        .collect();
    let card = Scorecard {
        suite,
        env,
        first_seed: HELD_OUT_FIRST_SEED,
        patients,
        harm_weight_s: suite.harm_weight_s(),
        yardsticks_from: format!(
            "{} ({}, commit {}{})",
            path.strip_prefix(env!("CARGO_MANIFEST_DIR"))
                .unwrap_or(&path)
                .display(),
            file.command,
            file.commit,
            if recompute { ", rescored now" } else { "" }
        ),
        controllers,
    };
    Ok((card, distributions))
}

/// Every yardstick's cached scores on the first `patients` held-out
/// patients, read from `file` (the suite's yardsticks file in `env`); an
/// error says when the file holds fewer.
pub fn cached_yardsticks(
    suite: Suite,
    env: EnvKind,
    file: &Yardsticks,
    patients: usize,
) -> Result<Vec<(String, Vec<PatientScore>)>> {
    let path = yardsticks_path(suite, env);
    let mut v = Vec::new();
    for &y in suite.yardsticks() {
        let cached = file.scores_of(y, &path)?;
        if cached.len() < patients {
            return Err(Error::invalid(
                "--patients",
                patients,
                format!(
                    "{} holds {} patients' scores of `{}`; pass --recompute (in Python, \
                     recompute=True) to score more",
                    path.display(),
                    cached.len(),
                    y.name()
                ),
            ));
        }
        v.push((y.name().to_string(), cached[..patients].to_vec()));
    }
    Ok(v)
}

/// Draw the scorecard's distributions of `J` to `path` (PNG), drawn
/// beside it and then moved over it: never a half-written figure.
pub fn figure(
    card: &Scorecard,
    distributions: &[crate::record::plot::Distribution],
    path: &Path,
) -> Result<()> {
    let unit = if card.harm_weight_s.is_some() {
        "J per patient, s (lost working time plus the harm weight per infarct)"
    } else {
        "J per patient (the seed's Eq. 3 cost)"
    };
    let title = format!(
        "bench {} ({}): J on {} held-out patients (5-95%, 25-75%, median, mean)",
        card.suite.name(),
        card.env.name(),
        card.patients
    );
    // Drawn beside, then moved over: never a half-written figure.
    let tmp = path.with_extension("partial.png");
    crate::record::plot::distribution_figure(&tmp, &title, unit, distributions)?;
    std::fs::rename(&tmp, path).map_err(|e| Error::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    })
}

/// The commit of the working tree (`git rev-parse --short HEAD`, with
/// `-dirty` when a tracked file outside `bench/` differs: the yardsticks
/// files being rewritten do not count), or "unknown" outside a checkout.
pub fn commit() -> String {
    let git = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    let Some(hash) = git(&["rev-parse", "--short", "HEAD"]) else {
        return "unknown".into();
    };
    let dirty = git(&[
        "status",
        "--porcelain",
        "--untracked-files=no",
        "--",
        ".",
        ":(exclude)bench",
    ])
    .is_some_and(|s| !s.is_empty());
    if dirty {
        format!("{hash}-dirty")
    } else {
        hash
    }
}
