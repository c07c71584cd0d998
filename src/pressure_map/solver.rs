//! The contact map and its solver: projected successive over-relaxation
//! with a Newton step on each cell's law.

use crate::tissue::Tissue;

use super::{penetration, BladePose, MapConfig, MAX_SWEEPS};

/// A solved map.
#[derive(Clone, Debug, PartialEq)]
pub struct PressureMap {
    /// The settings it was solved with.
    pub config: MapConfig,
    /// Cells across (x) and along (z); cell `(i, k)` is `pressure_pa[k * nx + i]`.
    pub nx: usize,
    /// Cells along.
    pub nz: usize,
    /// Contact pressure per cell, Pa (0 off the blade).
    pub pressure_pa: Vec<f64>,
    /// The tissue surface's compression per cell, m.
    pub deflection_m: Vec<f64>,
    /// The blade's penetration below the undeformed surface per cell, m
    /// (negative: a gap; `-inf`: the blade is not over the cell).
    pub penetration_m: Vec<f64>,
    /// Solver sweeps used.
    pub sweeps: usize,
    /// Largest deflection change of the last sweep, m.
    pub residual_m: f64,
}

impl PressureMap {
    /// The cell's centre `(x, z)` in the surface frame, m.
    pub fn cell_centre(&self, i: usize, k: usize) -> (f64, f64) {
        let h = self.config.cell_m;
        let x0 = -0.5 * self.nx as f64 * h;
        let z0 = -0.5 * self.nz as f64 * h;
        (x0 + (i as f64 + 0.5) * h, z0 + (k as f64 + 0.5) * h)
    }

    /// Total force on the blade, N (the sum of the cells' pressure times
    /// their area).
    pub fn force_n(&self) -> f64 {
        let a = self.config.cell_m * self.config.cell_m;
        self.pressure_pa.iter().sum::<f64>() * a
    }

    /// The largest cell pressure, Pa.
    pub fn peak_pa(&self) -> f64 {
        self.pressure_pa.iter().fold(0.0, |m, &p| m.max(p))
    }

    /// The cell of the largest pressure, folded by the blade's two mirror
    /// symmetries to the quarter nearest cell `(0, 0)`; None off contact.
    pub(crate) fn peak_cell_folded(&self) -> Option<(usize, usize)> {
        let peak = self.peak_pa();
        if peak <= 0.0 {
            return None;
        }
        // Mirror cells differ by the solver's rounding only.
        let tol = 1e-9 * peak;
        (0..self.nz)
            .flat_map(|k| (0..self.nx).map(move |i| (i, k)))
            .filter(|&(i, k)| self.pressure_pa[k * self.nx + i] >= peak - tol)
            .map(|(i, k)| (i.min(self.nx - 1 - i), k.min(self.nz - 1 - k)))
            .min()
    }

    /// The mean pressure over the blade's face: the force over its area, Pa.
    pub fn mean_pa(&self) -> f64 {
        self.force_n() / (self.config.blade_width_m * self.config.blade_length_m)
    }

    /// Mean pressure over the blade's two end rows of cells, Pa: `(heel,
    /// tip)`, the heel at -z and the tip at +z (what pressure sensors along
    /// the blade's two ends, one cell long, read).
    pub fn end_rows_pa(&self) -> (f64, f64) {
        let (half_w, half_l) = (
            0.5 * self.config.blade_width_m,
            0.5 * self.config.blade_length_m,
        );
        let under = |k: usize| self.cell_centre(0, k).1.abs() < half_l;
        let row_mean = |k: usize| {
            let (mut sum, mut n) = (0.0, 0usize);
            for i in 0..self.nx {
                if self.cell_centre(i, k).0.abs() < half_w {
                    sum += self.pressure_pa[k * self.nx + i];
                    n += 1;
                }
            }
            if n == 0 {
                0.0
            } else {
                sum / n as f64
            }
        };
        let heel = (0..self.nz).find(|&k| under(k));
        let tip = (0..self.nz).rev().find(|&k| under(k));
        match (heel, tip) {
            (Some(h), Some(t)) => (row_mean(h), row_mean(t)),
            _ => (0.0, 0.0),
        }
    }

    /// Pressure at the cell nearest `(x, z)`, Pa.
    pub fn pressure_at(&self, x_m: f64, z_m: f64) -> f64 {
        let h = self.config.cell_m;
        let i = ((x_m / h) + 0.5 * self.nx as f64).floor();
        let k = ((z_m / h) + 0.5 * self.nz as f64).floor();
        if i < 0.0 || k < 0.0 || i >= self.nx as f64 || k >= self.nz as f64 {
            return 0.0;
        }
        self.pressure_pa[k as usize * self.nx + i as usize]
    }
}

/// The shear layer's stiffness `G` for `tissue` and `cfg`, N/m: `k lambda^2`
/// with `k` the law's small-strain stiffness per area and `lambda` the decay
/// length.
pub fn shear_stiffness_n_per_m(tissue: &Tissue, cfg: &MapConfig) -> f64 {
    let k = small_strain_stiffness_pa_per_m(tissue);
    let lambda = cfg.decay_length_over_l0 * tissue.l0_m;
    k * lambda * lambda
}

/// `dP/dw` at the undeformed state, Pa/m.
pub fn small_strain_stiffness_pa_per_m(tissue: &Tissue) -> f64 {
    let e = 1e-7;
    (tissue.stress_pa(e) - tissue.stress_pa(0.0)) / e
}

/// Solve the map of `tissue` under a blade at `pose`, to a deflection
/// change under `tolerance_m` (m) per sweep. `warm` (a previous solution's
/// deflections, same grid) speeds up a sequence of nearby poses.
pub fn solve(
    tissue: &Tissue,
    cfg: &MapConfig,
    pose: &BladePose,
    tolerance_m: f64,
    warm: Option<&[f64]>,
) -> PressureMap {
    let (nx, nz, pen) = penetration(cfg, pose);
    solve_penetration(tissue, cfg, nx, nz, pen, tolerance_m, warm)
}

/// [`solve`] for given per-cell penetrations (m, `-inf` off the blade).
pub fn solve_penetration(
    tissue: &Tissue,
    cfg: &MapConfig,
    nx: usize,
    nz: usize,
    penetration_m: Vec<f64>,
    tolerance_m: f64,
    warm: Option<&[f64]>,
) -> PressureMap {
    let n = nx * nz;
    let h = cfg.cell_m;
    let g = shear_stiffness_n_per_m(tissue, cfg) / (h * h);
    let mut w: Vec<f64> = match warm {
        Some(v) if v.len() == n => v.to_vec(),
        _ => penetration_m.iter().map(|&d| d.max(0.0)).collect(),
    };
    let law = |x: f64| tissue.stress_pa(x);
    // The sweeps read the law from a table over the deflections the map can
    // reach (the final pressures use the law itself).
    let reach = penetration_m
        .iter()
        .filter(|d| d.is_finite())
        .fold(0.0_f64, |m, &d| m.max(d.abs()));
    let table = LawTable::new(&law, -reach - 1e-6, reach + 1e-6, LAW_TABLE_POINTS);
    // Over-relaxation at the linear problem's optimum (Young): the Jacobi
    // iteration's spectral radius of the grid's 5-point operator.
    let k0 = small_strain_stiffness_pa_per_m(tissue).max(0.0);
    let rho = 4.0 * g / (k0 + 4.0 * g) * (std::f64::consts::PI / nx.max(nz).max(2) as f64).cos();
    let omega = (2.0 / (1.0 + (1.0 - rho * rho).max(0.0).sqrt())).clamp(1.0, 1.95);
    let mut sweeps = 0;
    let mut residual = f64::INFINITY;
    let neighbours = |w: &[f64], i: usize, k: usize| {
        let at = |ii: isize, kk: isize| {
            if ii < 0 || kk < 0 || ii >= nx as isize || kk >= nz as isize {
                0.0
            } else {
                w[kk as usize * nx + ii as usize]
            }
        };
        let (i, k) = (i as isize, k as isize);
        at(i - 1, k) + at(i + 1, k) + at(i, k - 1) + at(i, k + 1)
    };
    while sweeps < MAX_SWEEPS && residual > tolerance_m {
        residual = 0.0;
        for k in 0..nz {
            for i in 0..nx {
                let j = k * nx + i;
                let s = neighbours(&w, i, k);
                let wj = w[j];
                // One Newton step on P(w) + g (4 w - s) = 0 (a free cell).
                let (pw, dpw) = table.eval(wj);
                let f = pw + g * (4.0 * wj - s);
                let df = dpw.max(0.0) + 4.0 * g;
                let free = wj - f / df;
                let relaxed = wj + omega * (free - wj);
                // The tissue cannot be inside the blade.
                let next = relaxed.max(penetration_m[j]);
                let next = if next.is_finite() { next } else { 0.0 };
                residual = residual.max((next - wj).abs());
                w[j] = next;
            }
        }
        sweeps += 1;
    }
    let mut pressure = vec![0.0; n];
    for k in 0..nz {
        for i in 0..nx {
            let j = k * nx + i;
            if penetration_m[j] > f64::NEG_INFINITY && w[j] <= penetration_m[j] {
                let p = law(w[j]) + g * (4.0 * w[j] - neighbours(&w, i, k));
                pressure[j] = p.max(0.0);
            }
        }
    }
    PressureMap {
        config: *cfg,
        nx,
        nz,
        pressure_pa: pressure,
        deflection_m: w,
        penetration_m,
        sweeps,
        residual_m: residual,
    }
}

/// Points of the law's table in a solve.
const LAW_TABLE_POINTS: usize = 4096;

/// A 1-D law sampled evenly, read with linear interpolation (its slope
/// piecewise constant); outside its range, extended linearly.
struct LawTable {
    lo: f64,
    step: f64,
    values: Vec<f64>,
}

impl LawTable {
    fn new(law: &dyn Fn(f64) -> f64, lo: f64, hi: f64, n: usize) -> Self {
        let step = (hi - lo) / (n - 1) as f64;
        let values = (0..n).map(|k| law(lo + k as f64 * step)).collect();
        Self { lo, step, values }
    }

    /// The law and its slope at `w`.
    #[inline]
    fn eval(&self, w: f64) -> (f64, f64) {
        let n = self.values.len();
        let u = ((w - self.lo) / self.step).clamp(0.0, (n - 2) as f64);
        let k = (u as usize).min(n - 2);
        let (a, b) = (self.values[k], self.values[k + 1]);
        let slope = (b - a) / self.step;
        (a + slope * (w - (self.lo + k as f64 * self.step)), slope)
    }
}
