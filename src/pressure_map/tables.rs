//! Tables of the map over depth (the peak-to-mean ratio, flat and tilted)
//! and an episode's worst cell.

use crate::tissue::Tissue;

use super::{solve, BladePose, MapConfig};

/// The map's peak-to-mean ratio of a flat, untilted blade over depths, for
/// one tissue: solved once, read at every step.
#[derive(Clone, Debug, PartialEq)]
pub struct RatioTable {
    /// The map's settings.
    pub config: MapConfig,
    /// Cells across and along.
    pub cells: (usize, usize),
    depth_m: Vec<f64>,
    ratio: Vec<f64>,
    /// The peak cell at each depth, up to the blade's two mirror symmetries
    /// (the cell nearest the first corner among equal peaks).
    peak_cell: Vec<Option<(usize, usize)>>,
}

impl RatioTable {
    /// The ratios of `tissue` at `n` depths evenly up to `max_depth_m` (m).
    pub fn new(tissue: &Tissue, cfg: &MapConfig, max_depth_m: f64, n: usize) -> Self {
        let n = n.max(2);
        let max = max_depth_m.max(1e-6);
        let depths: Vec<f64> = (1..=n).map(|k| max * k as f64 / n as f64).collect();
        Self::at_depths(tissue, cfg, &depths)
    }

    /// The ratios of `tissue` at `depths_m` (m, increasing, positive; at
    /// least two), each map warm-started from the one before.
    pub fn at_depths(tissue: &Tissue, cfg: &MapConfig, depths_m: &[f64]) -> Self {
        let mut warm: Option<Vec<f64>> = None;
        let mut depth_m = Vec::with_capacity(depths_m.len());
        let mut ratio = Vec::with_capacity(depths_m.len());
        let mut peak_cell = Vec::with_capacity(depths_m.len());
        for &d in depths_m {
            let pose = BladePose {
                depth_m: d,
                ..BladePose::default()
            };
            let map = solve(tissue, cfg, &pose, 1e-10, warm.as_deref());
            let mean = map.mean_pa();
            peak_cell.push(map.peak_cell_folded());
            depth_m.push(d);
            ratio.push(if mean > 0.0 {
                map.peak_pa() / mean
            } else {
                1.0
            });
            warm = Some(map.deflection_m);
        }
        Self {
            config: *cfg,
            cells: cfg.cells(),
            depth_m,
            ratio,
            peak_cell,
        }
    }

    /// The ratios of `tissue` from contact to `max_depth_m` (m): at 1 um
    /// (the small-strain limit) and at `n` depths evenly up to it.
    pub fn from_contact(tissue: &Tissue, cfg: &MapConfig, max_depth_m: f64, n: usize) -> Self {
        Self::at_depths(tissue, cfg, &Self::contact_depths(max_depth_m, n))
    }

    /// The depths of [`RatioTable::from_contact`], m: 1 um, then `n` evenly
    /// up to `max_depth_m`.
    pub(crate) fn contact_depths(max_depth_m: f64, n: usize) -> Vec<f64> {
        let max = max_depth_m.max(1e-5);
        let n = n.max(1);
        let mut depths = vec![1e-6];
        depths.extend((1..=n).map(|k| max * k as f64 / n as f64));
        depths
    }

    /// The peak cell's pressure for a blade at `x_m` (m) whose mean
    /// pressure is `pressure_pa` (Pa): the mean itself out of contact.
    #[inline]
    pub fn peak_cell_pa(&self, x_m: f64, pressure_pa: f64) -> f64 {
        peak_in_contact(x_m, pressure_pa, || self.peak_over_mean(x_m))
    }

    /// The tabulated depths (m) and their peak-to-mean ratios.
    pub fn points(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.depth_m.iter().copied().zip(self.ratio.iter().copied())
    }

    /// The lumped model's own map: every cell at the mean pressure (ratio
    /// 1 at every depth), for comparison.
    pub fn uniform(cfg: &MapConfig) -> Self {
        Self {
            config: *cfg,
            cells: cfg.cells(),
            depth_m: vec![0.0, 1.0],
            ratio: vec![1.0, 1.0],
            peak_cell: vec![None, None],
        }
    }

    /// Whether one cell is the peak at every tabulated depth (then the
    /// peak-cell trace is that cell's own, not an envelope over cells).
    pub fn one_peak_cell(&self) -> bool {
        self.peak_cell.windows(2).all(|w| w[0] == w[1])
    }

    /// The peak cell's pressure over the mean at depth `x_m`, m (linear
    /// between the table's depths, its first ratio below them, its last
    /// beyond).
    pub fn peak_over_mean(&self, x_m: f64) -> f64 {
        let (lo, hi, f) = bracket(&self.depth_m, x_m);
        self.ratio[lo] + f * (self.ratio[hi] - self.ratio[lo])
    }
}

/// `pressure_pa` (Pa) times the map's peak-to-mean `ratio` for a blade in
/// contact at `x_m` (m); the pressure itself out of contact.
#[inline]
fn peak_in_contact(x_m: f64, pressure_pa: f64, ratio: impl FnOnce() -> f64) -> f64 {
    if x_m > 0.0 && pressure_pa > 0.0 {
        ratio() * pressure_pa
    } else {
        pressure_pa
    }
}

/// What the map of a tilted blade gives, over the blade's mean pressure.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TiltRatios {
    /// The peak cell's pressure over the mean.
    pub peak_over_mean: f64,
    /// The tip's end row ([`super::PressureMap::end_rows_pa`]) over the mean.
    pub tip_over_mean: f64,
    /// The heel's end row over the mean.
    pub heel_over_mean: f64,
}

impl TiltRatios {
    /// `(tip - heel) / (tip + heel)`: positive when the tip is loaded more,
    /// 0 for a square blade on a flat fold (and out of contact).
    pub fn imbalance(&self) -> f64 {
        let sum = self.tip_over_mean + self.heel_over_mean;
        if sum > 0.0 {
            (self.tip_over_mean - self.heel_over_mean) / sum
        } else {
            0.0
        }
    }
}

/// The map of a blade tilted about its width against the fold's surface
/// (its tilt relative to the surface, rad, positive: tip deeper) over
/// depths, for one tissue: the peak cell and the two end rows over the
/// mean, solved once and read at every step (bilinear, held at the
/// table's edges). Tilts of either sign come from the solved non-negative
/// ones by the blade's mirror symmetry (tip and heel swap).
#[derive(Clone, Debug, PartialEq)]
pub struct TiltTable {
    /// The map's settings.
    pub config: MapConfig,
    depth_m: Vec<f64>,
    /// Non-negative relative tilts, rad, increasing from 0.
    tilt_rad: Vec<f64>,
    /// `[depth][tilt]`, row-major by depth.
    ratios: Vec<TiltRatios>,
}

impl TiltTable {
    /// The table of `tissue` at `RatioTable::contact_depths``(max_depth_m,
    /// n_depths)` and `n_tilts` relative tilts evenly from 0 to
    /// `max_tilt_rad` (rad).
    pub fn new(
        tissue: &Tissue,
        cfg: &MapConfig,
        max_depth_m: f64,
        n_depths: usize,
        max_tilt_rad: f64,
        n_tilts: usize,
    ) -> Self {
        let depth_m = RatioTable::contact_depths(max_depth_m, n_depths);
        let n_t = n_tilts.max(2);
        let max_t = max_tilt_rad.abs().max(1e-6);
        let tilt_rad: Vec<f64> = (0..n_t)
            .map(|j| max_t * j as f64 / (n_t - 1) as f64)
            .collect();
        let mut ratios = vec![
            TiltRatios {
                peak_over_mean: 1.0,
                tip_over_mean: 1.0,
                heel_over_mean: 1.0,
            };
            depth_m.len() * n_t
        ];
        for (j, &t) in tilt_rad.iter().enumerate() {
            let mut warm: Option<Vec<f64>> = None;
            for (d_i, &d) in depth_m.iter().enumerate() {
                let pose = BladePose {
                    depth_m: d,
                    tilt_along_rad: t,
                    tilt_across_rad: 0.0,
                };
                let map = solve(tissue, cfg, &pose, 1e-10, warm.as_deref());
                let mean = map.mean_pa();
                if mean > 0.0 {
                    let (mut heel, mut tip) = map.end_rows_pa();
                    if t == 0.0 {
                        // A square blade is its own mirror image: its ends
                        // differ by the solver's rounding only.
                        let both = 0.5 * (heel + tip);
                        (heel, tip) = (both, both);
                    }
                    ratios[d_i * n_t + j] = TiltRatios {
                        peak_over_mean: map.peak_pa() / mean,
                        tip_over_mean: tip / mean,
                        heel_over_mean: heel / mean,
                    };
                }
                warm = Some(map.deflection_m);
            }
        }
        Self {
            config: *cfg,
            depth_m,
            tilt_rad,
            ratios,
        }
    }

    /// The ratios at depth `x_m` (m) and relative tilt `tilt_rad` (rad).
    pub fn at(&self, x_m: f64, tilt_rad: f64) -> TiltRatios {
        let n_t = self.tilt_rad.len();
        let (d_lo, d_hi, fd) = bracket(&self.depth_m, x_m);
        let (t_lo, t_hi, ft) = bracket(&self.tilt_rad, tilt_rad.abs());
        let get = |d: usize, t: usize| self.ratios[d * n_t + t];
        let lerp = |a: TiltRatios, b: TiltRatios, f: f64| TiltRatios {
            peak_over_mean: a.peak_over_mean + f * (b.peak_over_mean - a.peak_over_mean),
            tip_over_mean: a.tip_over_mean + f * (b.tip_over_mean - a.tip_over_mean),
            heel_over_mean: a.heel_over_mean + f * (b.heel_over_mean - a.heel_over_mean),
        };
        let lo = lerp(get(d_lo, t_lo), get(d_lo, t_hi), ft);
        let hi = lerp(get(d_hi, t_lo), get(d_hi, t_hi), ft);
        let r = lerp(lo, hi, fd);
        if tilt_rad < 0.0 {
            // The mirror image: the heel is the deeper end.
            TiltRatios {
                tip_over_mean: r.heel_over_mean,
                heel_over_mean: r.tip_over_mean,
                ..r
            }
        } else {
            r
        }
    }

    /// The peak cell's pressure for a blade at `x_m` (m) and relative tilt
    /// `tilt_rad` (rad) whose mean pressure is `pressure_pa` (Pa): the
    /// mean itself out of contact.
    #[inline]
    pub fn peak_cell_pa(&self, x_m: f64, tilt_rad: f64, pressure_pa: f64) -> f64 {
        peak_in_contact(x_m, pressure_pa, || self.at(x_m, tilt_rad).peak_over_mean)
    }
}

/// The interval of increasing `grid` holding `x`, and where in it: held at
/// the ends (a one-point grid is held everywhere).
fn bracket(grid: &[f64], x: f64) -> (usize, usize, f64) {
    let n = grid.len();
    if n < 2 || x <= grid[0] {
        return (0, 0, 0.0);
    }
    match grid.iter().position(|&g| g >= x) {
        None => (n - 1, n - 1, 0.0),
        Some(k) => (k - 1, k, (x - grid[k - 1]) / (grid[k] - grid[k - 1])),
    }
}

/// An episode's worst cell: the largest peak-cell pressure over its steps
/// and the blade's mean pressure at that step, Pa. The map distributes the
/// lumped fold's force (its mean is the lumped pressure), so every result
/// and the shield's certificate keep their meaning.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct WorstCell {
    /// Largest peak-cell pressure, Pa.
    pub peak_cell_pa: f64,
    /// The blade's mean pressure at that step, Pa.
    pub mean_pa: f64,
    /// Their ratio there.
    pub peak_over_mean: f64,
    /// The blade's depth there, m.
    pub depth_m: f64,
}

/// The worst cell of an episode of `(depth m, mean pressure Pa)` steps.
pub fn worst_cell(table: &RatioTable, steps: impl IntoIterator<Item = (f64, f64)>) -> WorstCell {
    let mut w = WorstCell::default();
    for (x_m, mean_pa) in steps {
        if !(x_m > 0.0 && mean_pa > 0.0) {
            continue;
        }
        let r = table.peak_over_mean(x_m);
        if r * mean_pa > w.peak_cell_pa {
            w = WorstCell {
                peak_cell_pa: r * mean_pa,
                mean_pa,
                peak_over_mean: r,
                depth_m: x_m,
            };
        }
    }
    w
}
