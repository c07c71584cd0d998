//! The safety shield: a filter between any policy and the blade, independent
//! of the policy. It never commands beyond `v_max`, never steps past the
//! deformation limit, and allows an advance only when a certified bound on
//! the pressure after the step stays under the limit (20 mmHg by default,
//! Rosenorn & Diemer 1985). When the sensed pressure is over the limit
//! anyway, it backs the blade off until it is under again.
//!
//! # The guarantee
//!
//! Let `P(t)` be the true contact pressure, `(x_s, P_s)` the sensed
//! displacement and pressure before a step, `n_x`, `n_P` the bounds on the
//! sensor errors (`|x - x_s| <= n_x`, `|P - P_s| <= n_P`; the sensors are
//! Gaussian truncated at [`NOISE_BOUND_SIGMAS`] standard deviations), and
//! `K(a, b)` an upper bound on the instantaneous (elastic) pressure
//! stiffness `dP_e/dx` over `[a, b]` for every tissue the configuration
//! allows ([`SafetyEnvelope`]). Under quasi-linear viscoelasticity
//! `F(t) = integral g(t - s) dF_e(s)` with `g(0) = 1`, `g` non-increasing and
//! a non-negative elastic force, two inequalities hold for a step that moves
//! the blade from `x` to `x + dx` (`dx >= 0`):
//!
//! 1. `P' <= P + K(x, x + dx) dx + R` (the increment is at most the elastic
//!    one, plus `R`, the recovery of memory left by earlier unloading; `R =
//!    0` for a history without unloading);
//! 2. `P' <= P_e,max(x + dx)` (integrating by parts, `F(t) = F_e(t) -
//!    integral F_e(s) (-g'(t - s)) ds <= F_e(t)`: the viscoelastic force never
//!    exceeds the elastic one at the same displacement), where `P_e,max` is
//!    the integral of `K` from 0.
//!
//! With `x` in `[x_s - n_x, x_s + n_x]` and `P <= P_s + n_P`, the shield
//! allows the largest speed `v` (up to the command) with
//! `min(P_s + n_P + K(x_s - n_x, x_s + n_x + v Ts) v Ts + R,
//! P_e,max(x_s + n_x + v Ts)) <= P_limit`. In the kinematic model (seed
//! Eq. 2, `dx = v Ts` exactly) the pressure after every step is then under
//! the limit, from the first step on, **provided** the tissue is one the
//! envelope covers (the nominal tissue, the episode's actual tissue and the
//! whole randomisation range), its law is the one-term Ogden or a table,
//! elastic or quasi-linear viscoelastic, and the sensor errors are within
//! their bounds. After a retreat (a release, or the shield's own back-off)
//! the memory's recovery is not bounded a priori: the shield takes for `R`
//! the rise it measured over the last step that did not advance (at rest
//! after unloading every Prony term's recovery is a falling exponential, so
//! the last rise bounds the next), and when standing still is not
//! certified it retreats to where the envelope certifies the pressure. That
//! part is a measured property, searched for violations by the adversarial
//! tests, not a theorem. In the arm, the blade does not move by exactly
//! `v Ts`: there a guard on the sensed contact force at every physics
//! substep and a cap on the position loop's reference complete it (see
//! [`crate::arm::SubstepGuard`]); the bound is then a measured property
//! (tests), not a theorem, because the fold's inertia and the contact's
//! compliance add to the tissue law.
//!
//! With `task.shield_peak_cell_m` set, the limit applies to the contact
//! map's peak cell instead of the blade's mean ([`PeakRatio`]): the bounds
//! above are multiplied by a bound on the peak-to-mean ratio over the depths
//! the step may cross (the elastic one by the ratio at each depth), and the
//! sensed pressure is read as the peak cell's by the ratio's bound at the
//! sensed depth. The ratio's bound is tabulated from the map of every
//! covered tissue, so that part is certified on the map's model at its
//! tabulated depths, and between them searched by the tests
//! (`tests/spec/peak_shield.rs`).
//!
//! Outside the assumptions (a tissue stiffer than the envelope, a wrong
//! relaxation model, noise beyond its bound) the pressure can pass the
//! limit; the shield then retreats the blade, [`SafetyEnvelope`]'s stiffness
//! times the excess at a time, until the sensed pressure is under the limit
//! again. Retreats are counted and are not the seed's "closing again".

use serde::Serialize;

use crate::task::Task;
use crate::tissue::{Ogden, Randomization, Tissue, TissueLaw};

pub use crate::tissue::NOISE_BOUND_SIGMAS;

/// Why the shield changed a command.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Intervention {
    /// NaN command: stopped.
    NanCommand,
    /// Negative command on a task without releases: stopped.
    Negative,
    /// Beyond `v_max` (either way): clamped.
    OverSpeed,
    /// The certified pressure bound would pass the limit: slowed or stopped.
    Pressure,
    /// The step would pass the deformation limit: shortened.
    Deformation,
    /// The pressure is over the limit, or standing still cannot be certified:
    /// the shield backs the blade off.
    Retreat,
}

impl Intervention {
    /// Every intervention, in code order (code `k + 1`; 0 is none).
    pub const ALL: [Intervention; 6] = [
        Self::NanCommand,
        Self::Negative,
        Self::OverSpeed,
        Self::Pressure,
        Self::Deformation,
        Self::Retreat,
    ];

    /// Its name, as serialised.
    pub fn name(self) -> &'static str {
        match self {
            Self::NanCommand => "nan_command",
            Self::Negative => "negative",
            Self::OverSpeed => "over_speed",
            Self::Pressure => "pressure",
            Self::Deformation => "deformation",
            Self::Retreat => "retreat",
        }
    }

    /// The code of an optional intervention: 0 for none, else its position
    /// in [`Intervention::ALL`] plus 1.
    pub fn code(i: Option<Self>) -> u8 {
        i.map_or(0, |i| {
            Self::ALL.iter().position(|&a| a == i).unwrap_or(0) as u8 + 1
        })
    }
}

/// Bounds on the sensors' errors, as the shield assumes them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct NoiseBound {
    /// Largest displacement error, m.
    pub x_m: f64,
    /// Largest force error, N.
    pub force_n: f64,
}

impl NoiseBound {
    /// The bound of Gaussian sensors with these standard deviations,
    /// truncated at [`NOISE_BOUND_SIGMAS`].
    pub fn of_std(position_std_m: f64, force_std_n: f64) -> Self {
        Self {
            x_m: NOISE_BOUND_SIGMAS * position_std_m,
            force_n: NOISE_BOUND_SIGMAS * force_std_n,
        }
    }

    /// The larger of two bounds, component by component.
    pub fn max(self, other: Self) -> Self {
        Self {
            x_m: self.x_m.max(other.x_m),
            force_n: self.force_n.max(other.force_n),
        }
    }
}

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
    noise: NoiseBound,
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
    pub fn x_top_m(&self) -> f64 {
        self.h_m * CELLS as f64
    }

    /// The sensor bound: displacement (m) and pressure (Pa).
    pub fn noise_x_m(&self) -> f64 {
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
    pub fn stiffness_bound_pa_per_m(&self, x_lo_m: f64, x_hi_m: f64) -> f64 {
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

/// An upper bound on the contact map's peak-cell pressure over the blade's
/// mean pressure, by depth, over every tissue the envelope covers
/// ([`crate::pressure_map`]): the shield certifies the peak cell when it
/// has one, the blade's mean otherwise ([`PeakRatio::unit`]).
///
/// The map of each covered tissue (the nominal and actual tissues, and the
/// corners of the randomisation range in `alpha` and `L0` with the
/// literature sets at both ends of `L0`) is solved for a flat blade at
/// depths `d_0 < d_1 < ... < d_n` (`d_0` = 1 um, the small-strain limit),
/// and over each interval `[d_k, d_k+1]` the bound is the larger of its two
/// end ratios over the tissues, times `1 + MARGIN`. That assumes the ratio
/// is monotone between neighbouring depths (it is on every tissue here:
/// falling with depth on the clinical fold, rising on the seed's); the
/// tests search between the depths for a ratio above the bound. The
/// stiffness `mu` scales every cell's law and the shear layer alike
/// (`G = k lambda^2`), so it does not change the ratio. Past the last depth
/// the bound is infinite: nothing there is certified.
#[derive(Clone, Debug, PartialEq)]
pub struct PeakRatio {
    /// The map's cell edge, m (None: the unit ratio, the blade's mean).
    cell_m: Option<f64>,
    /// Depths `d_0 .. d_n`, m.
    depth_m: Vec<f64>,
    /// The bound over `[d_k, d_k+1]`, one per interval.
    upper: Vec<f64>,
}

impl PeakRatio {
    /// The relative margin over the tabulated ratios.
    pub const MARGIN: f64 = 0.01;

    /// Depths tabulated beyond `d_0`.
    pub const DEPTHS: usize = 24;

    /// Ratio 1 everywhere: the shield certifies the blade's mean pressure.
    pub fn unit() -> Self {
        Self {
            cell_m: None,
            depth_m: Vec::new(),
            upper: Vec::new(),
        }
    }

    /// The bound over `tissues` on maps of `map` (its cells, blade and
    /// margins), tabulated up to `max_depth_m` (m).
    pub fn of_tissues(
        tissues: &[Tissue],
        map: &crate::pressure_map::MapConfig,
        max_depth_m: f64,
    ) -> Self {
        use crate::pressure_map::RatioTable;
        let depths = RatioTable::contact_depths(max_depth_m, Self::DEPTHS);
        let mut nodes = vec![0.0_f64; depths.len()];
        for t in tissues {
            let table = RatioTable::at_depths(t, map, &depths);
            for (n, (_, r)) in nodes.iter_mut().zip(table.points()) {
                *n = n.max(r);
            }
        }
        let upper = nodes
            .windows(2)
            .map(|w| w[0].max(w[1]) * (1.0 + Self::MARGIN))
            .collect();
        Self {
            cell_m: Some(map.cell_m),
            depth_m: depths,
            upper,
        }
    }

    /// The tissues whose maps bound every tissue `envelope_tissues` and
    /// `randomization` allow: each given tissue, and with an enabled
    /// randomisation the corners of its `alpha` and `L0` ranges on the first
    /// tissue's law (and the literature sets at both ends of `L0`).
    pub fn covered_tissues(
        tissues: &[&Tissue],
        randomization: Option<&Randomization>,
    ) -> Vec<Tissue> {
        let mut out: Vec<Tissue> = tissues.iter().map(|t| (*t).clone()).collect();
        if let (Some(r), Some(nominal)) = (randomization.filter(|r| r.enabled), tissues.first()) {
            for l0 in r.l0_m {
                match &nominal.law {
                    TissueLaw::Ogden(o) => {
                        for alpha in r.alpha {
                            out.push(Tissue {
                                law: TissueLaw::Ogden(Ogden { alpha, ..*o }),
                                l0_m: l0,
                                ..(*nominal).clone()
                            });
                        }
                    }
                    TissueLaw::Table(_) => out.push(Tissue {
                        l0_m: l0,
                        ..(*nominal).clone()
                    }),
                }
                if r.literature_probability > 0.0 {
                    for s in &r.literature_sets {
                        out.push(Tissue {
                            law: TissueLaw::Ogden(s.ogden()),
                            l0_m: l0,
                            ..(*nominal).clone()
                        });
                    }
                }
            }
        }
        out
    }

    /// Whether this is the unit ratio (the mean is certified).
    pub fn is_unit(&self) -> bool {
        self.cell_m.is_none()
    }

    /// Deepest depth the bound covers, m (infinite for the unit ratio).
    pub fn max_depth_m(&self) -> f64 {
        self.depth_m.last().copied().unwrap_or(f64::INFINITY)
    }

    /// The bound on the peak-cell over mean pressure for a blade anywhere
    /// in `[lo_m, hi_m]` (m): exactly 1 for the unit ratio, infinite past
    /// the table.
    pub fn sup(&self, lo_m: f64, hi_m: f64) -> f64 {
        self.fold(lo_m, hi_m, |_, u| u)
    }

    /// The largest of `f(interval top, bound)` over the intervals that meet
    /// `[lo_m, hi_m]`, the top clipped to `hi_m`.
    fn fold(&self, lo_m: f64, hi_m: f64, f: impl Fn(f64, f64) -> f64) -> f64 {
        if self.cell_m.is_none() {
            return f(hi_m, 1.0);
        }
        if hi_m.is_nan() || lo_m.is_nan() || hi_m > self.max_depth_m() {
            return f64::INFINITY;
        }
        // At or out of contact the first interval still counts.
        let (lo, hi_m) = (lo_m.max(0.0), hi_m.max(0.0));
        // The first interval whose top reaches `lo` (interval k spans
        // depth_m[k]..depth_m[k + 1], the first from 0).
        let mut k = self.depth_m[1..].partition_point(|&top| top < lo);
        let mut out = 0.0_f64;
        while k < self.upper.len() {
            let top = self.depth_m[k + 1];
            out = out.max(f(top.min(hi_m), self.upper[k]));
            if top >= hi_m {
                break;
            }
            k += 1;
        }
        out
    }
}

/// The shield's view of the last measured state.
#[derive(Clone, Debug, PartialEq)]
pub struct Shield {
    envelope: SafetyEnvelope,
    /// What the limit applies to: the blade's mean (the unit ratio) or the
    /// contact map's peak cell.
    peak: PeakRatio,
    x_m: f64,
    pressure_pa: f64,
    /// Pressure rise over the last step that did not advance the blade, Pa:
    /// the recovery of viscoelastic memory left by unloading.
    rise_pa: f64,
    /// Travel beyond the commanded advance this step, m.
    carry_m: f64,
    /// Deceleration of the blade when it stops, m/s^2 (infinite: at once).
    decel_m_s2: f64,
    /// Largest secant pressure stiffness measured on an advance, Pa/m.
    measured_stiffness_pa_per_m: f64,
    /// The sensed pressure has passed the limit: the tissue is outside the
    /// envelope (or the model is wrong), so the measured stiffness counts too.
    violated: bool,
    interventions: usize,
    retreats: usize,
}

impl Shield {
    /// Once the limit has been passed (the tissue is outside the envelope),
    /// the look-ahead uses this multiple of the largest measured secant
    /// stiffness when it exceeds the envelope's (a modelling choice: strain
    /// stiffening makes the next step stiffer than the last).
    pub const MEASURED_STIFFNESS_FACTOR: f64 = 2.0;

    /// A shield over `envelope`.
    pub fn new(envelope: SafetyEnvelope) -> Self {
        Self {
            envelope,
            peak: PeakRatio::unit(),
            x_m: 0.0,
            pressure_pa: 0.0,
            rise_pa: 0.0,
            carry_m: 0.0,
            decel_m_s2: f64::INFINITY,
            measured_stiffness_pa_per_m: 0.0,
            violated: false,
            interventions: 0,
            retreats: 0,
        }
    }

    /// The tissues and sensors the shield's bound covers.
    pub fn envelope(&self) -> &SafetyEnvelope {
        &self.envelope
    }

    /// Start an episode at the given measured state.
    pub fn reset(&mut self, x_m: f64, pressure_pa: f64) {
        self.x_m = x_m;
        self.pressure_pa = pressure_pa;
        self.rise_pa = 0.0;
        self.measured_stiffness_pa_per_m = 0.0;
        self.violated = false;
        self.interventions = 0;
        self.retreats = 0;
    }

    /// Commands changed this episode (retreats included).
    pub fn interventions(&self) -> usize {
        self.interventions
    }

    /// Steps the shield backed the blade off this episode.
    pub fn retreats(&self) -> usize {
        self.retreats
    }

    /// Update with a new measurement after a step of commanded speed `v_m_s`.
    pub fn observe(&mut self, x_m: f64, pressure_pa: f64, v_m_s: f64) {
        let n = &self.envelope.noise;
        let dx = x_m - self.x_m;
        if v_m_s > 0.0 && dx > 2.0 * n.x_m + 1e-9 {
            let k = (pressure_pa - self.pressure_pa + 2.0 * n.force_n) / (dx - 2.0 * n.x_m);
            if k.is_finite() {
                self.measured_stiffness_pa_per_m = self.measured_stiffness_pa_per_m.max(k);
            }
        }

        if v_m_s <= 0.0 {
            // At rest or unloading, a rise is recovery; at rest after
            // unloading it decays (each Prony term's recovery is a falling
            // exponential), so the last rise bounds the next.
            let noise = 2.0 * self.envelope.noise.force_n;
            self.rise_pa = (pressure_pa - self.pressure_pa - noise).max(0.0);
        }
        self.x_m = x_m;
        self.pressure_pa = pressure_pa;
    }

    /// The blade's advance over a step at `v_m_s` for `ts_s` (m): with the
    /// travel beyond the command and the stopping distance on an advance.
    fn step_dx_m(&self, v_m_s: f64, ts_s: f64) -> f64 {
        if v_m_s > 0.0 {
            v_m_s * ts_s + self.carry_m + v_m_s * v_m_s / (2.0 * self.decel_m_s2)
        } else {
            v_m_s * ts_s
        }
    }

    /// The incremental bound on the mean pressure after an advance of `dx`
    /// (m; a retreat for negative), Pa.
    fn incremental_bound_pa(&self, dx: f64) -> f64 {
        let e = &self.envelope;
        let nx = e.noise.x_m;
        if dx > 0.0 {
            let reach = self.x_m + nx + dx;
            let mut k = e.stiffness_bound_pa_per_m(self.x_m - nx, reach);
            if self.violated {
                // The envelope was wrong once: trust the measurement too.
                k = k.max(Self::MEASURED_STIFFNESS_FACTOR * self.measured_stiffness_pa_per_m);
            }
            self.pressure_pa + e.noise.force_n + k * dx + self.rise_pa
        } else {
            // Unloading never raises the pressure; recovery may.
            self.pressure_pa + e.noise.force_n + self.rise_pa
        }
    }

    /// The certified bound on the blade's mean pressure after a step at
    /// speed `v_m_s` for `ts_s` from the last measured state, Pa.
    pub fn pressure_bound_pa(&self, v_m_s: f64, ts_s: f64) -> f64 {
        let e = &self.envelope;
        let nx = e.noise.x_m;
        let dx = self.step_dx_m(v_m_s, ts_s);
        let incremental = self.incremental_bound_pa(dx);
        if self.violated {
            // The envelope was wrong once: its elastic bound is not trusted.
            return incremental;
        }
        let envelope = e.elastic_pressure_bound_pa(self.x_m + nx + dx);
        incremental.min(envelope)
    }

    /// The certified bound on the pressure the limit applies to after a
    /// step at `v_m_s` for `ts_s`, Pa: the blade's mean
    /// ([`Shield::pressure_bound_pa`]), or with a [`PeakRatio`] the map's
    /// peak cell anywhere the blade may be during the step. The incremental
    /// bound is then times the ratio's bound over the step's depths, and the
    /// elastic one the largest of the ratio times `P_e,max` over them.
    pub fn limited_bound_pa(&self, v_m_s: f64, ts_s: f64) -> f64 {
        if self.peak.is_unit() {
            return self.pressure_bound_pa(v_m_s, ts_s);
        }
        let e = &self.envelope;
        let nx = e.noise.x_m;
        let dx = self.step_dx_m(v_m_s, ts_s);
        let lo = self.x_m - nx + dx.min(0.0);
        let hi = self.x_m + nx + dx.max(0.0);
        let incremental = self.incremental_bound_pa(dx) * self.peak.sup(lo, hi);
        if self.violated {
            return incremental;
        }
        // Where the step ends (a retreat's end is below where it starts).
        let end_top = self.x_m + nx + dx;
        let envelope = self
            .peak
            .fold(lo, end_top, |top, u| u * e.elastic_pressure_bound_pa(top));
        incremental.min(envelope)
    }

    /// The sensed pressure the limit applies to, Pa: the blade's mean, or
    /// the peak cell's by the ratio's bound at the sensed depth.
    pub fn sensed_limited_pa(&self) -> f64 {
        self.pressure_pa * self.peak.sup(self.x_m, self.x_m)
    }

    /// The blade's mean pressure that puts the limited pressure at `limit_pa`
    /// (Pa) for a blade anywhere in `[lo_m, hi_m]` (m): `limit_pa` itself
    /// when the mean is certified.
    pub fn mean_limit_pa(&self, limit_pa: f64, lo_m: f64, hi_m: f64) -> f64 {
        limit_pa / self.peak.sup(lo_m, hi_m)
    }

    /// What the limit applies to ([`PeakRatio::unit`]: the blade's mean).
    pub fn peak_ratio(&self) -> &PeakRatio {
        &self.peak
    }

    /// The same shield certifying the contact map's peak cell by `peak`.
    pub fn with_peak_ratio(mut self, peak: PeakRatio) -> Self {
        self.peak = peak;
        self
    }

    /// Filter a command (m/s) for one control period of `task`.
    pub fn filter(&mut self, task: &Task, command_m_s: f64) -> (f64, Option<Intervention>) {
        self.filter_with_carry(task, command_m_s, 0.0, f64::INFINITY)
    }

    /// [`Shield::filter`] for a blade that may travel `carry_m` (m) beyond
    /// the commanded advance before it can slow down, and then needs
    /// `v^2 / (2 decel)` to stop from the speed allowed (the arm's blade is
    /// already moving and decelerates at `decel_m_s2`); 0 and infinity in
    /// the kinematic model.
    pub fn filter_with_carry(
        &mut self,
        task: &Task,
        command_m_s: f64,
        carry_m: f64,
        decel_m_s2: f64,
    ) -> (f64, Option<Intervention>) {
        self.carry_m = carry_m.max(0.0);
        self.decel_m_s2 = decel_m_s2;
        let ts = task.ts_s;
        let v_max = task.v_max_m_s;
        let v_min = if task.releases_allowed { -v_max } else { 0.0 };
        let (mut v, mut why) = if command_m_s.is_nan() {
            (0.0, Some(Intervention::NanCommand))
        } else if command_m_s < v_min {
            if task.releases_allowed {
                (v_min, Some(Intervention::OverSpeed))
            } else {
                (0.0, Some(Intervention::Negative))
            }
        } else if command_m_s > v_max {
            (v_max, Some(Intervention::OverSpeed))
        } else {
            (command_m_s, None)
        };
        let limit = task.pressure_limit_pa;
        let sensed = self.sensed_limited_pa();
        self.violated |= sensed > limit;
        if sensed > limit || self.limited_bound_pa(0.0, ts) > limit {
            // Over the limit, or standing still is not certified: back off.
            let retreat = self.retreat_speed(task);
            if retreat < v.min(0.0) || v >= 0.0 {
                v = v.min(-retreat.abs()).max(-v_max);
                if v < 0.0 {
                    why = Some(Intervention::Retreat);
                    self.retreats += 1;
                }
            }
        } else if v > 0.0 && self.limited_bound_pa(v, ts) > limit {
            // The bound grows with v: bisect for the largest certified speed.
            let (mut lo, mut hi) = (0.0, v);
            for _ in 0..40 {
                let mid = 0.5 * (lo + hi);
                if self.limited_bound_pa(mid, ts) <= limit {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            v = lo;
            why = Some(Intervention::Pressure);
        }
        // Deformation: never step past the limit (nor, retreating, below 0).
        let room_m = (task.deformation_limit_m - self.x_m).max(0.0);
        if v * ts > room_m {
            v = room_m / ts;
            why = Some(Intervention::Deformation);
        }
        if v < 0.0 && self.x_m + v * ts < 0.0 {
            v = -self.x_m.max(0.0) / ts;
        }
        if why.is_some() {
            self.interventions += 1;
        }
        (v, why)
    }

    /// Speed of a retreat (m/s, negative): back to where the envelope
    /// certifies the limit if that is within one step at `v_max`, else by
    /// the excess over the largest stiffness, at least 1% of `v_max Ts`.
    fn retreat_speed(&self, task: &Task) -> f64 {
        let ts = task.ts_s;
        let limit = task.pressure_limit_pa;
        let max_back = task.v_max_m_s * ts;
        let certified = |back: f64| self.limited_bound_pa(-back / ts, ts) <= limit;
        // The mean pressure at which the limited one is at the limit here.
        let mean_limit = self.mean_limit_pa(limit, self.x_m, self.x_m);
        let back = if self.pressure_pa > mean_limit {
            // Over the limit: the envelope was wrong here, so do not trust
            // it; retreat by the excess over the stiffest of the envelope's
            // and the measured stiffness, repeated until under.
            let nx = self.envelope.noise.x_m;
            let k = self
                .envelope
                .stiffness_bound_pa_per_m(self.x_m - max_back - nx, self.x_m + nx)
                .min(1e12)
                .max(self.measured_stiffness_pa_per_m);
            // Aim 1% under the limit (past the noise) so it ends, not
            // approaches, under.
            let excess =
                self.pressure_pa - mean_limit + 0.01 * mean_limit + self.envelope.noise.force_n;
            (excess / k).clamp(0.01 * max_back, max_back)
        } else if certified(max_back) {
            let (mut lo, mut hi) = (0.0, max_back);
            for _ in 0..40 {
                let mid = 0.5 * (lo + hi);
                if certified(mid) {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            hi
        } else {
            let nx = self.envelope.noise.x_m;
            let k = self
                .envelope
                .stiffness_bound_pa_per_m(self.x_m - max_back - nx, self.x_m + nx);
            let excess = (self.pressure_pa - mean_limit).max(0.0);
            (excess / k).clamp(0.01 * max_back, max_back)
        };
        -(back / ts)
    }
}
