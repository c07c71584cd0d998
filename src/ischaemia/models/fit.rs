//! The dose models' constants and their maximum-likelihood fits.

use super::*;
use crate::tissue::pa_to_mmhg;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};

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
pub(super) fn log_logistic(x: f64, x50: f64, k: f64) -> f64 {
    if x > 0.0 {
        1.0 / (1.0 + (x50 / x).powf(k))
    } else {
        0.0
    }
}

/// Fit a log-logistic on the infarct fractions of the conditions `ids`, the
/// dose of each from `dose(condition, pressure_mmhg)`.
pub(super) fn fit_on(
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
