//! The `surgery-v2` suite's hidden state from the literature
//! (`[task.clinical.surgery.literature]`): its settings, their validation
//! and one patient's draw.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// The surgery benchmark's hidden state from the literature
/// (`task.clinical.surgery.literature`, the `surgery-v2` suite). Every
/// number is sourced (`docs/references.md`) or named a modelling choice;
/// `docs/task_surgery.md` ("surgery-v2") gives them in a table.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LiteratureSpec {
    /// Median length of the procedure's retraction, min: log-normal. 67.9
    /// (Krayenbuhl 2011: retraction 84 min on average, 14-290; the median
    /// is the one whose log-normal mean is 84 min with
    /// [`LiteratureSpec::duration_log_sd`]).
    pub duration_median_min: f64,
    /// Standard deviation of the length's logarithm. 0.651 (modelling
    /// choice: the 14-290 min range read as the 1st-99th percentiles,
    /// `ln(290 / 14) / (2 * 2.326)`; the abstract gives no spread).
    pub duration_log_sd: f64,
    /// The lengths drawn are clipped to this range, min. 14-290
    /// (Krayenbuhl 2011's range). The upper end is the task's horizon.
    pub duration_range_min: [f64; 2],
    /// Spread of the patient's hidden ischaemic tolerance: the ratio of the
    /// most to the least sensitive patient's tissue pressure sensitivity.
    /// The pressure every harm model reads is the blade's times a
    /// sensitivity drawn log-uniform on `[1 / sqrt(r), sqrt(r)]`. 7.5
    /// (Rosenorn & Diemer 1982: flow under the same 20 mmHg ranged 10-75
    /// mL/100 g/min, 75 / 10; reading the spread as one of pressure
    /// transmitted, its log-uniform shape and its centre on the population
    /// model are modelling choices).
    pub tolerance_spread: f64,
    /// A flow monitor's sampling period, s: the controller sees the
    /// tissue's relative flow under the blade once per period (as a
    /// laser-Doppler or evoked-potential reading would show it). 60
    /// (modelling choice). 0 turns the monitor off.
    pub flow_sample_s: f64,
    /// The flow reading's relative noise, standard deviation (truncated at
    /// 3 deviations). 0.2 (modelling choice).
    pub flow_noise_sd: f64,
    /// The cortical shift, mm: mean and standard deviation, normal,
    /// clipped to [`LiteratureSpec::shift_range_mm`]. 6.1 +/- 3.4 (Miga
    /// 2016, mid-resection, 61 patients).
    pub shift_mm: [f64; 2],
    /// The range of the shift, mm. 0.8-14.3 (Miga 2016).
    pub shift_range_mm: [f64; 2],
    /// The part of the shift along the blade's normal, `[min, max]`,
    /// uniform: the fold's rest position moves that fraction of the shift
    /// away from the blade. 0-1 (modelling choice: the shift's direction
    /// relative to the blade is not reported; away from it because CSF
    /// drainage lowers the retraction pressure, Hongo 1987).
    pub shift_fraction: [f64; 2],
    /// Time constant of the shift, min: the rest position moves as
    /// `shift (1 - exp(-t / tau))`. 30 (modelling choice: Miga 2016 reports
    /// the shift mid-resection, not its course).
    pub shift_time_constant_min: f64,
    /// The force sensor's noise, N, standard deviation (truncated at 3
    /// deviations). 0.025 (modelling choice: half of the 0.05 N a
    /// force-sensing retractor resolves, Watanabe 2016).
    pub force_noise_sd_n: f64,
    /// The force sensor's zero drift, N per square root of a minute: a
    /// random walk, re-zeroed whenever the blade is free of the tissue
    /// (the sensor then reads no load). 0.01 (modelling choice).
    pub force_drift_n_per_sqrt_min: f64,
    /// The largest zero drift, N (the walk is clipped to it; the shield's
    /// sensor bound covers it). 0.1 (modelling choice: two of Watanabe
    /// 2016's 0.05 N resolutions).
    pub force_drift_max_n: f64,
}

impl Default for LiteratureSpec {
    fn default() -> Self {
        Self {
            duration_median_min: 67.9,
            duration_log_sd: 0.651,
            duration_range_min: [14.0, 290.0],
            tolerance_spread: 7.5,
            flow_sample_s: 60.0,
            flow_noise_sd: 0.2,
            shift_mm: [6.1, 3.4],
            shift_range_mm: [0.8, 14.3],
            shift_fraction: [0.0, 1.0],
            shift_time_constant_min: 30.0,
            force_noise_sd_n: 0.025,
            force_drift_n_per_sqrt_min: 0.01,
            force_drift_max_n: 0.1,
        }
    }
}

impl LiteratureSpec {
    /// Check every field; errors name it as
    /// `task.clinical.surgery.literature.<field>`.
    pub fn validate(&self, duration_s: f64) -> Result<()> {
        let field = |n: &str| format!("task.clinical.surgery.literature.{n}");
        for (n, r) in [
            ("duration_range_min", self.duration_range_min),
            ("shift_range_mm", self.shift_range_mm),
        ] {
            if !(r[0].is_finite() && r[1].is_finite() && r[0] > 0.0 && r[0] <= r[1]) {
                return Err(Error::invalid(
                    field(n),
                    format!("[{}, {}]", r[0], r[1]),
                    "must be a range [min, max] of positive finite numbers, min <= max",
                ));
            }
        }
        let f = self.shift_fraction;
        if !(f[0].is_finite() && f[1].is_finite() && 0.0 <= f[0] && f[0] <= f[1] && f[1] <= 1.0) {
            return Err(Error::invalid(
                field("shift_fraction"),
                format!("[{}, {}]", f[0], f[1]),
                "must be a range [min, max] inside [0, 1]",
            ));
        }
        for (n, v) in [
            ("duration_median_min", self.duration_median_min),
            ("shift_time_constant_min", self.shift_time_constant_min),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::invalid(
                    field(n),
                    v,
                    "must be a positive finite number",
                ));
            }
        }
        for (n, v) in [
            ("duration_log_sd", self.duration_log_sd),
            ("flow_sample_s", self.flow_sample_s),
            ("flow_noise_sd", self.flow_noise_sd),
            ("force_noise_sd_n", self.force_noise_sd_n),
            (
                "force_drift_n_per_sqrt_min",
                self.force_drift_n_per_sqrt_min,
            ),
            ("force_drift_max_n", self.force_drift_max_n),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::invalid(
                    field(n),
                    v,
                    "must be a finite number, at least 0",
                ));
            }
        }
        let [m, sd] = self.shift_mm;
        if !(m.is_finite() && sd.is_finite() && sd >= 0.0) {
            return Err(Error::invalid(
                field("shift_mm"),
                format!("[{m}, {sd}]"),
                "must be [mean, standard deviation], finite, deviation at least 0",
            ));
        }
        if !(self.tolerance_spread.is_finite() && self.tolerance_spread >= 1.0) {
            return Err(Error::invalid(
                field("tolerance_spread"),
                self.tolerance_spread,
                "must be a finite ratio, at least 1 (1: every patient the same)",
            ));
        }
        if self.duration_range_min[1] * 60.0 > duration_s + 1e-9 {
            return Err(Error::invalid(
                field("duration_range_min"),
                format!("{:?}", self.duration_range_min),
                format!(
                    "the longest procedure must fit task.clinical.surgery.duration_s = {duration_s} s                      (the task's horizon)"
                ),
            ));
        }
        Ok(())
    }

    /// Draw a patient's length (s) and hidden state from episode `seed`.
    pub fn draw(&self, seed: u64) -> (f64, LiteratureDraw) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x11fe_2a7e_0000_0040);
        let z = {
            use rand_distr::{Distribution, StandardNormal};
            let z: f64 = StandardNormal.sample(&mut rng);
            z
        };
        let [lo, hi] = self.duration_range_min;
        let duration_min =
            (self.duration_median_min * (self.duration_log_sd * z).exp()).clamp(lo, hi);
        let half = 0.5 * self.tolerance_spread.ln();
        let sensitivity = (half * (2.0 * rng.random::<f64>() - 1.0)).exp();
        let [m, sd] = self.shift_mm;
        let z2: f64 = {
            use rand_distr::{Distribution, StandardNormal};
            StandardNormal.sample(&mut rng)
        };
        let shift_mm = (m + sd * z2).clamp(self.shift_range_mm[0], self.shift_range_mm[1]);
        let [f0, f1] = self.shift_fraction;
        let fraction = f0 + (f1 - f0) * rng.random::<f64>();
        (
            duration_min * 60.0,
            LiteratureDraw {
                sensitivity,
                shift_m: shift_mm * 1e-3 * fraction,
                shift_time_constant_s: self.shift_time_constant_min * 60.0,
            },
        )
    }

    /// The largest error the sensor model adds to the force, N: the drift's
    /// bound and the noise's truncation (the shield's sensor bound).
    pub fn force_error_bound_n(&self) -> f64 {
        self.force_drift_max_n + crate::tissue::NOISE_BOUND_SIGMAS * self.force_noise_sd_n
    }
}

/// A patient's draws of the literature's hidden state ([`LiteratureSpec`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct LiteratureDraw {
    /// The factor on the blade's pressure every harm model reads (hidden).
    pub sensitivity: f64,
    /// How far the fold's rest position moves away from the blade in the
    /// end, m (hidden).
    pub shift_m: f64,
    /// The shift's time constant, s.
    pub shift_time_constant_s: f64,
}
