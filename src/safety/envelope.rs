//! The safety envelope: every tissue the configuration allows, bounded by
//! a table of the largest pressure stiffness over displacement.

use crate::task::Task;
use crate::tissue::{Ogden, Randomization, Tissue, TissueLaw};

use super::NoiseBound;

/// Which way the blade loads the tissue under it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Direction {
    /// `l = 1 + x / L0`.
    Tension,
    /// `l = 1 - x / L0`.
    Compression,
}

fn direction(tissue: &Tissue) -> Direction {
    // The stretch at a positive displacement tells the loading direction.
    if tissue.stretch(tissue.l0_m * 0.5) < 1.0 {
        Direction::Compression
    } else {
        Direction::Tension
    }
}

/// A box of Ogden tissues: every `mu`, `alpha`, `L0` in the ranges.
#[derive(Clone, Copy, Debug, PartialEq)]
struct OgdenBox {
    mu_pa: [f64; 2],
    alpha: [f64; 2],
    l0_m: [f64; 2],
    direction: Direction,
}

/// A tabulated law at a range of `L0`.
#[derive(Clone, Debug, PartialEq)]
struct TableBox {
    stretch: Vec<f64>,
    force_norm: Vec<f64>,
    p_max_pa: f64,
    l0_m: [f64; 2],
    direction: Direction,
}

/// Stretch range of displacements `[x_lo, x_hi]` (m, `x_lo >= 0`) over `L0`
/// in `l0`.
fn stretch_range(direction: Direction, l0: [f64; 2], x_lo: f64, x_hi: f64) -> [f64; 2] {
    match direction {
        Direction::Tension => [1.0 + x_lo / l0[1], 1.0 + x_hi / l0[0]],
        Direction::Compression => [1.0 - x_hi / l0[0], 1.0 - x_lo / l0[1]],
    }
}

/// Supremum of `l^p` over a box of `l > 0` and `p`: `p ln l` is bilinear, so
/// the supremum is at a corner.
fn sup_power(l: [f64; 2], p: [f64; 2]) -> f64 {
    let mut s = 0.0_f64;
    for &li in &l {
        for &pi in &p {
            s = s.max(li.powf(pi));
        }
    }
    s
}

impl OgdenBox {
    fn point(o: Ogden, l0_m: [f64; 2], direction: Direction) -> Self {
        Self {
            mu_pa: [o.mu_pa; 2],
            alpha: [o.alpha; 2],
            l0_m,
            direction,
        }
    }

    /// Upper bound on `dP_e/dx` (Pa/m) over displacements `[x_lo, x_hi]`.
    ///
    /// `dP/dl = c1 l^(a-2) + c2 l^(-a/2-2)` with `c1 = 2 mu (a-1)/a` and
    /// `c2 = mu (a+2)/a`; each coefficient is monotone in `mu` and `a`, each
    /// power's supremum is at a corner, and `|dl/dx| = 1/L0`.
    fn stiffness_sup(&self, x_lo: f64, x_hi: f64) -> f64 {
        let l = stretch_range(self.direction, self.l0_m, x_lo, x_hi);
        if l[0].is_nan() || l[0] <= 0.0 {
            return f64::INFINITY;
        }
        let pieces = if self.alpha[0] == self.alpha[1] {
            1
        } else {
            16
        };
        let mut sup = 0.0_f64;
        for i in 0..pieces {
            let t0 = i as f64 / pieces as f64;
            let t1 = (i + 1) as f64 / pieces as f64;
            let span = self.alpha[1] - self.alpha[0];
            let a = [self.alpha[0] + span * t0, self.alpha[0] + span * t1];
            let corners = |f: &dyn Fn(f64, f64) -> f64| {
                let mut m = f64::NEG_INFINITY;
                for &mu in &self.mu_pa {
                    for &ai in &a {
                        m = m.max(f(mu, ai));
                    }
                }
                m
            };
            let c1 = corners(&|mu, ai| 2.0 * mu * (ai - 1.0) / ai);
            let c2 = corners(&|mu, ai| mu * (ai + 2.0) / ai);
            let p1 = [a[0] - 2.0, a[1] - 2.0];
            let p2 = [-0.5 * a[1] - 2.0, -0.5 * a[0] - 2.0];
            let k = c1.max(0.0) * sup_power(l, p1) + c2.max(0.0) * sup_power(l, p2);
            sup = sup.max(k);
        }
        sup / self.l0_m[0]
    }
}

impl TableBox {
    fn stiffness_sup(&self, x_lo: f64, x_hi: f64) -> f64 {
        let l = stretch_range(self.direction, self.l0_m, x_lo, x_hi);
        let mut slope = 0.0_f64;
        for j in 1..self.stretch.len() {
            let (a, b) = (self.stretch[j - 1], self.stretch[j]);
            if b >= l[0] && a <= l[1] {
                let s = (self.force_norm[j] - self.force_norm[j - 1]) / (b - a);
                // In compression the law's force is read with the sign flipped.
                let s = match self.direction {
                    Direction::Tension => s,
                    Direction::Compression => -s,
                };
                slope = slope.max(s);
            }
        }
        self.p_max_pa * slope / self.l0_m[0]
    }
}

/// Every tissue the configuration allows, as the shield bounds it: a table
/// of the largest instantaneous pressure stiffness over displacement cells,
/// its integral (the largest elastic pressure) and the sensor error bounds.
#[derive(Clone, Debug, PartialEq)]
pub struct SafetyEnvelope {
    /// Cell width, m.
    h_m: f64,
    /// Stiffness bound per cell, Pa/m; sparse table of range maxima
    /// (`levels[k][i]` = max over cells `i .. i + 2^k`).
    levels: Vec<Vec<f64>>,
    /// `P_e,max` at the cell nodes, Pa.
    pe_max_pa: Vec<f64>,
    pub(super) noise: NoiseBound,
}

/// Cells of the stiffness table.
const CELLS: usize = 4096;

impl SafetyEnvelope {
    /// The envelope of `tissues` (the nominal one, the actual one) and,
    /// when given and enabled, the whole randomisation range around the
    /// first of them, for displacements up to the task's deformation limit
    /// plus one step at `v_max` and the sensor bound.
    pub fn new(
        task: &Task,
        tissues: &[&Tissue],
        randomization: Option<&Randomization>,
        noise: NoiseBound,
    ) -> Self {
        let mut ogden = Vec::new();
        let mut tables = Vec::new();
        for t in tissues {
            let d = direction(t);
            match &t.law {
                TissueLaw::Ogden(o) => ogden.push(OgdenBox::point(*o, [t.l0_m; 2], d)),
                TissueLaw::Table(tb) => tables.push(TableBox {
                    stretch: tb.stretch.clone(),
                    force_norm: tb.force_norm.clone(),
                    p_max_pa: tb.p_max_pa,
                    l0_m: [t.l0_m; 2],
                    direction: d,
                }),
            }
        }
        let mut noise = noise;
        if let (Some(r), Some(nominal)) = (randomization.filter(|r| r.enabled), tissues.first()) {
            let d = direction(nominal);
            match &nominal.law {
                TissueLaw::Ogden(base) => ogden.push(OgdenBox {
                    mu_pa: [base.mu_pa * r.mu_scale[0], base.mu_pa * r.mu_scale[1]],
                    alpha: r.alpha,
                    l0_m: r.l0_m,
                    direction: d,
                }),
                // A randomised table is the same curve scaled in stiffness.
                TissueLaw::Table(tb) => tables.push(TableBox {
                    stretch: tb.stretch.clone(),
                    force_norm: tb.force_norm.clone(),
                    p_max_pa: tb.p_max_pa * r.mu_scale[1],
                    l0_m: r.l0_m,
                    direction: d,
                }),
            }
            if r.literature_probability > 0.0 {
                for s in &r.literature_sets {
                    ogden.push(OgdenBox::point(s.ogden(), r.l0_m, d));
                }
            }
            noise = noise.max(NoiseBound::of_std(
                r.position_noise_std_m,
                r.force_noise_std_n,
            ));
        }
        let x_top = task.deformation_limit_m + task.v_max_m_s * task.ts_s + noise.x_m + 1e-3;
        let h_m = x_top / CELLS as f64;
        let mut cells = Vec::with_capacity(CELLS);
        for i in 0..CELLS {
            let (a, b) = (i as f64 * h_m, (i + 1) as f64 * h_m);
            let k = ogden
                .iter()
                .map(|o| o.stiffness_sup(a, b))
                .chain(tables.iter().map(|t| t.stiffness_sup(a, b)))
                .fold(0.0, f64::max);
            // Rounding in the bound's own arithmetic: a relative margin.
            cells.push(k * (1.0 + 1e-9));
        }
        let area = tissues.first().map_or(1.0, |t| t.area_m2);
        let mut pe_max_pa = Vec::with_capacity(CELLS + 1);
        pe_max_pa.push(0.0);
        for (i, k) in cells.iter().enumerate() {
            pe_max_pa.push(pe_max_pa[i] + k * h_m);
        }
        let mut levels = vec![cells];
        while levels.last().map_or(0, Vec::len) > 1 {
            let prev = levels.last().map(Vec::as_slice).unwrap_or_default();
            let w = 1 << (levels.len() - 1);
            let next: Vec<f64> = (0..prev.len().saturating_sub(w))
                .map(|i| prev[i].max(prev[i + w]))
                .collect();
            if next.is_empty() {
                break;
            }
            levels.push(next);
        }
        Self {
            h_m,
            levels,
            pe_max_pa,
            noise: NoiseBound {
                x_m: noise.x_m,
                force_n: noise.force_n / area,
            },
        }
    }

    /// Largest displacement the table covers, m.
    pub(crate) fn x_top_m(&self) -> f64 {
        self.h_m * CELLS as f64
    }

    /// The sensor bound: displacement (m) and pressure (Pa).
    pub(crate) fn noise_x_m(&self) -> f64 {
        self.noise.x_m
    }

    /// The pressure sensor's error bound, Pa.
    pub fn noise_pressure_pa(&self) -> f64 {
        self.noise.force_n
    }

    fn cell(&self, x_m: f64) -> usize {
        ((x_m.max(0.0) / self.h_m) as usize).min(CELLS - 1)
    }

    /// Upper bound on the instantaneous pressure stiffness over
    /// `[x_lo, x_hi]`, Pa/m (infinite past the table).
    pub(crate) fn stiffness_bound_pa_per_m(&self, x_lo_m: f64, x_hi_m: f64) -> f64 {
        if x_hi_m.is_nan() || x_hi_m > self.x_top_m() {
            return f64::INFINITY;
        }
        if x_hi_m <= 0.0 {
            return 0.0;
        }
        let (a, b) = (self.cell(x_lo_m), self.cell(x_hi_m));
        let (i, j) = (a.min(b), a.max(b));
        let n = j - i + 1;
        let k = (usize::BITS - 1 - n.leading_zeros()) as usize;
        let level = &self.levels[k.min(self.levels.len() - 1)];
        let w = 1 << k;
        level[i].max(level[(j + 1 - w).min(level.len() - 1)])
    }

    /// Upper bound on the elastic pressure at `x_m` over every tissue, Pa.
    pub fn elastic_pressure_bound_pa(&self, x_m: f64) -> f64 {
        if x_m.is_nan() || x_m > self.x_top_m() {
            return f64::INFINITY;
        }
        if x_m <= 0.0 {
            return 0.0;
        }
        let i = self.cell(x_m);
        self.pe_max_pa[i] + self.levels[0][i] * (x_m - i as f64 * self.h_m)
    }
}
