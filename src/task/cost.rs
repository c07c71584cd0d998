//! The cost `J` of an episode (seed Eq. 4's weights) and the cost to go
//! from any state under Eq. 1.

use serde::{Deserialize, Serialize};

use crate::tissue::Tissue;

/// Weights of the predecessor's cost functional (seed Table 1).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CostWeights {
    /// Force term weight `lambda_F`, N^-2. Default 1.
    pub lambda_f: f64,
    /// Position error weight `lambda_err`, m^-2. Default 1e-4.
    pub lambda_err: f64,
    /// Speed weight `lambda_v`, s^2 m^-2. Default 1e-3.
    pub lambda_v: f64,
}

impl Default for CostWeights {
    fn default() -> Self {
        Self {
            lambda_f: 1.0,
            lambda_err: 1e-4,
            lambda_v: 1e-3,
        }
    }
}

impl CostWeights {
    /// Running cost `g = lambda_F e^2 F^2 + lambda_err e^2`, with `e` in m and `F` in N.
    #[inline]
    pub fn g(&self, error_m: f64, force_n: f64) -> f64 {
        let e2 = error_m * error_m;
        self.lambda_f * e2 * force_n * force_n + self.lambda_err * e2
    }

    /// The Eq. 1 speed at error `e` and force `F`, m/s (0 past the target).
    #[inline]
    pub fn eq1_speed_m_s(&self, error_m: f64, force_n: f64) -> f64 {
        if error_m <= 0.0 {
            return 0.0;
        }
        (self.g(error_m, force_n) / (2.0 * self.lambda_v)).sqrt()
    }
}

/// The cost-to-go of the Eq. 1 law on a tissue, for any target:
/// `V(x; x_d) = 2 sqrt(2 lambda_v) |integral_x^x_d sqrt(g(s)) ds|`,
/// with `sqrt(g) = |x_d - s| q(s)`, `q = sqrt(lambda_F F^2 + lambda_err)`.
/// Along Eq. 1, `g = 2 lambda_v v^2`, so `J = integral 2 g / v dx`, which is
/// this integral. Tabulated once per tissue as running integrals of `q` and
/// `s q`, so each query is O(1) whatever the target.
#[derive(Clone, Debug)]
pub struct CostToGo {
    step_m: f64,
    /// Running integral of `q`.
    q0: Vec<f64>,
    /// Running integral of `s q`.
    q1: Vec<f64>,
    scale: f64,
}

impl CostToGo {
    /// Tabulate for `tissue` (elastic response) and `weights` up to `x_max_m`.
    pub fn new(tissue: &Tissue, weights: &CostWeights, x_max_m: f64) -> Self {
        const N: usize = 4096;
        let step_m = x_max_m / N as f64;
        let q = |s: f64| {
            let f = tissue.elastic_force_n(s);
            (weights.lambda_f * f * f + weights.lambda_err).sqrt()
        };
        let mut q0 = vec![0.0; N + 1];
        let mut q1 = vec![0.0; N + 1];
        for i in 0..N {
            // Simpson on each cell.
            let (a, b) = (i as f64 * step_m, (i + 1) as f64 * step_m);
            let m = 0.5 * (a + b);
            let (qa, qm, qb) = (q(a), q(m), q(b));
            q0[i + 1] = q0[i] + step_m / 6.0 * (qa + 4.0 * qm + qb);
            q1[i + 1] = q1[i] + step_m / 6.0 * (a * qa + 4.0 * m * qm + b * qb);
        }
        Self {
            step_m,
            q0,
            q1,
            scale: 2.0 * (2.0 * weights.lambda_v).sqrt(),
        }
    }

    #[inline]
    fn lookup(table: &[f64], step_m: f64, x_m: f64) -> f64 {
        let u = (x_m / step_m).clamp(0.0, (table.len() - 1) as f64);
        let i = (u as usize).min(table.len() - 2);
        let w = u - i as f64;
        table[i] + w * (table[i + 1] - table[i])
    }

    /// `V(x; x_d)`, the Eq. 1 cost from `x` to `x_d` (J units, the same as `J`).
    /// Past the target it is the cost of the same path mirrored, so it grows
    /// with overshoot.
    #[inline]
    pub fn value(&self, x_m: f64, x_d_m: f64) -> f64 {
        let x = x_m.max(0.0);
        let dq0 =
            Self::lookup(&self.q0, self.step_m, x_d_m) - Self::lookup(&self.q0, self.step_m, x);
        let dq1 =
            Self::lookup(&self.q1, self.step_m, x_d_m) - Self::lookup(&self.q1, self.step_m, x);
        self.scale * (x_d_m * dq0 - dq1).abs()
    }

    /// `J* = V(0; x_d)`: the continuous-time optimum of the task.
    pub fn optimum(&self, x_d_m: f64) -> f64 {
        self.value(0.0, x_d_m)
    }
}
