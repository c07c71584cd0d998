//! An ensemble of harm models for retraction, each calibrated on named
//! studies and scored on the studies it was not fitted to.
//!
//! A harm model maps a pressure schedule (retraction pressure in Pa, one
//! value a time step of `dt_s` seconds, and the mean arterial pressure, MAP,
//! in mmHg) to a [`Prediction`]: the probability of an infarct (or injury)
//! under the blade, and the flow under it where the model has a flow.
//!
//! # The models
//!
//! With `P(t)` the retraction pressure in mmHg (negative read as 0), `MAP` in
//! mmHg and `t` in minutes:
//!
//! - **`perfusion`** ([`HarmModel::Perfusion`]): today's model,
//!   [`crate::ischaemia`], called, not copied: flow from the regional
//!   perfusion pressure `MAP - P`, an ischaemic load that recovers on
//!   release, and a log-logistic infarct probability in the peak load. Its
//!   constants and their sources are in that module; its calibration set is
//!   [`PERFUSION_CALIBRATION`].
//! - **`pressure-dose`** ([`HarmModel::PressureDose`]): harm from pressure
//!   alone, independent of MAP. The dose is the integral of pressure above a
//!   threshold, `D = integral max(0, P - P0) dt` (mmHg min), and
//!   `p = 1 / (1 + (D50 / D)^k)`. A log-logistic in the dose, the
//!   dose-response curve of the perfusion model's own infarct law, chosen over
//!   a Weibull in time at pressure because the calibration arms share one
//!   duration (15 min) and differ in pressure: a Weibull in time would leave
//!   the pressure dependence to a second, unsourced law. `P0 = 0`
//!   ([`PRESSURE_DOSE_THRESHOLD_MMHG`], modelling choice, below). No
//!   recovery: a release stops the dose but does not undo it.
//! - **`laha`** ([`HarmModel::Laha`]): harm from both the pressure and the
//!   perfusion pressure `MAP - P`, the two determinants Laha et al. (1979)
//!   named. The exposure grows with the pressure and with the fall of
//!   perfusion: `E = integral P / max(MAP - P, R_min) dt` (min), and
//!   `p = 1 / (1 + (E50 / E)^k)`. The ratio form, with both exponents 1, is a
//!   modelling choice (the simplest form increasing in `P` and decreasing in
//!   `MAP - P` with no further constant); `R_min` =
//!   [`LAHA_PERFUSION_FLOOR_MMHG`] keeps it finite at zero perfusion. No
//!   recovery.
//!
//! `D50, k` and `E50, k` are maximum-likelihood fits (binomial likelihood,
//! logistic regression in the log of the dose, Newton's method:
//! [`fit_log_logistic`]) on the calibration set [`DOSE_CALIBRATION`], the
//! three arms of Rosenorn & Diemer 1985; [`PressureDoseParams::fit`] and
//! [`LahaParams::fit`] re-derive them from `assets/harm_studies.toml`, and a
//! test checks the stored constants against the refit.
//!
//! # The validation table
//!
//! [`validation_table`] scores every model on every study condition of
//! `assets/harm_studies.toml` ([`Studies::bundled`]): the prediction, the
//! published outcome, whether the condition was in the model's calibration
//! set, and a verdict by a rule stated per outcome kind ([`Verdict`]).
//! [`render_validation_markdown`] renders it for `docs/harm_models.md`.
//!
//! Condition schedules are sampled at [`STUDY_STEP_S`] (1 s): every study
//! duration is a whole number of seconds, and the perfusion model is exact for
//! a pressure held over a step.

use std::collections::HashSet;
use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::ischaemia::{flow_fraction, IschaemiaParams, IschaemiaState};
use crate::tissue::{pa_to_mmhg, PA_PER_MMHG};
use crate::{Error, Result};

/// The studies' file, relative to the repository's root.
pub const STUDIES_FILE: &str = "assets/harm_studies.toml";

const BUNDLED_STUDIES: &str = include_str!("../../assets/harm_studies.toml");

/// Time step of the study conditions' schedules, s. Modelling choice: every
/// duration of the studies is a whole number of seconds, and all three models
/// are exact for a pressure held constant over a step.
pub const STUDY_STEP_S: f64 = 1.0;

/// Threshold `P0` of the pressure-dose model, mmHg. Modelling choice: 0. No
/// source gives a pressure below which retraction does no harm at any
/// duration; Albin et al. (1975) saw deficits above 20 torr, but a threshold
/// of 20 would give Rosenorn & Diemer's 20 mmHg arm (1 of 6 infarcted) no
/// dose at all.
pub const PRESSURE_DOSE_THRESHOLD_MMHG: f64 = 0.0;

/// Floor `R_min` of the perfusion pressure in the `laha` exposure, mmHg.
/// Modelling choice: 1 mmHg keeps the exposure finite when the retraction
/// pressure reaches MAP; it changes nothing while `MAP - P > 1` (every
/// study condition here).
pub const LAHA_PERFUSION_FLOOR_MMHG: f64 = 1.0;

/// Injury probability at which a schedule is "tolerated" no longer, for the
/// tolerated-pressure ratios ([`Outcome::ToleratedPressureRatio`]). Modelling
/// choice: 1/2, the benchmark's injury flag (`p >= 0.5`,
/// [`IschaemiaState::injury`]).
pub const TOLERANCE_PROBABILITY: f64 = 0.5;

/// Highest pressure searched for a tolerated pressure, mmHg (above the 0-75
/// mmHg measured clinically, PMID 3111189). A model that reaches
/// [`TOLERANCE_PROBABILITY`] at no pressure up to this gives no ratio.
pub const TOLERANCE_SEARCH_MAX_MMHG: f64 = 250.0;

/// Agreement tolerance for a single published flow (a mean or a single
/// value, `lo == hi`), absolute, fraction of normal flow. Modelling choice:
/// 0.15, so that a single value is given a band 0.3 wide, about twice the
/// narrowest published range of flow under a blade (0-15 mL/100 g/min over a
/// normal 102.5, 0.146 wide, Rosenorn & Diemer 1982).
pub const FLOW_POINT_TOLERANCE: f64 = 0.15;

/// Probability bounds of a "partial" injury (Harada & Nakamura's 30 mmHg
/// arm: function moderately disturbed, recovered above 60%): a prediction
/// agrees if it is neither confidently benign nor confidently injured,
/// `PARTIAL_BAND[0] <= p <= PARTIAL_BAND[1]`. Modelling choice.
pub const PARTIAL_BAND: [f64; 2] = [0.05, 0.95];

/// Two-sided level of the binomial agreement rule: the observed count `k` of
/// `n` agrees with a predicted `p` if neither tail of Binomial(n, p) at `k`
/// is below `BINOMIAL_TAIL` (a central 95% interval).
pub const BINOMIAL_TAIL: f64 = 0.025;

/// Condition ids the `perfusion` model ([`crate::ischaemia`]) was calibrated
/// on: its flow law on Rosenorn & Diemer 1982, its infarct law on Rosenorn &
/// Diemer 1985 and the clinical 6-8 min (PMID 3111189), its recovery time
/// bounded by Yokoh et al. 1983 (see that module's Calibration section).
pub const PERFUSION_CALIBRATION: [&str; 8] = [
    "rd1982-20mmhg-30min",
    "rd1982-30mmhg-30min",
    "rd1982-40mmhg-15min",
    "rd1985-20mmhg-15min",
    "rd1985-30mmhg-15min",
    "rd1985-40mmhg-15min",
    "r1987-rpp-below-10-over-6-8min",
    "y1983-intermittent-over-continuous",
];

/// Condition ids the `pressure-dose` and `laha` models are fitted on: the
/// three arms of Rosenorn & Diemer 1985 (18 rats, 15 min at 20, 30 and 40
/// mmHg), the only published infarct counts at graded pressure. Everything
/// else is validation: the clinical criterion (a different species and
/// outcome definition), the cats (a different species, duration and
/// outcome), the dogs' intermittent schedule.
pub const DOSE_CALIBRATION: [&str; 3] = [
    "rd1985-20mmhg-15min",
    "rd1985-30mmhg-15min",
    "rd1985-40mmhg-15min",
];

// ---------------------------------------------------------------- studies

/// Where a number was checked.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verified {
    /// In the study's abstract.
    Abstract,
    /// In the full text.
    FullText,
    /// Not checked in the original.
    Unverified,
}

impl Verified {
    /// The name used in the studies' file.
    pub fn name(self) -> &'static str {
        match self {
            Verified::Abstract => "abstract",
            Verified::FullText => "full_text",
            Verified::Unverified => "unverified",
        }
    }
}

/// Whether a condition's MAP was reported by the study or inferred.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MeanArterialSource {
    /// Reported by the study.
    Reported,
    /// Not reported; the condition's `mean_arterial_note` says how it was filled.
    Inferred,
}

/// A qualitative outcome.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InjuryClass {
    /// No harm seen.
    Benign,
    /// Function disturbed but recovered.
    Partial,
    /// Lasting harm (poor recovery, barrier leak, infarct).
    Injured,
}

impl InjuryClass {
    /// The name used in the studies' file.
    pub fn name(self) -> &'static str {
        match self {
            InjuryClass::Benign => "benign",
            InjuryClass::Partial => "partial",
            InjuryClass::Injured => "injured",
        }
    }
}

/// A published outcome of a study condition.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Outcome {
    /// `k` of `n` with an infarct.
    InfarctFraction {
        /// Infarcted.
        k: u32,
        /// In the arm.
        n: u32,
    },
    /// Flow under the blade, fraction of normal, from `lo` to `hi`
    /// (`lo == hi`: a single published value).
    FlowFraction {
        /// Lowest, fraction of normal flow.
        lo: f64,
        /// Highest, fraction of normal flow.
        hi: f64,
    },
    /// A qualitative outcome.
    InjuryClass {
        /// The class.
        class: InjuryClass,
    },
    /// Pressure tolerated with the condition's intermittent schedule over the
    /// pressure tolerated continuously for the same retraction time, from
    /// `lo` to `hi`.
    ToleratedPressureRatio {
        /// Lowest ratio.
        lo: f64,
        /// Highest ratio.
        hi: f64,
    },
}

/// An intermittent schedule: retracted `on_min`, released `off_min`,
/// repeated until the condition's `duration_min` of retraction is reached.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Intermittent {
    /// Minutes retracted in a cycle.
    pub on_min: f64,
    /// Minutes released in a cycle.
    pub off_min: f64,
}

/// One arm of a study.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Condition {
    /// Unique id.
    pub id: String,
    /// Retraction pressure, mmHg; absent for a tolerated-pressure ratio (the
    /// pressure is what is sought).
    #[serde(default)]
    pub pressure_mmhg: Option<f64>,
    /// Retraction time, min (time retracted, releases excluded).
    pub duration_min: f64,
    /// Mean arterial pressure, mmHg (reported or inferred, `mean_arterial_source`).
    pub mean_arterial_mmhg: f64,
    /// Whether `mean_arterial_mmhg` was reported.
    pub mean_arterial_source: MeanArterialSource,
    /// How an inferred MAP was filled, and why.
    #[serde(default)]
    pub mean_arterial_note: Option<String>,
    /// Intermittent schedule; absent: continuous.
    #[serde(default)]
    pub intermittent: Option<Intermittent>,
    /// The published outcome.
    pub outcome: Outcome,
    /// Where the outcome was checked.
    pub verified: Verified,
    /// Anything else.
    #[serde(default)]
    pub note: Option<String>,
}

/// A study with scorable conditions.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Study {
    /// Unique id.
    pub id: String,
    /// Authors, year, title, journal.
    pub citation: String,
    /// PubMed id, when known.
    #[serde(default)]
    pub pmid: Option<String>,
    /// DOI, when known.
    #[serde(default)]
    pub doi: Option<String>,
    /// Species.
    pub species: String,
    /// Where the study's numbers were checked.
    pub verified: Verified,
    /// Anything else.
    #[serde(default)]
    pub note: Option<String>,
    /// The arms.
    pub condition: Vec<Condition>,
}

/// A study that bears on the models but has no scorable condition.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContextStudy {
    /// Unique id.
    pub id: String,
    /// Authors, year, title, journal.
    pub citation: String,
    /// PubMed id, when known.
    #[serde(default)]
    pub pmid: Option<String>,
    /// DOI, when known.
    #[serde(default)]
    pub doi: Option<String>,
    /// Species.
    pub species: String,
    /// Where the finding was checked.
    pub verified: Verified,
    /// What the study found.
    pub finding: String,
    /// Why no condition of it is scored.
    pub why_not_scored: String,
}

/// The studies' file: scorable studies and context.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Studies {
    /// Studies with scorable conditions.
    pub study: Vec<Study>,
    /// Studies without.
    #[serde(default)]
    pub context: Vec<ContextStudy>,
}

/// A condition with its study.
#[derive(Clone, Copy, Debug)]
pub struct StudyCondition<'a> {
    /// The study.
    pub study: &'a Study,
    /// The arm.
    pub condition: &'a Condition,
}

impl Studies {
    /// The studies of `assets/harm_studies.toml`, as compiled in.
    pub fn bundled() -> Result<Self> {
        Self::parse(BUNDLED_STUDIES, STUDIES_FILE)
    }

    /// Read and check a studies' file. Errors name the file, the field and
    /// the value.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| Error::io(path.display().to_string(), e.to_string()))?;
        Self::parse(&text, &path.display().to_string())
    }

    /// Parse and check TOML text; `source` names it in errors.
    pub fn parse(text: &str, source: &str) -> Result<Self> {
        let table: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| Error::config(source, e.message().to_string()))?;
        let studies: Studies = serde_path_to_error::deserialize(toml::Value::Table(table))
            .map_err(|e: serde_path_to_error::Error<toml::de::Error>| {
                Error::config(source, format!("`{}`: {}", e.path(), e.inner().message()))
            })?;
        studies.validate().map_err(|e| e.in_source(source))?;
        Ok(studies)
    }

    /// Check every field: ids unique and non-empty, numbers finite and in
    /// range. Errors name the field as `study[i].condition[j].<field>`.
    pub fn validate(&self) -> Result<()> {
        let mut ids = HashSet::new();
        let mut unique = |field: String, id: &str| -> Result<()> {
            if id.trim().is_empty() {
                return Err(Error::invalid(
                    field,
                    format!("{id:?}"),
                    "must not be empty",
                ));
            }
            if !ids.insert(id.to_string()) {
                return Err(Error::invalid(field, id, "duplicate id"));
            }
            Ok(())
        };
        if self.study.is_empty() {
            return Err(Error::invalid("study", "[]", "at least one study"));
        }
        for (i, s) in self.study.iter().enumerate() {
            unique(format!("study[{i}].id"), &s.id)?;
            if s.condition.is_empty() {
                return Err(Error::invalid(
                    format!("study[{i}].condition"),
                    "[]",
                    "at least one condition",
                ));
            }
            for (j, c) in s.condition.iter().enumerate() {
                let f = |name: &str| format!("study[{i}].condition[{j}].{name}");
                unique(f("id"), &c.id)?;
                let in_range = |name: &str, v: f64, lo: f64, hi: f64, open_lo: bool| {
                    let ok = v.is_finite() && v <= hi && if open_lo { v > lo } else { v >= lo };
                    if ok {
                        Ok(())
                    } else {
                        let bracket = if open_lo { "(" } else { "[" };
                        Err(Error::invalid(
                            f(name),
                            v,
                            format!("must be a finite number in {bracket}{lo}, {hi}]"),
                        ))
                    }
                };
                in_range("duration_min", c.duration_min, 0.0, 1440.0, true)?;
                in_range("mean_arterial_mmhg", c.mean_arterial_mmhg, 0.0, 250.0, true)?;
                if let Some(p) = c.pressure_mmhg {
                    in_range("pressure_mmhg", p, 0.0, 250.0, false)?;
                }
                if let Some(s) = c.intermittent {
                    in_range("intermittent.on_min", s.on_min, 0.0, c.duration_min, true)?;
                    in_range("intermittent.off_min", s.off_min, 0.0, 1440.0, true)?;
                    // The schedule's length: at most 10,000 cycles and two
                    // days from first retraction to last.
                    let cycles = (c.duration_min / s.on_min).ceil();
                    if cycles > 10_000.0 {
                        return Err(Error::invalid(
                            f("intermittent.on_min"),
                            s.on_min,
                            "at most 10000 cycles in duration_min",
                        ));
                    }
                    let elapsed_min = c.duration_min + (cycles - 1.0).max(0.0) * s.off_min;
                    if elapsed_min > 2880.0 {
                        return Err(Error::invalid(
                            f("intermittent.off_min"),
                            s.off_min,
                            format!("the schedule would last {elapsed_min} min; at most 2880"),
                        ));
                    }
                }
                match c.outcome {
                    Outcome::InfarctFraction { k, n } => {
                        if n == 0 || n > 100_000 {
                            return Err(Error::invalid(
                                f("outcome.n"),
                                n,
                                "must be in [1, 100000]",
                            ));
                        }
                        if k > n {
                            return Err(Error::invalid(f("outcome.k"), k, "must not exceed n"));
                        }
                    }
                    Outcome::FlowFraction { lo, hi } => {
                        in_range("outcome.lo", lo, 0.0, 2.0, false)?;
                        in_range("outcome.hi", hi, lo, 2.0, false)?;
                    }
                    Outcome::InjuryClass { .. } => {}
                    Outcome::ToleratedPressureRatio { lo, hi } => {
                        in_range("outcome.lo", lo, 0.0, 100.0, true)?;
                        in_range("outcome.hi", hi, lo, 100.0, false)?;
                        if c.intermittent.is_none() {
                            return Err(Error::invalid(
                                f("intermittent"),
                                "absent",
                                "a tolerated-pressure ratio needs an intermittent schedule",
                            ));
                        }
                    }
                }
                let needs_pressure = !matches!(c.outcome, Outcome::ToleratedPressureRatio { .. });
                if needs_pressure && c.pressure_mmhg.is_none() {
                    return Err(Error::invalid(
                        f("pressure_mmhg"),
                        "absent",
                        "this outcome needs a retraction pressure",
                    ));
                }
            }
        }
        for (i, s) in self.context.iter().enumerate() {
            unique(format!("context[{i}].id"), &s.id)?;
        }
        Ok(())
    }

    /// Every condition with its study, in file order.
    pub fn conditions(&self) -> Vec<StudyCondition<'_>> {
        self.study
            .iter()
            .flat_map(|study| {
                study
                    .condition
                    .iter()
                    .map(move |condition| StudyCondition { study, condition })
            })
            .collect()
    }

    /// The condition with id `id`.
    pub fn condition(&self, id: &str) -> Result<StudyCondition<'_>> {
        self.conditions()
            .into_iter()
            .find(|c| c.condition.id == id)
            .ok_or_else(|| Error::invalid("condition id", id, "not in the studies"))
    }
}

impl Condition {
    /// The condition's pressure schedule at `pressure_mmhg` held while
    /// retracted, Pa, one value per [`STUDY_STEP_S`]: continuous for
    /// `duration_min`, or `on_min` retracted and `off_min` released in turn
    /// until `duration_min` of retraction (no release after the last).
    pub fn schedule_pa(&self, pressure_mmhg: f64) -> Vec<f64> {
        let p_pa = pressure_mmhg * PA_PER_MMHG;
        let steps = |min: f64| (min * 60.0 / STUDY_STEP_S).round().max(0.0) as usize;
        let total_on = steps(self.duration_min);
        match self.intermittent {
            None => vec![p_pa; total_on],
            Some(s) => {
                let on = steps(s.on_min).max(1);
                let off = steps(s.off_min);
                let mut out = Vec::with_capacity(total_on + off * (total_on / on + 1));
                let mut done = 0;
                while done < total_on {
                    let n = on.min(total_on - done);
                    out.extend(std::iter::repeat_n(p_pa, n));
                    done += n;
                    if done < total_on {
                        out.extend(std::iter::repeat_n(0.0, off));
                    }
                }
                out
            }
        }
    }

    /// The same condition retracted continuously.
    pub fn continuous(&self) -> Condition {
        Condition {
            intermittent: None,
            ..self.clone()
        }
    }
}

// ----------------------------------------------------------------- models

/// What a harm model predicts for a schedule.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Prediction {
    /// Probability of an infarct (or lasting injury) under the blade, [0, 1].
    pub infarct_probability: f64,
    /// Mean flow under the blade while retracted (steps with pressure > 0;
    /// all steps if none), fraction of normal flow; `None` for a model with
    /// no flow.
    pub flow_fraction: Option<f64>,
}

/// Constants of the `pressure-dose` model.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PressureDoseParams {
    /// Threshold `P0`, mmHg ([`PRESSURE_DOSE_THRESHOLD_MMHG`]).
    pub threshold_mmhg: f64,
    /// Dose `D50` at which an infarct is as likely as not, mmHg min. Fitted
    /// on [`DOSE_CALIBRATION`] ([`PressureDoseParams::fit`]).
    pub dose_50_mmhg_min: f64,
    /// Steepness `k`, dimensionless. Fitted with `dose_50_mmhg_min`.
    pub steepness: f64,
}

impl Default for PressureDoseParams {
    /// The maximum-likelihood fit on [`DOSE_CALIBRATION`] (re-derived by a
    /// test).
    fn default() -> Self {
        Self {
            threshold_mmhg: PRESSURE_DOSE_THRESHOLD_MMHG,
            dose_50_mmhg_min: PRESSURE_DOSE_D50_MMHG_MIN,
            steepness: PRESSURE_DOSE_STEEPNESS,
        }
    }
}

/// `D50` of the pressure-dose model, mmHg min: maximum-likelihood fit on
/// [`DOSE_CALIBRATION`].
pub const PRESSURE_DOSE_D50_MMHG_MIN: f64 = 365.079_651_662_520_35;
/// `k` of the pressure-dose model: maximum-likelihood fit on
/// [`DOSE_CALIBRATION`].
pub const PRESSURE_DOSE_STEEPNESS: f64 = 8.569_709_843_748_583;

/// `E50` of the `laha` model, min: maximum-likelihood fit on
/// [`DOSE_CALIBRATION`].
pub const LAHA_E50_MIN: f64 = 14.952_899_766_105_634;
/// `k` of the `laha` model: maximum-likelihood fit on [`DOSE_CALIBRATION`].
pub const LAHA_STEEPNESS: f64 = 4.076_022_785_289_52;

impl PressureDoseParams {
    /// The dose of a schedule, mmHg min: `integral max(0, P - P0) dt`.
    pub fn dose_mmhg_min(&self, pressure_pa: &[f64], dt_s: f64) -> f64 {
        pressure_pa
            .iter()
            .map(|&p| (pa_to_mmhg(p.max(0.0)) - self.threshold_mmhg).max(0.0))
            .sum::<f64>()
            * dt_s
            / 60.0
    }

    /// Refit `D50` and `k` by maximum likelihood on the conditions
    /// [`DOSE_CALIBRATION`] of `studies`, with this `threshold_mmhg`.
    pub fn fit(studies: &Studies, threshold_mmhg: f64) -> Result<Self> {
        let base = Self {
            threshold_mmhg,
            dose_50_mmhg_min: 1.0,
            steepness: 1.0,
        };
        let (x50, k) = fit_on(studies, &DOSE_CALIBRATION, |c, p| {
            base.dose_mmhg_min(&c.schedule_pa(p), STUDY_STEP_S)
        })?;
        Ok(Self {
            dose_50_mmhg_min: x50,
            steepness: k,
            ..base
        })
    }
}

/// Constants of the `laha` model.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LahaParams {
    /// Floor `R_min` of the perfusion pressure, mmHg
    /// ([`LAHA_PERFUSION_FLOOR_MMHG`]).
    pub perfusion_floor_mmhg: f64,
    /// Exposure `E50` at which an injury is as likely as not, min. Fitted on
    /// [`DOSE_CALIBRATION`] ([`LahaParams::fit`]).
    pub exposure_50_min: f64,
    /// Steepness `k`, dimensionless. Fitted with `exposure_50_min`.
    pub steepness: f64,
}

impl Default for LahaParams {
    /// The maximum-likelihood fit on [`DOSE_CALIBRATION`] (re-derived by a
    /// test).
    fn default() -> Self {
        Self {
            perfusion_floor_mmhg: LAHA_PERFUSION_FLOOR_MMHG,
            exposure_50_min: LAHA_E50_MIN,
            steepness: LAHA_STEEPNESS,
        }
    }
}

impl LahaParams {
    /// The exposure of a schedule at `mean_arterial_mmhg`, min:
    /// `integral P / max(MAP - P, R_min) dt`.
    pub fn exposure_min(&self, pressure_pa: &[f64], mean_arterial_mmhg: f64, dt_s: f64) -> f64 {
        pressure_pa
            .iter()
            .map(|&p| {
                let p = pa_to_mmhg(p.max(0.0));
                p / (mean_arterial_mmhg - p).max(self.perfusion_floor_mmhg)
            })
            .sum::<f64>()
            * dt_s
            / 60.0
    }

    /// Refit `E50` and `k` by maximum likelihood on the conditions
    /// [`DOSE_CALIBRATION`] of `studies`, with this `perfusion_floor_mmhg`.
    pub fn fit(studies: &Studies, perfusion_floor_mmhg: f64) -> Result<Self> {
        let base = Self {
            perfusion_floor_mmhg,
            exposure_50_min: 1.0,
            steepness: 1.0,
        };
        let (x50, k) = fit_on(studies, &DOSE_CALIBRATION, |c, p| {
            base.exposure_min(&c.schedule_pa(p), c.mean_arterial_mmhg, STUDY_STEP_S)
        })?;
        Ok(Self {
            exposure_50_min: x50,
            steepness: k,
            ..base
        })
    }
}

/// Log-logistic probability `1 / (1 + (x50 / x)^k)`, 0 at `x <= 0`.
fn log_logistic(x: f64, x50: f64, k: f64) -> f64 {
    if x > 0.0 {
        1.0 / (1.0 + (x50 / x).powf(k))
    } else {
        0.0
    }
}

/// Fit a log-logistic on the infarct fractions of the conditions `ids`, the
/// dose of each from `dose(condition, pressure_mmhg)`.
fn fit_on(
    studies: &Studies,
    ids: &[&str],
    dose: impl Fn(&Condition, f64) -> f64,
) -> Result<(f64, f64)> {
    let mut points = Vec::new();
    for id in ids {
        let c = studies.condition(id)?.condition;
        let (Outcome::InfarctFraction { k, n }, Some(p)) = (c.outcome, c.pressure_mmhg) else {
            return Err(Error::invalid(
                format!("{id}.outcome"),
                "not an infarct fraction",
                "calibration needs k of n at a pressure",
            ));
        };
        points.push((dose(c, p), k, n));
    }
    fit_log_logistic(&points)
}

/// Maximum-likelihood fit of `p = 1 / (1 + (x50 / x)^k)` to binomial counts
/// `(x, k, n)`: logistic regression `logit p = b0 + b1 ln x` by Newton's
/// method on the binomial log-likelihood (exact Hessian), from `b = 0`, until
/// the step is below 1e-13 in both coefficients. Returns `(x50, k)` with
/// `k = b1`, `x50 = exp(-b0 / b1)`. Errors if a dose is not positive and
/// finite, if the counts are separable (no finite maximum), or if Newton's
/// method does not converge in 200 steps.
pub fn fit_log_logistic(points: &[(f64, u32, u32)]) -> Result<(f64, f64)> {
    for &(x, k, n) in points {
        if !(x > 0.0 && x.is_finite()) || n == 0 || k > n {
            return Err(Error::invalid(
                "fit point",
                format!("({x}, {k}, {n})"),
                "dose must be positive and finite, 0 <= k <= n, n >= 1",
            ));
        }
    }
    let (mut b0, mut b1) = (0.0_f64, 0.0_f64);
    for _ in 0..200 {
        let (mut g0, mut g1, mut h00, mut h01, mut h11) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for &(x, k, n) in points {
            let u = x.ln();
            let p = 1.0 / (1.0 + (-(b0 + b1 * u)).exp());
            let r = k as f64 - n as f64 * p;
            let w = n as f64 * p * (1.0 - p);
            g0 += r;
            g1 += r * u;
            h00 += w;
            h01 += w * u;
            h11 += w * u * u;
        }
        let det = h00 * h11 - h01 * h01;
        if !(det.is_finite() && det > 0.0) {
            break;
        }
        let d0 = (h11 * g0 - h01 * g1) / det;
        let d1 = (h00 * g1 - h01 * g0) / det;
        b0 += d0;
        b1 += d1;
        if d0.abs() < 1e-13 * (1.0 + b0.abs()) && d1.abs() < 1e-13 * (1.0 + b1.abs()) {
            if !(b1 > 0.0 && b1.is_finite() && b0.is_finite()) {
                break;
            }
            return Ok(((-b0 / b1).exp(), b1));
        }
    }
    Err(Error::invalid(
        "fit",
        format!("{} points", points.len()),
        "the log-logistic fit did not converge to a finite increasing curve",
    ))
}

/// A named harm model.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum HarmModel {
    /// Today's perfusion criterion, [`crate::ischaemia`] with its defaults
    /// and the schedule's MAP.
    Perfusion,
    /// Pressure-time dose independent of MAP, [`PressureDoseParams`].
    PressureDose,
    /// Pressure and perfusion pressure together, [`LahaParams`].
    Laha,
}

impl HarmModel {
    /// Every model, in the table's order.
    pub const ALL: [HarmModel; 3] = [
        HarmModel::Perfusion,
        HarmModel::PressureDose,
        HarmModel::Laha,
    ];

    /// The model's name: `perfusion`, `pressure-dose`, `laha`.
    pub fn name(self) -> &'static str {
        match self {
            HarmModel::Perfusion => "perfusion",
            HarmModel::PressureDose => "pressure-dose",
            HarmModel::Laha => "laha",
        }
    }

    /// The model named `name`.
    pub fn from_name(name: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|m| m.name() == name)
            .ok_or_else(|| {
                Error::invalid(
                    "harm model",
                    name,
                    "expected one of: perfusion, pressure-dose, laha",
                )
            })
    }

    /// Condition ids the model was calibrated on.
    pub fn calibration(self) -> &'static [&'static str] {
        match self {
            HarmModel::Perfusion => &PERFUSION_CALIBRATION,
            HarmModel::PressureDose | HarmModel::Laha => &DOSE_CALIBRATION,
        }
    }

    /// Predict the harm of a schedule: `pressure_pa` (Pa, one value per step
    /// of `dt_s` s, negative read as 0) at a mean arterial pressure of
    /// `mean_arterial_mmhg` mmHg. Errors (never panics) on a step that is not positive
    /// and finite, a MAP that is not positive and finite, or a pressure that
    /// is not finite, naming the value.
    pub fn predict(
        self,
        pressure_pa: &[f64],
        mean_arterial_mmhg: f64,
        dt_s: f64,
    ) -> Result<Prediction> {
        if !(dt_s > 0.0 && dt_s.is_finite()) {
            return Err(Error::invalid("dt_s", dt_s, "must be positive and finite"));
        }
        if !(mean_arterial_mmhg > 0.0 && mean_arterial_mmhg.is_finite()) {
            return Err(Error::invalid(
                "mean_arterial_mmhg",
                mean_arterial_mmhg,
                "must be positive and finite",
            ));
        }
        if let Some(i) = pressure_pa.iter().position(|p| !p.is_finite()) {
            return Err(Error::invalid(
                format!("pressure_pa[{i}]"),
                pressure_pa[i],
                "must be finite",
            ));
        }
        Ok(match self {
            HarmModel::Perfusion => {
                let params = IschaemiaParams {
                    mean_arterial_mmhg,
                    ..IschaemiaParams::default()
                };
                let mut state = IschaemiaState::new();
                for &p in pressure_pa {
                    state.advance(&params, p, dt_s);
                }
                let applied: Vec<f64> = pressure_pa.iter().copied().filter(|&p| p > 0.0).collect();
                let over = if applied.is_empty() {
                    pressure_pa
                } else {
                    &applied[..]
                };
                let flow = if over.is_empty() {
                    1.0
                } else {
                    over.iter().map(|&p| flow_fraction(&params, p)).sum::<f64>() / over.len() as f64
                };
                Prediction {
                    infarct_probability: state.infarct_probability(&params),
                    flow_fraction: Some(flow),
                }
            }
            HarmModel::PressureDose => {
                let q = PressureDoseParams::default();
                Prediction {
                    infarct_probability: log_logistic(
                        q.dose_mmhg_min(pressure_pa, dt_s),
                        q.dose_50_mmhg_min,
                        q.steepness,
                    ),
                    flow_fraction: None,
                }
            }
            HarmModel::Laha => {
                let q = LahaParams::default();
                Prediction {
                    infarct_probability: log_logistic(
                        q.exposure_min(pressure_pa, mean_arterial_mmhg, dt_s),
                        q.exposure_50_min,
                        q.steepness,
                    ),
                    flow_fraction: None,
                }
            }
        })
    }

    /// The model's prediction for a study condition at `pressure_mmhg`.
    pub fn predict_condition(self, c: &Condition, pressure_mmhg: f64) -> Result<Prediction> {
        self.predict(
            &c.schedule_pa(pressure_mmhg),
            c.mean_arterial_mmhg,
            STUDY_STEP_S,
        )
    }

    /// The pressure, mmHg, at which the condition's schedule reaches an
    /// injury probability of [`TOLERANCE_PROBABILITY`]: bisection (60 halvings)
    /// on `[0, TOLERANCE_SEARCH_MAX_MMHG]`; `None` if not reached there. All
    /// three models are non-decreasing in pressure.
    pub fn tolerated_pressure_mmhg(self, c: &Condition) -> Result<Option<f64>> {
        let p_at = |p: f64| self.predict_condition(c, p).map(|x| x.infarct_probability);
        if p_at(TOLERANCE_SEARCH_MAX_MMHG)? < TOLERANCE_PROBABILITY {
            return Ok(None);
        }
        let (mut lo, mut hi) = (0.0, TOLERANCE_SEARCH_MAX_MMHG);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if p_at(mid)? >= TOLERANCE_PROBABILITY {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        Ok(Some(0.5 * (lo + hi)))
    }
}

// ------------------------------------------------------------ validation

/// Agreement of a prediction with a published outcome. The rules, by outcome:
/// - infarct fraction `k` of `n`: agrees if neither binomial tail of
///   Binomial(n, p) at `k` is below [`BINOMIAL_TAIL`] (the observed count is
///   inside the central 95% interval of the prediction);
/// - flow range `lo < hi`: agrees if the model's flow is in `[lo, hi]`; a
///   single value: within [`FLOW_POINT_TOLERANCE`]; a model with no flow: not
///   applicable;
/// - injury class: `benign` agrees with `p < 0.5`, `injured` with
///   `p >= 0.5`, `partial` with `p` in [`PARTIAL_BAND`];
/// - tolerated-pressure ratio: agrees if the predicted ratio is in
///   `[lo, hi]`; no tolerated pressure below [`TOLERANCE_SEARCH_MAX_MMHG`]
///   disagrees.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Verdict {
    /// The prediction agrees with the outcome.
    Agrees,
    /// It does not.
    Disagrees,
    /// The model predicts nothing comparable (a flow from a model without
    /// flow).
    NotApplicable,
}

impl Verdict {
    /// `agrees`, `DISAGREES`, `n/a`.
    pub fn name(self) -> &'static str {
        match self {
            Verdict::Agrees => "agrees",
            Verdict::Disagrees => "DISAGREES",
            Verdict::NotApplicable => "n/a",
        }
    }
}

/// One model on one study condition.
#[derive(Clone, Debug, PartialEq)]
pub struct ValidationRow {
    /// The model.
    pub model: HarmModel,
    /// The study's id.
    pub study_id: String,
    /// The condition's id.
    pub condition_id: String,
    /// The species.
    pub species: String,
    /// Whether the condition is in the model's calibration set.
    pub calibration: bool,
    /// The model's value comparable with the outcome (a probability, a flow
    /// fraction or a ratio); `None` if it has none.
    pub predicted: Option<f64>,
    /// The prediction, in words (for the table).
    pub predicted_text: String,
    /// The published outcome, in words.
    pub observed_text: String,
    /// The verdict.
    pub verdict: Verdict,
}

/// `P(K = k)` for `K ~ Binomial(n, p)`.
fn binomial_pmf(n: u32, k: u32, p: f64) -> f64 {
    if p <= 0.0 {
        return if k == 0 { 1.0 } else { 0.0 };
    }
    if p >= 1.0 {
        return if k == n { 1.0 } else { 0.0 };
    }
    let ln_choose: f64 = (1..=k)
        .map(|i| ((n - k + i) as f64).ln() - (i as f64).ln())
        .sum();
    (ln_choose + k as f64 * p.ln() + (n - k) as f64 * (1.0 - p).ln()).exp()
}

/// Whether `k` of `n` is inside the central interval of Binomial(n, p)
/// ([`BINOMIAL_TAIL`] each side).
pub fn binomial_agrees(k: u32, n: u32, p: f64) -> bool {
    let lower: f64 = (0..=k).map(|j| binomial_pmf(n, j, p)).sum();
    let upper: f64 = (k..=n).map(|j| binomial_pmf(n, j, p)).sum();
    lower >= BINOMIAL_TAIL && upper >= BINOMIAL_TAIL
}

/// Score `model` on one condition.
pub fn score(model: HarmModel, sc: StudyCondition<'_>) -> Result<ValidationRow> {
    let c = sc.condition;
    let calibration = model.calibration().contains(&c.id.as_str());
    let (predicted, predicted_text, observed_text, verdict) = match c.outcome {
        Outcome::InfarctFraction { k, n } => {
            let p = model
                .predict_condition(c, c.pressure_mmhg.unwrap_or(0.0))?
                .infarct_probability;
            (
                Some(p),
                format!("p = {p:.3} ({:.1} of {n})", p * n as f64),
                format!("{k} of {n} infarcted"),
                if binomial_agrees(k, n, p) {
                    Verdict::Agrees
                } else {
                    Verdict::Disagrees
                },
            )
        }
        Outcome::FlowFraction { lo, hi } => {
            let flow = model
                .predict_condition(c, c.pressure_mmhg.unwrap_or(0.0))?
                .flow_fraction;
            let observed = if lo == hi {
                format!("flow {lo:.2} of normal")
            } else {
                format!("flow {lo:.2}-{hi:.2} of normal")
            };
            match flow {
                None => (
                    None,
                    "no flow in the model".into(),
                    observed,
                    Verdict::NotApplicable,
                ),
                Some(f) => {
                    let ok = if lo == hi {
                        (f - lo).abs() <= FLOW_POINT_TOLERANCE
                    } else {
                        (lo..=hi).contains(&f)
                    };
                    (
                        Some(f),
                        format!("flow {f:.3}"),
                        observed,
                        if ok {
                            Verdict::Agrees
                        } else {
                            Verdict::Disagrees
                        },
                    )
                }
            }
        }
        Outcome::InjuryClass { class } => {
            let p = model
                .predict_condition(c, c.pressure_mmhg.unwrap_or(0.0))?
                .infarct_probability;
            let ok = match class {
                InjuryClass::Benign => p < 0.5,
                InjuryClass::Injured => p >= 0.5,
                InjuryClass::Partial => (PARTIAL_BAND[0]..=PARTIAL_BAND[1]).contains(&p),
            };
            (
                Some(p),
                format!("p = {p:.3}"),
                class.name().to_string(),
                if ok {
                    Verdict::Agrees
                } else {
                    Verdict::Disagrees
                },
            )
        }
        Outcome::ToleratedPressureRatio { lo, hi } => {
            let intermittent = model.tolerated_pressure_mmhg(c)?;
            let continuous = model.tolerated_pressure_mmhg(&c.continuous())?;
            let observed = format!("ratio {lo:.2}-{hi:.2}");
            match (intermittent, continuous) {
                (Some(pi), Some(pc)) if pc > 0.0 => {
                    let r = pi / pc;
                    (
                        Some(r),
                        format!("ratio {r:.3} ({pi:.1} / {pc:.1} mmHg)"),
                        observed,
                        if (lo..=hi).contains(&r) {
                            Verdict::Agrees
                        } else {
                            Verdict::Disagrees
                        },
                    )
                }
                _ => (
                    None,
                    format!("no p >= 0.5 up to {TOLERANCE_SEARCH_MAX_MMHG} mmHg"),
                    observed,
                    Verdict::Disagrees,
                ),
            }
        }
    };
    Ok(ValidationRow {
        model,
        study_id: sc.study.id.clone(),
        condition_id: c.id.clone(),
        species: sc.study.species.clone(),
        calibration,
        predicted,
        predicted_text,
        observed_text,
        verdict,
    })
}

/// Every model on every condition of `studies`, model by model.
pub fn validation_table_of(studies: &Studies) -> Result<Vec<ValidationRow>> {
    let mut rows = Vec::new();
    for model in HarmModel::ALL {
        for sc in studies.conditions() {
            rows.push(score(model, sc)?);
        }
    }
    Ok(rows)
}

/// The validation table on the bundled studies ([`Studies::bundled`]).
pub fn validation_table() -> Result<Vec<ValidationRow>> {
    validation_table_of(&Studies::bundled()?)
}

/// The validation table as Markdown: one row per model and condition, and a
/// summary of agreements in calibration and in validation per model.
pub fn render_validation_markdown(rows: &[ValidationRow]) -> String {
    let mut s = String::new();
    s.push_str("| model | condition | species | set | prediction | published | verdict |\n");
    s.push_str("|---|---|---|---|---|---|---|\n");
    for r in rows {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} |",
            r.model.name(),
            r.condition_id,
            r.species,
            if r.calibration {
                "calibration"
            } else {
                "validation"
            },
            r.predicted_text,
            r.observed_text,
            r.verdict.name()
        );
    }
    s.push('\n');
    s.push_str("| model | calibration: agrees / scored | validation: agrees / scored | validation: n/a |\n");
    s.push_str("|---|---|---|---|\n");
    for model in HarmModel::ALL {
        let count = |cal: bool, v: Verdict| {
            rows.iter()
                .filter(|r| r.model == model && r.calibration == cal && r.verdict == v)
                .count()
        };
        let scored = |cal: bool| count(cal, Verdict::Agrees) + count(cal, Verdict::Disagrees);
        let _ = writeln!(
            s,
            "| {} | {} / {} | {} / {} | {} |",
            model.name(),
            count(true, Verdict::Agrees),
            scored(true),
            count(false, Verdict::Agrees),
            scored(false),
            count(false, Verdict::NotApplicable)
        );
    }
    s
}

/// The studies as a Markdown table: condition, species, pressure, time,
/// MAP (and whether inferred), schedule, outcome, verification.
pub fn render_studies_markdown(studies: &Studies) -> String {
    let mut s = String::new();
    s.push_str("| study | condition | species | pressure (mmHg) | retraction (min) | MAP (mmHg) | schedule | outcome | verified |\n");
    s.push_str("|---|---|---|---|---|---|---|---|---|\n");
    for sc in studies.conditions() {
        let c = sc.condition;
        let pressure = c
            .pressure_mmhg
            .map_or_else(|| "sought".to_string(), |p| format!("{p}"));
        let map = match c.mean_arterial_source {
            MeanArterialSource::Reported => format!("{}", c.mean_arterial_mmhg),
            MeanArterialSource::Inferred => format!("{} (inferred)", c.mean_arterial_mmhg),
        };
        let schedule = c.intermittent.map_or_else(
            || "continuous".to_string(),
            |i| format!("{} on / {} off (inferred)", i.on_min, i.off_min),
        );
        let outcome = match c.outcome {
            Outcome::InfarctFraction { k, n } => format!("infarct {k} of {n}"),
            Outcome::FlowFraction { lo, hi } if lo == hi => format!("flow {lo:.2}"),
            Outcome::FlowFraction { lo, hi } => format!("flow {lo:.2}-{hi:.2}"),
            Outcome::InjuryClass { class } => class.name().to_string(),
            Outcome::ToleratedPressureRatio { lo, hi } => {
                format!("tolerated ratio {lo:.2}-{hi:.2}")
            }
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            sc.study.id,
            c.id,
            sc.study.species,
            pressure,
            c.duration_min,
            map,
            schedule,
            outcome,
            c.verified.name()
        );
    }
    s
}

/// Sensitivity to the inferred MAPs, as Markdown: the cats' 50 mmHg arm
/// (injury probability) and the dogs' tolerated-pressure ratio under each
/// model with the MAP filled at 50, 75, 100 and 125 mmHg instead of the
/// file's value. Not part of the verdicts.
pub fn render_sensitivity_markdown(studies: &Studies) -> Result<String> {
    const MAPS_MMHG: [f64; 4] = [50.0, 75.0, 100.0, 125.0];
    let mut s = String::new();
    s.push_str("| model | quantity | MAP 50 | MAP 75 | MAP 100 | MAP 125 |\n");
    s.push_str("|---|---|---|---|---|---|\n");
    let cat = studies.condition("hn1994-50mmhg-30min")?.condition;
    let dog = studies
        .condition("y1983-intermittent-over-continuous")?
        .condition;
    for model in HarmModel::ALL {
        let mut cells = Vec::new();
        for map in MAPS_MMHG {
            let c = Condition {
                mean_arterial_mmhg: map,
                ..cat.clone()
            };
            let p = model.predict_condition(&c, 50.0)?.infarct_probability;
            cells.push(format!("{p:.3}"));
        }
        let _ = writeln!(
            s,
            "| {} | p, cats 50 mmHg 30 min | {} |",
            model.name(),
            cells.join(" | ")
        );
        let mut cells = Vec::new();
        for map in MAPS_MMHG {
            let c = Condition {
                mean_arterial_mmhg: map,
                ..dog.clone()
            };
            let i = model.tolerated_pressure_mmhg(&c)?;
            let k = model.tolerated_pressure_mmhg(&c.continuous())?;
            cells.push(match (i, k) {
                (Some(i), Some(k)) if k > 0.0 => format!("{:.3}", i / k),
                _ => "none".into(),
            });
        }
        let _ = writeln!(
            s,
            "| {} | tolerated ratio, dogs 5 on / 1 off | {} |",
            model.name(),
            cells.join(" | ")
        );
    }
    Ok(s)
}

/// The generated blocks of `docs/harm_models.md`, between their markers.
pub fn render_page_blocks() -> Result<[(&'static str, String); 3]> {
    let studies = Studies::bundled()?;
    Ok([
        ("studies", render_studies_markdown(&studies)),
        (
            "validation",
            render_validation_markdown(&validation_table_of(&studies)?),
        ),
        ("sensitivity", render_sensitivity_markdown(&studies)?),
    ])
}

/// `text` with the block `name` (between `<!-- name:start -->` and
/// `<!-- name:end -->`) replaced by `body`; `None` if a marker is missing.
pub fn replace_block(text: &str, name: &str, body: &str) -> Option<String> {
    let start = format!("<!-- {name}:start -->\n");
    let end = format!("<!-- {name}:end -->");
    let a = text.find(&start)? + start.len();
    let b = a + text[a..].find(&end)?;
    Some(format!("{}{}{}", &text[..a], body, &text[b..]))
}

/// The block `name` of `text`, between its markers.
pub fn block<'a>(text: &'a str, name: &str) -> Option<&'a str> {
    let start = format!("<!-- {name}:start -->\n");
    let end = format!("<!-- {name}:end -->");
    let a = text.find(&start)? + start.len();
    let b = a + text[a..].find(&end)?;
    Some(&text[a..b])
}

// ------------------------------------------------- probabilities of a dose

impl PressureDoseParams {
    /// The infarct probability of a dose `dose_mmhg_min` (mmHg min,
    /// [`PressureDoseParams::dose_mmhg_min`]): the model's log-logistic.
    pub fn infarct_probability(&self, dose_mmhg_min: f64) -> f64 {
        log_logistic(dose_mmhg_min, self.dose_50_mmhg_min, self.steepness)
    }
}

impl LahaParams {
    /// The infarct probability of an exposure `exposure_min` (min,
    /// [`LahaParams::exposure_min`]): the model's log-logistic.
    pub fn infarct_probability(&self, exposure_min: f64) -> f64 {
        log_logistic(exposure_min, self.exposure_50_min, self.steepness)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn studies() -> Studies {
        Studies::bundled().expect("the bundled studies load")
    }

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs().max(1e-300)
    }

    #[test]
    fn bundled_studies_load_and_match_the_file() {
        let s = studies();
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(STUDIES_FILE);
        assert_eq!(Studies::load(&path).unwrap(), s);
        assert!(s.conditions().len() >= 12);
        for id in PERFUSION_CALIBRATION.iter().chain(DOSE_CALIBRATION.iter()) {
            s.condition(id).unwrap();
        }
    }

    #[test]
    fn fits_are_re_derived() {
        let s = studies();
        let q = PressureDoseParams::fit(&s, PRESSURE_DOSE_THRESHOLD_MMHG).unwrap();
        println!("pressure-dose fit: {q:?}");
        assert!(
            rel(q.dose_50_mmhg_min, PRESSURE_DOSE_D50_MMHG_MIN) < 1e-9,
            "{q:?}"
        );
        assert!(rel(q.steepness, PRESSURE_DOSE_STEEPNESS) < 1e-9, "{q:?}");
        let l = LahaParams::fit(&s, LAHA_PERFUSION_FLOOR_MMHG).unwrap();
        println!("laha fit: {l:?}");
        assert!(rel(l.exposure_50_min, LAHA_E50_MIN) < 1e-9, "{l:?}");
        assert!(rel(l.steepness, LAHA_STEEPNESS) < 1e-9, "{l:?}");
    }

    /// The fit is a maximum: the log-likelihood's gradient vanishes there.
    #[test]
    fn fit_is_a_stationary_point_of_the_likelihood() {
        let pts = [(300.0, 1, 6), (450.0, 5, 6), (600.0, 6, 6)];
        let (x50, k) = fit_log_logistic(&pts).unwrap();
        let (mut g0, mut g1) = (0.0, 0.0);
        for (x, kk, n) in pts {
            let p = log_logistic(x, x50, k);
            g0 += kk as f64 - n as f64 * p;
            g1 += (kk as f64 - n as f64 * p) * f64::ln(x);
        }
        assert!(g0.abs() < 1e-9 && g1.abs() < 1e-8, "{g0} {g1}");
        // Separable counts have no finite maximum: an error, not a panic.
        assert!(fit_log_logistic(&[(1.0, 0, 6), (2.0, 6, 6)]).is_err());
        assert!(fit_log_logistic(&[(-1.0, 0, 6)]).is_err());
    }

    #[test]
    fn perfusion_wrapper_reproduces_ischaemia_exactly() {
        let s = studies();
        for sc in s.conditions() {
            let c = sc.condition;
            let Some(p) = c.pressure_mmhg else { continue };
            let sched = c.schedule_pa(p);
            let params = IschaemiaParams {
                mean_arterial_mmhg: c.mean_arterial_mmhg,
                ..IschaemiaParams::default()
            };
            let mut state = IschaemiaState::new();
            for &x in &sched {
                state.advance(&params, x, STUDY_STEP_S);
            }
            let got = HarmModel::Perfusion
                .predict(&sched, c.mean_arterial_mmhg, STUDY_STEP_S)
                .unwrap();
            assert_eq!(got.infarct_probability, state.infarct_probability(&params));
            // The flow is the mean over the retracted steps: equal to the
            // constant flow up to the rounding of the sum.
            let f = got.flow_fraction.unwrap();
            assert!(rel(f, flow_fraction(&params, sched[0])) < 1e-12, "{f}");
        }
        // The module's own figures: 15 min at MAP 50, 1/6 and 5/6.
        let p = |mmhg: f64| {
            HarmModel::Perfusion
                .predict(&vec![mmhg * PA_PER_MMHG; 900], 50.0, 1.0)
                .unwrap()
                .infarct_probability
        };
        assert!((p(20.0) - 1.0 / 6.0).abs() < 2e-3, "{}", p(20.0));
        assert!((p(30.0) - 5.0 / 6.0).abs() < 2e-3, "{}", p(30.0));
        assert!((p(40.0) - 0.951).abs() < 2e-3, "{}", p(40.0));
    }

    #[test]
    fn every_model_agrees_with_its_infarct_calibration_arms() {
        // Two constants for three arms: the binomial rule, not an exact fit.
        let s = studies();
        for model in HarmModel::ALL {
            for id in DOSE_CALIBRATION {
                let row = score(model, s.condition(id).unwrap()).unwrap();
                assert!(row.calibration);
                assert_eq!(row.verdict, Verdict::Agrees, "{} on {id}", model.name());
            }
        }
        // Near the counts: 1/6, 5/6, 6/6 within 0.2 (six animals an arm).
        for model in [HarmModel::PressureDose, HarmModel::Laha] {
            for (p, want) in [(20.0, 1.0 / 6.0), (30.0, 5.0 / 6.0), (40.0, 1.0)] {
                let got = model
                    .predict(&vec![p * PA_PER_MMHG; 900], 50.0, 1.0)
                    .unwrap()
                    .infarct_probability;
                assert!((got - want).abs() < 0.2, "{} at {p}: {got}", model.name());
            }
        }
    }

    #[test]
    fn step_size_does_not_change_the_dose_models() {
        for model in HarmModel::ALL {
            let fine = model
                .predict(&vec![30.0 * PA_PER_MMHG; 9000], 50.0, 0.1)
                .unwrap();
            let coarse = model
                .predict(&[30.0 * PA_PER_MMHG; 15], 50.0, 60.0)
                .unwrap();
            assert!(
                (fine.infarct_probability - coarse.infarct_probability).abs() < 1e-9,
                "{}",
                model.name()
            );
        }
    }

    #[test]
    fn intermittent_schedule_has_the_stated_shape() {
        let s = studies();
        let c = s
            .condition("y1983-intermittent-over-continuous")
            .unwrap()
            .condition;
        let sched = c.schedule_pa(20.0);
        let on = sched.iter().filter(|&&p| p > 0.0).count();
        assert_eq!(on, 3600);
        assert_eq!(sched.len(), 3600 + 11 * 60);
        assert_eq!(c.continuous().schedule_pa(20.0).len(), 3600);
    }

    #[test]
    fn bad_inputs_are_errors_not_panics() {
        for model in HarmModel::ALL {
            assert!(model.predict(&[1.0], 50.0, 0.0).is_err());
            assert!(model.predict(&[1.0], f64::NAN, 1.0).is_err());
            let e = model.predict(&[1.0, f64::NAN], 50.0, 1.0).unwrap_err();
            assert!(e.to_string().contains("pressure_pa[1]"), "{e}");
            assert_eq!(
                model.predict(&[], 50.0, 1.0).unwrap().infarct_probability,
                0.0
            );
            assert!(model.predict(&[-5.0, 1e7], 50.0, 1.0).is_ok());
        }
        assert!(HarmModel::from_name("nope").is_err());
        for m in HarmModel::ALL {
            assert_eq!(HarmModel::from_name(m.name()).unwrap(), m);
        }
    }

    #[test]
    fn loader_rejects_bad_values_naming_file_field_and_value() {
        let cases = [
            (
                "pressure_mmhg = 20.0",
                "pressure_mmhg = -3.0",
                "pressure_mmhg",
                "-3",
            ),
            (
                "duration_min = 15.0",
                "duration_min = nan",
                "duration_min",
                "NaN",
            ),
            ("k = 1, n = 6", "k = 7, n = 6", "outcome.k", "7"),
            (
                "mean_arterial_mmhg = 50.0",
                "mean_arterial_mmhg = 0.0",
                "mean_arterial_mmhg",
                "0",
            ),
            (
                "verified = \"abstract\"",
                "verified = \"maybe\"",
                "verified",
                "maybe",
            ),
            (
                "lo = 1.3333, hi = 2.5",
                "lo = 3.0, hi = 2.5",
                "outcome.hi",
                "2.5",
            ),
            ("on_min = 5.0", "on_min = 0.0", "intermittent.on_min", "0"),
        ];
        for (from, to, field, value) in cases {
            let text = BUNDLED_STUDIES.replacen(from, to, 1);
            assert_ne!(text, BUNDLED_STUDIES, "{from}");
            let e = Studies::parse(&text, "studies.toml")
                .unwrap_err()
                .to_string();
            assert!(e.contains("studies.toml"), "{e}");
            assert!(e.contains(field), "{field}: {e}");
            assert!(e.contains(value), "{value}: {e}");
        }
        let long = BUNDLED_STUDIES.replacen("off_min = 1.0", "off_min = 1000.0", 1);
        let e = Studies::parse(&long, "studies.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("intermittent.off_min") && e.contains("1000"),
            "{e}"
        );
        let dup = BUNDLED_STUDIES.replacen(
            "id = \"rd1985-30mmhg-15min\"",
            "id = \"rd1985-20mmhg-15min\"",
            1,
        );
        let e = Studies::parse(&dup, "studies.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("duplicate") && e.contains("rd1985-20mmhg-15min"),
            "{e}"
        );
        let e = Studies::load(Path::new("/nonexistent/harm.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("/nonexistent/harm.toml"), "{e}");
    }

    /// Random byte mutations of the studies' file never panic the loader,
    /// and a file that still loads scores without panicking.
    #[test]
    fn fuzz_mutations_never_panic() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(40);
        let base = BUNDLED_STUDIES.as_bytes();
        let alphabet = b"0123456789.-+eE=\"[]{},\n #_abcnfi";
        let mut loaded = 0;
        for i in 0..3000 {
            let mut bytes = base.to_vec();
            for _ in 0..rng.random_range(1..6) {
                let at = rng.random_range(0..bytes.len());
                let c = alphabet[rng.random_range(0..alphabet.len())];
                match rng.random_range(0..3) {
                    0 => bytes[at] = c,
                    1 => {
                        bytes.remove(at);
                    }
                    _ => bytes.insert(at, c),
                }
            }
            let text = String::from_utf8_lossy(&bytes);
            if let Ok(s) = Studies::parse(&text, "fuzz.toml") {
                loaded += 1;
                // Scoring is slow (ratio searches); score a sample.
                if i % 100 == 0 {
                    let _ = validation_table_of(&s);
                }
            }
        }
        println!("{loaded} of 3000 mutants still loaded");
    }

    #[test]
    fn validation_table_covers_every_model_and_condition() {
        let s = studies();
        let rows = validation_table_of(&s).unwrap();
        assert_eq!(rows.len(), 3 * s.conditions().len());
        for r in &rows {
            assert_eq!(
                r.calibration,
                r.model.calibration().contains(&r.condition_id.as_str())
            );
            if let Some(v) = r.predicted {
                assert!(v.is_finite());
            }
        }
        println!("{}", render_validation_markdown(&rows));
    }

    #[test]
    fn page_tables_are_the_rendered_ones() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/harm_models.md");
        let page = std::fs::read_to_string(&path).expect("docs/harm_models.md");
        for (name, body) in render_page_blocks().unwrap() {
            let got = block(&page, name).unwrap_or_else(|| panic!("block {name} missing"));
            assert!(
                got == body,
                "docs/harm_models.md block `{name}` differs from the rendered one: run \
                 `cargo test --release --no-default-features --lib ischaemia::models -- --ignored write_page`"
            );
        }
    }

    /// Writes the generated blocks into `docs/harm_models.md`.
    #[test]
    #[ignore]
    fn write_page() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/harm_models.md");
        let mut page = std::fs::read_to_string(&path).expect("docs/harm_models.md");
        for (name, body) in render_page_blocks().unwrap() {
            page = replace_block(&page, name, &body).unwrap_or_else(|| panic!("markers of {name}"));
        }
        std::fs::write(&path, page).unwrap();
    }
}
