//! The yardsticks file (`bench/SUITE.json`): per-patient scores, their columns, loading and the cached scores.

use super::*;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::env::EnvKind;
use crate::error::{Error, Result};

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
        file.refuse_other(suite, env, &path)?;
        Ok(file)
    }

    /// An error, naming `path` (where the file was read), unless this file
    /// holds the yardsticks of `suite` in `env`.
    pub fn refuse_other(&self, suite: Suite, env: EnvKind, path: &Path) -> Result<()> {
        if (self.suite, self.env) != (suite, env) {
            return Err(Error::config(
                path.display().to_string(),
                format!(
                    "holds the yardsticks of suite `{}` in the {} model, not of `{}` in the {} model",
                    self.suite.name(),
                    self.env.name(),
                    suite.name(),
                    env.name()
                ),
            ));
        }
        Ok(())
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

/// Every yardstick's cached scores on the first `patients` held-out
/// patients, read from `file` (the suite's yardsticks file in `env`); an
/// error says when the file holds fewer.
pub fn cached_yardsticks(
    suite: Suite,
    env: EnvKind,
    file: &Yardsticks,
    patients: usize,
) -> Result<Vec<(String, Vec<PatientScore>)>> {
    cached_yardsticks_at(suite, file, &yardsticks_path(suite, env), patients)
}

/// [`cached_yardsticks`] of a yardsticks file read from `path`.
pub(super) fn cached_yardsticks_at(
    suite: Suite,
    file: &Yardsticks,
    path: &Path,
    patients: usize,
) -> Result<Vec<(String, Vec<PatientScore>)>> {
    let mut v = Vec::new();
    for &y in suite.yardsticks() {
        let cached = file.scores_of(y, path)?;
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
