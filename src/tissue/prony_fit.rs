//! Fitting a Prony series to relaxation data, and the data behind
//! [`Prony::clinical`](super::Prony::clinical).
//!
//! The series `g(t) = 1 - sum_k g_k (1 - exp(-t / tau_k))` has `g(0) = 1`
//! built in and is linear in the amplitudes `g_k`, so on fixed time
//! constants the fit is a non-negative least-squares problem
//! (Lawson & Hanson 1974, *Solving Least Squares Problems*, ch. 23), solved
//! here exactly by their active-set algorithm.

use crate::error::{Error, Result};

use super::Prony;

/// Ex vivo brain stress relaxation, normalised to the peak: `(t_s, g)`.
///
/// P. Amedieu's relaxation test (dissertation, *Contribution à la
/// biomécanique des tissus mous intracrâniens*, Université de Picardie
/// Jules Verne, 2004), as tabulated by J. Betten, "Nonlinear viscoelastic
/// behaviour of brain tissue" (Maplesoft application 153923, 2015), with
/// `g(0) = 1`. **Unverified** against the dissertation itself, whose
/// species, loading mode and strain the worksheet does not give. The curve
/// falls to 37% within 250 s: "ex vivo brain relaxes to roughly 40% within
/// minutes".
pub const AMEDIEU_2004_RELAXATION: [(f64, f64); 6] = [
    (25.0, 0.57),
    (50.0, 0.49),
    (100.0, 0.426),
    (150.0, 0.398),
    (200.0, 0.383),
    (250.0, 0.374),
];

/// Time for the retraction pressure at a fixed exposure to fall to half,
/// s: 6.6 min on average (Hongo et al. 1987, J Neurosurg 66:270), in vivo,
/// human.
pub const HONGO_1987_HALF_TIME_S: f64 = 6.6 * 60.0;

/// The fixed, log-spaced time constants of the clinical fit, s: one a
/// decade from seconds to a quarter of an hour (a modelling choice: fewer
/// amplitudes than data points, spanning the 30 min a retraction is held).
pub const CLINICAL_TAU_S: [f64; 4] = [1.0, 10.0, 100.0, 1000.0];

/// One relaxation measurement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RelaxationPoint {
    /// Time since the step, s.
    pub t_s: f64,
    /// Force (or stress) over its value at `t = 0+`, dimensionless.
    pub g: f64,
    /// Least-squares weight, dimensionless (positive).
    pub weight: f64,
}

/// A fitted Prony series and how it meets its data.
#[derive(Clone, Debug, PartialEq)]
pub struct PronyFit {
    /// The series; terms whose amplitude the fit set to zero (below 1e-9)
    /// are dropped.
    pub prony: Prony,
    /// Every fixed time constant with its amplitude, zeros included, s and
    /// dimensionless.
    pub amplitudes: Vec<(f64, f64)>,
    /// `g_fit(t_i) - g_i` at each data point, in the points' order, unweighted.
    pub residuals: Vec<f64>,
}

/// The time at which `data` (`(t_s, g)` pairs in increasing time, with an
/// implicit `(0, 1)` before them) first falls to one half, s, by linear
/// interpolation; `None` if it never does.
pub fn half_time_s(data: &[(f64, f64)]) -> Option<f64> {
    let mut prev = (0.0, 1.0);
    for &(t, g) in data {
        if g <= 0.5 {
            let (t0, g0) = prev;
            return Some(t0 + (t - t0) * (g0 - 0.5) / (g0 - g));
        }
        prev = (t, g);
    }
    None
}

/// The data [`Prony::clinical`] is fitted to: Amedieu's ex vivo curve
/// ([`AMEDIEU_2004_RELAXATION`]) on a time axis stretched so that it halves
/// when Hongo's clinical pressure does, and Hongo's figure itself,
/// `g(396 s) = 0.5`.
///
/// Why stretch: the two cannot both be met at their own times. Ex vivo
/// brain is at 0.49 after 50 s and 0.37 after 250 s; in vivo the pressure
/// takes 396 s to halve. Fitted together unstretched (the clinical point
/// weighted to govern), the series halves within a minute and then stays
/// flat, meeting Hongo's number as a level at 6.6 min but not as a halving
/// time. The stretch keeps the ex vivo curve's shape and takes its time
/// scale from the clinic: a factor `396 / 46.9 = 8.4`, as if the in vivo
/// process were the ex vivo one slowed down (in a poroelastic reading,
/// drainage paths about 2.9 times longer than a test sample's). A
/// modelling choice; `docs/clinical_tissue.md` reports both fits.
///
/// Weights: each ex vivo point 1; the clinical figure as much as the six of
/// them together (a modelling choice: the in vivo figure governs the
/// minutes scale).
pub fn clinical_relaxation_points() -> Vec<RelaxationPoint> {
    let ex_vivo_half_s = half_time_s(&AMEDIEU_2004_RELAXATION).unwrap_or(HONGO_1987_HALF_TIME_S);
    let stretch = HONGO_1987_HALF_TIME_S / ex_vivo_half_s;
    let mut points: Vec<RelaxationPoint> = AMEDIEU_2004_RELAXATION
        .iter()
        .map(|&(t_s, g)| RelaxationPoint {
            t_s: t_s * stretch,
            g,
            weight: 1.0,
        })
        .collect();
    points.push(RelaxationPoint {
        t_s: HONGO_1987_HALF_TIME_S,
        g: 0.5,
        weight: AMEDIEU_2004_RELAXATION.len() as f64,
    });
    points
}

/// Amplitudes below this are numerically zero, dimensionless.
const AMPLITUDE_ZERO: f64 = 1e-9;

/// Fit the amplitudes of a Prony series with the fixed time constants
/// `tau_s` (s) to `points` by weighted non-negative least squares, with
/// `g(0) = 1` exact.
///
/// Errors (naming the argument and value, never a panic): no points or no
/// time constants; a non-finite value, a negative time, a non-positive
/// weight or time constant, a repeated time constant; and data that would
/// need `g_inf = 1 - sum g_k < 0`.
pub fn fit_prony(points: &[RelaxationPoint], tau_s: &[f64]) -> Result<PronyFit> {
    if points.is_empty() {
        return Err(Error::invalid(
            "fit_prony.points",
            "[]",
            "needs at least one point",
        ));
    }
    if tau_s.is_empty() {
        return Err(Error::invalid(
            "fit_prony.tau_s",
            "[]",
            "needs at least one time constant",
        ));
    }
    for p in points {
        if !(p.t_s.is_finite() && p.t_s >= 0.0 && p.g.is_finite()) {
            return Err(Error::invalid(
                "fit_prony.points",
                format!("{p:?}"),
                "needs a finite time >= 0 s and a finite g",
            ));
        }
        if !(p.weight.is_finite() && p.weight > 0.0) {
            return Err(Error::invalid(
                "fit_prony.points.weight",
                p.weight,
                "must be positive and finite",
            ));
        }
    }
    for (i, &tau) in tau_s.iter().enumerate() {
        if !(tau.is_finite() && tau > 0.0) || tau_s[..i].contains(&tau) {
            return Err(Error::invalid(
                "fit_prony.tau_s",
                format!("{tau_s:?}"),
                "each positive, finite and distinct",
            ));
        }
    }
    // Row i: sqrt(w_i) (1 - exp(-t_i / tau_k)) g_k = sqrt(w_i) (1 - g_i).
    let a: Vec<Vec<f64>> = points
        .iter()
        .map(|p| {
            let s = p.weight.sqrt();
            tau_s
                .iter()
                .map(|tau| s * -(-p.t_s / tau).exp_m1())
                .collect()
        })
        .collect();
    let b: Vec<f64> = points
        .iter()
        .map(|p| p.weight.sqrt() * (1.0 - p.g))
        .collect();
    // Amplitudes below 1e-9 are round-off of a zero (the active-set steps
    // leave them on columns the optimum does not use): set them to zero.
    let g: Vec<f64> = nnls(&a, &b)
        .into_iter()
        .map(|gk| if gk < AMPLITUDE_ZERO { 0.0 } else { gk })
        .collect();
    let g_inf = 1.0 - g.iter().sum::<f64>();
    if g_inf < 0.0 {
        return Err(Error::invalid(
            "fit_prony.points",
            format!("g_inf = {g_inf}"),
            "the data relax below zero: no series with g_inf >= 0 fits them",
        ));
    }
    let prony = Prony {
        g: g.iter().copied().filter(|&gk| gk > 0.0).collect(),
        tau_s: g
            .iter()
            .zip(tau_s)
            .filter(|(gk, _)| **gk > 0.0)
            .map(|(_, &tau)| tau)
            .collect(),
    };
    let residuals = points
        .iter()
        .map(|p| prony.relaxation(p.t_s) - p.g)
        .collect();
    Ok(PronyFit {
        prony,
        amplitudes: tau_s.iter().copied().zip(g).collect(),
        residuals,
    })
}

/// `min |A x - b|` subject to `x >= 0` (Lawson & Hanson's active-set
/// algorithm NNLS). `a` is row-major, every row as long as the first.
pub(crate) fn nnls(a: &[Vec<f64>], b: &[f64]) -> Vec<f64> {
    let n = a.first().map_or(0, Vec::len);
    let mut x = vec![0.0; n];
    let mut passive = vec![false; n];
    // Columns the algorithm found dependent on the passive ones: never retried.
    let mut dependent = vec![false; n];
    let scale = a
        .iter()
        .flatten()
        .fold(0.0f64, |m, v| m.max(v.abs()))
        .max(1.0);
    let tol = 1e-12 * scale * scale * (a.len().max(1) as f64);
    // Each outer pass moves one column into the passive set, and the
    // objective falls strictly, so no set repeats; 3n passes is a safe bound.
    for _ in 0..3 * n + 1 {
        let w = gradient(a, b, &x);
        let entering = (0..n)
            .filter(|&j| !passive[j] && !dependent[j] && w[j] > tol)
            .max_by(|&i, &j| w[i].total_cmp(&w[j]));
        let Some(j) = entering else { break };
        passive[j] = true;
        loop {
            let Some(s) = least_squares_on(a, b, &passive) else {
                passive[j] = false;
                dependent[j] = true;
                break;
            };
            if (0..n).filter(|&i| passive[i]).all(|i| s[i] > 0.0) {
                x = s;
                break;
            }
            // Step from x towards s until the first passive entry hits zero.
            let alpha = (0..n)
                .filter(|&i| passive[i] && s[i] <= 0.0)
                .map(|i| x[i] / (x[i] - s[i]))
                .fold(f64::INFINITY, f64::min);
            for i in 0..n {
                x[i] += alpha * (s[i] - x[i]);
                if passive[i] && x[i] <= 1e-15 {
                    passive[i] = false;
                    x[i] = 0.0;
                }
            }
            if !passive.iter().any(|&p| p) {
                break;
            }
        }
    }
    x
}

/// `A^T (b - A x)`: the descent direction of `|A x - b|^2 / 2`.
fn gradient(a: &[Vec<f64>], b: &[f64], x: &[f64]) -> Vec<f64> {
    let n = x.len();
    let mut w = vec![0.0; n];
    for (row, bi) in a.iter().zip(b) {
        let r = bi - row.iter().zip(x).map(|(aij, xj)| aij * xj).sum::<f64>();
        for (wj, aij) in w.iter_mut().zip(row) {
            *wj += aij * r;
        }
    }
    w
}

/// Unconstrained least squares on the columns marked `cols` (the others
/// zero), by Householder QR; `None` if those columns are (numerically)
/// linearly dependent.
fn least_squares_on(a: &[Vec<f64>], b: &[f64], cols: &[bool]) -> Option<Vec<f64>> {
    let idx: Vec<usize> = (0..cols.len()).filter(|&j| cols[j]).collect();
    let (m, k) = (a.len(), idx.len());
    if k > m {
        return None;
    }
    // Column-major copy of the chosen columns, and the right-hand side
    // appended as one more column so that it is reflected with them.
    let mut q: Vec<Vec<f64>> = idx
        .iter()
        .map(|&j| a.iter().map(|row| row[j]).collect())
        .collect();
    q.push(b.to_vec());
    let norm_a = q[..k].iter().flatten().map(|v| v * v).sum::<f64>().sqrt();
    for c in 0..k {
        let norm = q[c][c..].iter().map(|v| v * v).sum::<f64>().sqrt();
        if norm <= 1e-10 * norm_a {
            return None;
        }
        // Householder reflection taking q[c][c..] to (alpha, 0, ..., 0).
        let alpha = if q[c][c] > 0.0 { -norm } else { norm };
        let mut v = q[c][c..].to_vec();
        v[0] -= alpha;
        let vv = v.iter().map(|x| x * x).sum::<f64>();
        if vv == 0.0 {
            continue;
        }
        for col in q[c..].iter_mut() {
            let dot = v.iter().zip(&col[c..]).map(|(vi, ci)| vi * ci).sum::<f64>();
            for (ci, vi) in col[c..].iter_mut().zip(&v) {
                *ci -= 2.0 * dot / vv * vi;
            }
        }
    }
    // Back substitution on the upper triangle R (q[j][c] is R[c][j]).
    let mut s = vec![0.0; k];
    for c in (0..k).rev() {
        let rhs = q[k][c] - (c + 1..k).map(|j| q[j][c] * s[j]).sum::<f64>();
        s[c] = rhs / q[c][c];
    }
    let mut x = vec![0.0; cols.len()];
    for (&j, sj) in idx.iter().zip(s) {
        x[j] = sj;
    }
    Some(x)
}
