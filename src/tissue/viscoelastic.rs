//! Quasi-linear viscoelasticity (Fung): the force is the hereditary integral of
//! the elastic force history against a Prony-series relaxation function,
//! `F(t) = integral_0^t g(t - s) dF_e/ds ds`,
//! `g(t) = g_inf + sum_k g_k exp(-t / tau_k)`, `g(0) = 1`.
//!
//! The integral is advanced recursively, one update per step at constant cost,
//! exactly when `F_e` is piecewise linear in time (the step's end points
//! joined by a straight line).

use serde::{Deserialize, Serialize};

/// Prony-series relaxation function with `g(0) = 1`, so `g_inf = 1 - sum g_k`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Prony {
    /// Relaxation amplitudes `g_k`, dimensionless, each in `(0, 1)`, summing below 1.
    pub g: Vec<f64>,
    /// Relaxation time constants `tau_k`, s, each positive.
    pub tau_s: Vec<f64>,
}

impl Prony {
    /// Miller & Chinzei's two-term series as commonly quoted: `g = [0.450, 0.365]`,
    /// `tau = [0.5, 50] s`. **Unverified** against the original paper
    /// as quoted; a plausible default, configurable.
    pub fn miller_chinzei() -> Self {
        Self {
            g: vec![0.450, 0.365],
            tau_s: vec![0.5, 50.0],
        }
    }

    /// Long-time fraction `g_inf = 1 - sum g_k`.
    pub fn g_inf(&self) -> f64 {
        1.0 - self.g.iter().sum::<f64>()
    }

    /// Relaxation function `g(t)` at `t` seconds.
    pub fn relaxation(&self, t_s: f64) -> f64 {
        self.g_inf()
            + self
                .g
                .iter()
                .zip(&self.tau_s)
                .map(|(g, tau)| g * (-t_s / tau).exp())
                .sum::<f64>()
    }
}

/// Memory of the hereditary integral: one internal force per Prony term.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct QlvState {
    /// Internal force of each Prony term, N.
    terms_n: Vec<f64>,
    /// Elastic force at the end of the previous update, N.
    last_elastic_n: f64,
}

impl QlvState {
    /// A relaxed state (no history) for `prony`.
    pub fn new(prony: &Prony) -> Self {
        Self {
            terms_n: vec![0.0; prony.g.len()],
            last_elastic_n: 0.0,
        }
    }

    /// Forget all history.
    pub fn reset(&mut self) {
        self.terms_n.iter_mut().for_each(|h| *h = 0.0);
        self.last_elastic_n = 0.0;
    }

    /// Advance by `dt_s` to a new elastic force `elastic_n` (reached linearly
    /// over the step) and return the viscoelastic force, N.
    pub fn advance(&mut self, prony: &Prony, elastic_n: f64, dt_s: f64) -> f64 {
        let delta = elastic_n - self.last_elastic_n;
        let mut total = prony.g_inf() * elastic_n;
        for ((h, g), tau) in self.terms_n.iter_mut().zip(&prony.g).zip(&prony.tau_s) {
            let decay = (-dt_s / tau).exp();
            // Exact integral of g_k exp(-(t-s)/tau) over a linear ramp of size `delta`.
            let ramp_gain = if dt_s > 0.0 {
                tau / dt_s * (1.0 - decay)
            } else {
                1.0
            };
            *h = decay * *h + g * delta * ramp_gain;
            total += *h;
        }
        self.last_elastic_n = elastic_n;
        total
    }
}
