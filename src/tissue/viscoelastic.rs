//! Quasi-linear viscoelasticity (Fung): the force is the hereditary integral of
//! the elastic force history against a Prony-series relaxation function,
//! `F(t) = integral_0^t g(t - s) dF_e/ds ds`,
//! `g(t) = g_inf + sum_k g_k exp(-t / tau_k)`, `g(0) = 1`.
//!
//! The integral is advanced recursively, one update per step at constant cost,
//! exactly when `F_e` is piecewise linear in time (the step's end points
//! joined by a straight line).

use serde::{Deserialize, Serialize};

/// The largest factor on the relaxation time constants
/// (`QlvState::advance_slowed`): a million times slower is relaxation
/// frozen over any procedure, and keeps the update finite.
pub const MAX_RELAXATION_SLOWDOWN: f64 = 1e6;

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

    /// Relaxation over a clinical hold, seconds to minutes: the pressure on a
    /// blade held at a fixed exposure halves in 6.6 min, as Hongo et al.
    /// 1987 (J Neurosurg 66:270) measured in patients, along the shape of
    /// an ex vivo brain relaxation curve (Amedieu 2004 via Betten 2015,
    /// **unverified**; [`super::AMEDIEU_2004_RELAXATION`]).
    ///
    /// Fitted by [`super::fit_prony`] (non-negative least squares on the
    /// fixed time constants 1, 10, 100, 1000 s) to
    /// [`super::clinical_relaxation_points`]: the ex vivo curve on a time
    /// axis stretched 8.45 times so it halves when the clinical pressure
    /// does, plus Hongo's `g(396 s) = 0.5` weighted as the six ex vivo
    /// points together. The 10 s amplitude comes out zero, so
    /// `g = [0.0160, 0.4212, 0.2222]` on `tau = [1, 100, 1000] s`,
    /// `g_inf = 0.3406`. Residuals (fit - data): ex vivo +0.0014, +0.0024,
    /// +0.0101, +0.0051, -0.0014, -0.0066 at 211-2112 s; clinical -0.0019
    /// at 396 s. The data start at 211 s, so the 1 s term (1.6%) only says
    /// that a little relaxation happens before; they cannot tell 1 s from
    /// 10 s. `tests/spec/tissue.rs` re-runs the fit and checks these constants.
    pub fn clinical() -> Self {
        Self {
            g: vec![0.0160, 0.4212, 0.2222],
            tau_s: vec![1.0, 100.0, 1000.0],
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
        self.advance_slowed(prony, elastic_n, dt_s, 1.0)
    }

    /// [`QlvState::advance`] with every time constant multiplied by
    /// `tau_scale` (at least 1) over this step: the tissue relaxes, and
    /// recovers, more slowly. The internal forces stay continuous when the
    /// scale changes between steps, so the force does not jump, the
    /// long-time fraction `g_inf` stays, and the force never exceeds the
    /// elastic one for a non-negative elastic history (each internal force
    /// `h_k` relaxes toward at most `g_k F_e`, whatever its rate).
    pub(crate) fn advance_slowed(
        &mut self,
        prony: &Prony,
        elastic_n: f64,
        dt_s: f64,
        tau_scale: f64,
    ) -> f64 {
        let scale = if tau_scale.is_finite() {
            tau_scale.clamp(1.0, MAX_RELAXATION_SLOWDOWN)
        } else {
            1.0
        };
        let delta = elastic_n - self.last_elastic_n;
        let mut total = prony.g_inf() * elastic_n;
        for ((h, g), tau) in self.terms_n.iter_mut().zip(&prony.g).zip(&prony.tau_s) {
            let tau = tau * scale;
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
