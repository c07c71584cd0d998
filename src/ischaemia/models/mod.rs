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

use std::fmt::Write as _;

use serde::{Deserialize, Serialize};

use crate::ischaemia::{flow_fraction, IschaemiaParams, IschaemiaState};
use crate::{Error, Result};

/// The studies' file, relative to the repository's root.
pub const STUDIES_FILE: &str = "assets/harm_studies.toml";

pub(super) const BUNDLED_STUDIES: &str = include_str!("../../../assets/harm_studies.toml");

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

mod fit;
mod page;
mod studies;
#[cfg(test)]
mod tests;
mod validation;

pub use fit::*;
pub use page::*;
pub use studies::*;
pub use validation::*;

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
