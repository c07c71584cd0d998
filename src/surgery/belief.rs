//! A release planner with a belief over the patient's hidden tolerance
//! (the `surgery-v2` suite's `belief-planner` yardstick).
//!
//! The suite hides a sensitivity `s` per patient (the factor on the
//! blade's pressure every harm model and the criterion read, log-uniform
//! on `[1 / sqrt(r), sqrt(r)]`) and shows a flow monitor: once a period,
//! the relative flow under the blade at the sensitivity-scaled pressure,
//! with relative noise. [`Belief`] is a discretised posterior over `s`:
//! its prior is the suite's log-uniform draw (uniform weights on a grid
//! uniform in `ln s`), and each reading multiplies it by the reading's
//! likelihood under each grid value (the perfusion model's flow law at the
//! sensed pressure times `s`, [`crate::ischaemia::flow_fraction`], with the
//! monitor's noise model). [`BeliefPlanner`] holds the blade where the
//! tuned hold does and, for each grid value, keeps the criterion's timer
//! (the current stretch of perfusion under the threshold were that the
//! patient's sensitivity); when the posterior probability that the
//! stretch passes the patient's limit (uniform on the spec's range)
//! within `lookahead_s` exceeds `risk_threshold`, it releases: it backs
//! the pressure off until the perfusion is over the threshold for all but
//! `risk_threshold / 2` of the posterior, and returns to the hold once the
//! risk is under the threshold again.

use serde::{Deserialize, Serialize};

use super::{SurgeryController, SurgeryObs, SurgerySpec};
use crate::error::{Error, Result};
use crate::ischaemia::{flow_fraction, IschaemiaParams};
use crate::task::LiteratureSpec;
use crate::tissue::PA_PER_MMHG;

/// Grid points of the belief (uniform in `ln s` over the prior's range).
/// 64 (modelling choice: neighbours 3.2% apart at the suite's spread 7.5,
/// finer than the monitor resolves).
pub const BELIEF_GRID: usize = 64;

/// The absolute floor of a reading's standard deviation, flow over normal.
/// 0.01 (modelling choice: keeps a reading of 0 against a predicted small
/// flow finite).
pub const FLOW_SD_FLOOR: f64 = 0.01;

/// A discretised posterior over the patient's sensitivity.
#[derive(Clone, Debug, PartialEq)]
pub struct Belief {
    /// The grid's sensitivities (dimensionless), increasing.
    pub s: Vec<f64>,
    /// Log-weights (unnormalised).
    log_w: Vec<f64>,
}

impl Belief {
    /// The prior of a suite of tolerance spread `spread` (the ratio of
    /// the most to the least sensitive patient): log-uniform on
    /// `[1 / sqrt(spread), sqrt(spread)]`, `n` grid points (at least 1).
    pub fn prior(spread: f64, n: usize) -> Self {
        let n = n.max(1);
        let half = 0.5 * spread.max(1.0).ln();
        let s = (0..n)
            .map(|k| {
                let u = if n == 1 {
                    0.5
                } else {
                    k as f64 / (n - 1) as f64
                };
                (half * (2.0 * u - 1.0)).exp()
            })
            .collect();
        Self {
            s,
            log_w: vec![0.0; n],
        }
    }

    /// The normalised weights, summing to 1.
    pub fn weights(&self) -> Vec<f64> {
        let m = self.log_w.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let w: Vec<f64> = self.log_w.iter().map(|l| (l - m).exp()).collect();
        let total: f64 = w.iter().sum();
        w.iter().map(|v| v / total).collect()
    }

    /// Update on a flow reading `reading` (flow over normal) taken at the
    /// sensed pressure `sensed_pa` (Pa) and mean arterial pressure
    /// `mean_arterial_mmhg` (mmHg): the reading is the flow of
    /// [`crate::ischaemia::flow_fraction`] at `s` times the true pressure
    /// times `1 + e`, `e` normal of deviation `noise_sd`; the sensed
    /// pressure's error, up to `pressure_error_pa` (Pa), widens each grid
    /// value's deviation by half the flow's range over that error, and
    /// [`FLOW_SD_FLOOR`] bounds it below. The truncation of the noise is
    /// not used (a reading just outside it under a slightly wrong
    /// pressure would rule the true value out).
    pub fn update_flow(
        &mut self,
        reading: f64,
        sensed_pa: f64,
        mean_arterial_mmhg: f64,
        noise_sd: f64,
        pressure_error_pa: f64,
    ) {
        if !(reading.is_finite() && sensed_pa.is_finite() && mean_arterial_mmhg.is_finite()) {
            return;
        }
        let params = IschaemiaParams {
            mean_arterial_mmhg,
            ..IschaemiaParams::default()
        };
        let p = sensed_pa.max(0.0);
        for (s, lw) in self.s.iter().zip(self.log_w.iter_mut()) {
            let f = flow_fraction(&params, s * p);
            let hi = flow_fraction(&params, s * (p - pressure_error_pa).max(0.0));
            let lo = flow_fraction(&params, s * (p + pressure_error_pa));
            let sd = ((noise_sd * f).powi(2) + (0.5 * (hi - lo)).powi(2))
                .sqrt()
                .max(FLOW_SD_FLOOR);
            let z = (reading - f) / sd;
            *lw += -0.5 * z * z - sd.ln();
        }
        // Keep the log-weights bounded (only differences matter).
        let m = self.log_w.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if m.is_finite() {
            self.log_w.iter_mut().for_each(|l| *l -= m);
        }
    }

    /// The posterior mean of `ln s`.
    pub fn mean_ln(&self) -> f64 {
        self.weights()
            .iter()
            .zip(&self.s)
            .map(|(w, s)| w * s.ln())
            .sum()
    }

    /// The posterior standard deviation of `ln s` (the prior's is
    /// `ln(spread) / sqrt(12)`, 0.58 at 7.5).
    pub fn sd_ln(&self) -> f64 {
        let m = self.mean_ln();
        self.weights()
            .iter()
            .zip(&self.s)
            .map(|(w, s)| w * (s.ln() - m).powi(2))
            .sum::<f64>()
            .sqrt()
    }

    /// The posterior probability that `s` lies within a factor `factor`
    /// (at least 1) of `s_true`.
    pub fn mass_near(&self, s_true: f64, factor: f64) -> f64 {
        let f = factor.max(1.0);
        self.weights()
            .iter()
            .zip(&self.s)
            .filter(|(_, s)| **s >= s_true / f && **s <= s_true * f)
            .map(|(w, _)| w)
            .sum()
    }

    /// The smallest grid sensitivity whose posterior probability of being
    /// at least as large as the truth is at least `q` (the `q`-quantile).
    pub fn quantile(&self, q: f64) -> f64 {
        let mut acc = 0.0;
        for (w, s) in self.weights().iter().zip(&self.s) {
            acc += w;
            if acc >= q {
                return *s;
            }
        }
        *self.s.last().expect("a grid of at least one point")
    }
}

/// The belief planner's free parameters (tuned on the training patients by
/// [`BELIEF_RISK_THRESHOLDS`] x [`BELIEF_LOOKAHEADS_S`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BeliefParams {
    /// The posterior probability of an infarct by the criterion within the
    /// look-ahead above which the planner releases, in `(0, 1]` (1: never
    /// releases, the hold).
    pub risk_threshold: f64,
    /// How far ahead the risk looks, s, at least 0.
    pub lookahead_s: f64,
}

/// The risk thresholds the tuning searches (1: the hold).
pub const BELIEF_RISK_THRESHOLDS: [f64; 6] = [0.01, 0.03, 0.1, 0.3, 0.6, 1.0];

/// The look-aheads the tuning searches, s.
pub const BELIEF_LOOKAHEADS_S: [f64; 6] = [0.0, 60.0, 120.0, 240.0, 360.0, 480.0];

/// The extra perfusion a release keeps over the criterion's threshold,
/// mmHg. 2 (modelling choice: the sensed pressure's error at the suite's
/// sensor bound is 1.6 mmHg).
pub const RELEASE_MARGIN_MMHG: f64 = 2.0;

impl BeliefParams {
    /// Check both fields; errors name them as `belief_planner.<field>`.
    pub fn validate(&self) -> Result<()> {
        let r = self.risk_threshold;
        if !(r.is_finite() && r > 0.0 && r <= 1.0) {
            return Err(Error::invalid(
                "belief_planner.risk_threshold",
                r,
                "must be a probability in (0, 1] (1: never release)",
            ));
        }
        let l = self.lookahead_s;
        if !(l.is_finite() && (0.0..=86_400.0).contains(&l)) {
            return Err(Error::invalid(
                "belief_planner.lookahead_s",
                l,
                "must be a finite time from 0 to 86400 s",
            ));
        }
        Ok(())
    }
}

/// The release planner with a belief over the hidden sensitivity (module
/// docs).
#[derive(Clone, Debug)]
pub struct BeliefPlanner {
    /// Its free parameters.
    pub params: BeliefParams,
    /// The hold position it keeps when it does not release, m (the tuned
    /// hold's).
    pub hold_m: f64,
    /// The belief over the sensitivity.
    pub belief: Belief,
    prior: Belief,
    literature: LiteratureSpec,
    pressure_error_pa: f64,
    rpp_threshold_mmhg: f64,
    rpp_duration_s: [f64; 2],
    /// Per grid value: the current and the longest stretch of perfusion
    /// under the threshold, s.
    timers_s: Vec<[f64; 2]>,
    previous: Option<SurgeryObs>,
    releasing: bool,
    /// Flow readings used so far.
    pub readings: usize,
}

impl BeliefPlanner {
    /// The planner for `spec` (a spec with the literature's hidden state),
    /// holding at `hold_m` (m), on a blade of area `area_m2` (m^2, the
    /// sensed force's pressure); an error names a bad parameter.
    pub fn new(
        spec: &SurgerySpec,
        area_m2: f64,
        hold_m: f64,
        params: BeliefParams,
    ) -> Result<Self> {
        params.validate()?;
        let Some(literature) = spec.literature else {
            return Err(Error::invalid(
                "--controller",
                "belief-planner",
                "needs a task with the literature's hidden state (the `surgery-v2` suite)",
            ));
        };
        if !(hold_m.is_finite() && hold_m >= 0.0) {
            return Err(Error::invalid(
                "hold_m",
                hold_m,
                "must be a finite position, at least 0 m",
            ));
        }
        let prior = Belief::prior(literature.tolerance_spread, BELIEF_GRID);
        Ok(Self {
            params,
            hold_m,
            belief: prior.clone(),
            timers_s: vec![[0.0; 2]; prior.s.len()],
            prior,
            pressure_error_pa: literature.force_error_bound_n() / area_m2.max(f64::MIN_POSITIVE),
            literature,
            rpp_threshold_mmhg: spec.rpp_threshold_mmhg,
            rpp_duration_s: spec.rpp_duration_s,
            previous: None,
            releasing: false,
            readings: 0,
        })
    }

    /// The probability that the patient's limit (uniform on the spec's
    /// range) is at most `t_s`.
    fn limit_cdf(&self, t_s: f64) -> f64 {
        let [a, b] = self.rpp_duration_s;
        if b <= a {
            return if t_s >= a { 1.0 } else { 0.0 };
        }
        ((t_s - a) / (b - a)).clamp(0.0, 1.0)
    }

    /// The posterior probability of a new infarct by the criterion within
    /// the look-ahead if the perfusion stays as it is: per grid value whose
    /// perfusion is under the threshold now, the chance that the limit lies
    /// past the longest stretch so far but within the current stretch plus
    /// the look-ahead (a grid value whose perfusion is over it adds
    /// nothing: no stretch runs).
    pub fn risk(&self) -> f64 {
        self.belief
            .weights()
            .iter()
            .zip(&self.timers_s)
            .map(|(w, [current, longest])| {
                if *current <= 0.0 {
                    return 0.0;
                }
                let done = self.limit_cdf(*longest);
                if done >= 1.0 {
                    return 0.0;
                }
                let ahead = self.limit_cdf(current + self.params.lookahead_s);
                w * ((ahead - done) / (1.0 - done)).max(0.0)
            })
            .sum()
    }

    /// Whether it is releasing now.
    pub fn releasing(&self) -> bool {
        self.releasing
    }
}

impl SurgeryController for BeliefPlanner {
    fn reset(&mut self) {
        self.belief = self.prior.clone();
        self.timers_s.iter_mut().for_each(|t| *t = [0.0; 2]);
        self.previous = None;
        self.releasing = false;
        self.readings = 0;
    }

    fn act(&mut self, o: &SurgeryObs) -> f64 {
        if let Some(prev) = self.previous {
            // The step just taken: the books advanced it at the previous
            // step's mean arterial pressure and the pressure now sensed.
            let map = prev.mean_arterial_mmhg;
            let dt = (o.t_s - prev.t_s).max(0.0);
            let p_mmhg = o.pressure_pa.max(0.0) / PA_PER_MMHG;
            for (s, t) in self.belief.s.iter().zip(self.timers_s.iter_mut()) {
                if map - s * p_mmhg < self.rpp_threshold_mmhg {
                    t[0] += dt;
                    t[1] = t[1].max(t[0]);
                } else {
                    t[0] = 0.0;
                }
            }
            let period = self.literature.flow_sample_s;
            if let (Some(r), true) = (o.flow_fraction, period > 0.0) {
                let k = |t: f64| ((t + 1e-6) / period).floor();
                if k(o.t_s) > k(prev.t_s) {
                    self.belief.update_flow(
                        r,
                        o.pressure_pa,
                        map,
                        self.literature.flow_noise_sd,
                        self.pressure_error_pa,
                    );
                    self.readings += 1;
                }
            }
        }
        self.previous = Some(*o);
        let threshold = self.params.risk_threshold;
        let risk = if threshold < 1.0 { self.risk() } else { 0.0 };
        self.releasing = risk > threshold;
        let hold = (0.5 * (self.hold_m - o.x_m)).clamp(-o.v_max_m_s, o.v_max_m_s);
        if !self.releasing {
            return hold;
        }
        // Release: the pressure under which all but `threshold / 2` of the
        // posterior has its perfusion over the threshold (and the margin).
        let s_q = self.belief.quantile(1.0 - 0.5 * threshold);
        let cap_pa =
            ((o.mean_arterial_mmhg - self.rpp_threshold_mmhg - RELEASE_MARGIN_MMHG).max(0.0) / s_q)
                * PA_PER_MMHG;
        if o.pressure_pa > cap_pa {
            // Back off in proportion, as the reactive rule does (1 mm per
            // 10 mmHg over).
            let back = (o.pressure_pa - cap_pa) / PA_PER_MMHG * 1e-4 / o.ts_s;
            (-back).max(-o.v_max_m_s).min(hold)
        } else {
            hold.min(0.0)
        }
    }
}

/// The tuning's grid on `spec`'s kinematic model: each of
/// [`BELIEF_RISK_THRESHOLDS`] x [`BELIEF_LOOKAHEADS_S`] (thresholds outer;
/// the threshold 1, which never releases, once, look-ahead 0) with the hold `hold_m` (m), its mean `J` (s) over the training patients
/// `seeds` at harm weight `harm_weight_s` (s).
pub fn tune_grid(
    spec: &SurgerySpec,
    area_m2: f64,
    hold_m: f64,
    seeds: &[u64],
    harm_weight_s: f64,
) -> Result<Vec<(BeliefParams, f64)>> {
    let mut out = Vec::new();
    for risk_threshold in BELIEF_RISK_THRESHOLDS {
        for lookahead_s in BELIEF_LOOKAHEADS_S {
            if risk_threshold >= 1.0 && lookahead_s > 0.0 {
                continue;
            }
            let params = BeliefParams {
                risk_threshold,
                lookahead_s,
            };
            let planner = BeliefPlanner::new(spec, area_m2, hold_m, params)?;
            let j = super::par_map(spec, seeds, |e, &s| {
                super::run(e, &mut planner.clone(), s, harm_weight_s).j_s
            });
            out.push((params, j.iter().sum::<f64>() / j.len().max(1) as f64));
        }
    }
    Ok(out)
}

/// The grid's point of least mean `J` (the first of equals).
///
/// # Panics
/// If the grid is empty.
pub fn best_of(grid: &[(BeliefParams, f64)]) -> BeliefParams {
    let mut best = grid.first().expect("a grid of at least one point");
    for g in grid {
        if g.1 < best.1 {
            best = g;
        }
    }
    best.0
}
