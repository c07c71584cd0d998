//! The pressure under the blade: a contact map of the fold's surface.
//!
//! The lumped fold gives one force, so its pressure (force over the blade's
//! 8 cm^2) is uniform by definition. Here the fold's surface under and
//! around the blade is a grid of square cells. Each cell carries the
//! tissue's own 1-D law (the Ogden or tabulated stress at the cell's own
//! compression `w`), and neighbours are coupled by a shear layer
//! (Pasternak's two-parameter foundation):
//!
//! ```text
//! p_i = P(w_i) + (G / h^2) (4 w_i - sum of the 4 neighbours' w)
//! ```
//!
//! with `h` the cell edge and `G` the shear layer's stiffness, N/m. A rigid
//! flat blade pressed evenly then concentrates pressure at its edges, as an
//! elastic body does, over a decay length `lambda = sqrt(G / k)` (`k` the
//! small-strain stiffness `dP/dw`, Pa/m). `G` is set through that length:
//! `lambda = 0.19 L0` by default, fitted to a finite-element solution of a
//! rigid 20 mm blade on a 20 mm elastic layer (`scripts/fem_punch.py`,
//! scikit-fem: 0.188-0.191 for Poisson ratios 0.45-0.49; Vlasov's linear
//! mode would give 1/3). On a 60 mm layer the same fit gives 0.20, but the
//! foundation then puts too much of the force at the edges (centre over
//! mean 0.45 against the FEM's 0.64).
//!
//! The blade is a box with rounded edges (three parry3d boxes and twelve
//! capsules) at any pose over the fold, whose surface may be curved (a cylinder along
//! the blade's length, the crown of a gyrus). Each cell's penetration is a
//! parry3d ray cast from inside the tissue to the blade along the
//! retraction axis. Contact is unilateral: a cell is pressed by the blade
//! (`w_i` = its penetration, `p_i >= 0`) or free (`p_i = 0`, `w_i` above the
//! blade's surface), solved by projected successive over-relaxation with a
//! Newton step on the nonlinear law per cell. Cells outside the map are
//! undeformed.
//!
//! Frame (m): the fold's surface frame, `x` across the blade, `y` into the
//! tissue along the retraction axis, `z` along the blade towards its tip;
//! the undeformed surface passes through the origin.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rapier3d::math::Vector as G3;
use rapier3d::parry::query::{Ray, RayCast};
use rapier3d::parry::shape::{Capsule, Cuboid};
use serde::{Deserialize, Serialize};

use crate::tissue::Tissue;

/// How the map is built.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MapConfig {
    /// Cell edge, m. Default 2 mm.
    pub cell_m: f64,
    /// Free surface mapped around the blade on every side, m. Default
    /// 40 mm (3.5 decay lengths of the clinical fold, `L0` = 60 mm).
    pub margin_m: f64,
    /// The blade's contact face across (x), m. Default 20 mm (the URDF's
    /// blade: 20 x 40 mm, 8 cm^2).
    pub blade_width_m: f64,
    /// The blade's contact face along (z), m. Default 40 mm.
    pub blade_length_m: f64,
    /// The blade's thickness (y), m. Default 2 mm.
    pub blade_thickness_m: f64,
    /// Radius of the blade's edges, m (at most half its thickness).
    /// Default 0.5 mm.
    pub edge_radius_m: f64,
    /// The shear layer's decay length over the fold's depth `L0`,
    /// dimensionless. Default 0.19 (the FEM fit, `scripts/fem_punch.py`).
    pub decay_length_over_l0: f64,
    /// Radius of the fold's surface across the blade (a cylinder along
    /// z), m; infinite for a flat surface. Default infinite.
    pub surface_radius_m: f64,
}

impl Default for MapConfig {
    fn default() -> Self {
        Self {
            cell_m: 2e-3,
            margin_m: 40e-3,
            blade_width_m: 20e-3,
            blade_length_m: 40e-3,
            blade_thickness_m: 2e-3,
            edge_radius_m: 0.5e-3,
            decay_length_over_l0: DECAY_LENGTH_OVER_L0,
            surface_radius_m: f64::INFINITY,
        }
    }
}

impl MapConfig {
    /// Check every setting; errors name the `map.` field and its value.
    pub fn validate(&self) -> crate::Result<()> {
        let bad = |field: &str, value: f64, reason: &str| {
            Err(crate::Error::invalid(
                format!("map.{field}"),
                value,
                reason.to_string(),
            ))
        };
        for (field, v) in [
            ("cell_m", self.cell_m),
            ("blade_width_m", self.blade_width_m),
            ("blade_length_m", self.blade_length_m),
            ("blade_thickness_m", self.blade_thickness_m),
            ("decay_length_over_l0", self.decay_length_over_l0),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, v, "must be positive and finite");
            }
        }
        if !(self.margin_m.is_finite() && self.margin_m >= 0.0) {
            return bad("margin_m", self.margin_m, "must be at least 0 and finite");
        }
        if !(self.edge_radius_m >= 0.0 && self.edge_radius_m <= 0.5 * self.blade_thickness_m) {
            return bad(
                "edge_radius_m",
                self.edge_radius_m,
                "must be in [0, blade_thickness_m / 2]",
            );
        }
        // NaN fails too.
        if self
            .surface_radius_m
            .partial_cmp(&(0.5 * self.blade_width_m))
            != Some(std::cmp::Ordering::Greater)
        {
            return bad(
                "surface_radius_m",
                self.surface_radius_m,
                "must exceed half the blade's width (infinite: flat)",
            );
        }
        let (nx, nz) = self.cells();
        if nx * nz > MAX_CELLS {
            return bad(
                "cell_m",
                self.cell_m,
                &format!("gives {nx} x {nz} cells, more than {MAX_CELLS}"),
            );
        }
        Ok(())
    }

    /// Cells across (x) and along (z): an even number each way, so that
    /// cell boundaries fall on the blade's centre lines (and on its edges
    /// when its half-sizes are whole numbers of cells).
    pub fn cells(&self) -> (usize, usize) {
        let margin = (self.margin_m / self.cell_m - 1e-9).ceil().max(0.0);
        let n = |len: f64| 2 * ((0.5 * len / self.cell_m - 1e-9).ceil().max(1.0) + margin) as usize;
        (n(self.blade_width_m), n(self.blade_length_m))
    }
}

/// The shear layer's default decay length over the fold's depth: the
/// finite-element fit of `scripts/fem_punch.py` on a 20 mm layer (0.188 at
/// Poisson ratio 0.45, 0.191 at 0.49).
pub const DECAY_LENGTH_OVER_L0: f64 = 0.19;

/// Most cells a map may have.
pub const MAX_CELLS: usize = 1_000_000;

/// Largest number of solver sweeps per solve.
pub const MAX_SWEEPS: usize = 20_000;

/// Where the blade is: its contact face's centre pressed `depth_m` (m)
/// into the fold along the retraction axis, tilted by `tilt_along_rad`
/// (rad, about the across axis x: positive presses the tip, +z, deeper) and
/// `tilt_across_rad` (rad, about the length axis z: positive presses the
/// +x edge deeper).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BladePose {
    /// Depth of the face's centre below the undeformed surface, m.
    pub depth_m: f64,
    /// Tilt about the across axis, rad.
    pub tilt_along_rad: f64,
    /// Tilt about the length axis, rad.
    pub tilt_across_rad: f64,
}

impl BladePose {
    /// The blade body's pose in the fold's surface frame (the box's centre
    /// half a thickness behind its face).
    pub fn isometry(&self, cfg: &MapConfig) -> Isometry3<f64> {
        // Tilting about the face's centre: +tilt_along moves +z into +y.
        let rot = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -self.tilt_along_rad)
            * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), self.tilt_across_rad);
        let face = Vector3::new(0.0, self.depth_m, 0.0);
        let centre = face + rot * Vector3::new(0.0, -0.5 * cfg.blade_thickness_m, 0.0);
        Isometry3::from_parts(Translation3::from(centre), rot)
    }
}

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
    pub fn peak_cell_folded(&self) -> Option<(usize, usize)> {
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

/// The blade's penetration below the fold's undeformed surface per cell, m,
/// by a parry3d ray cast along the retraction axis (`-inf` where the blade
/// is not over the cell).
pub fn penetration(cfg: &MapConfig, pose: &BladePose) -> (usize, usize, Vec<f64>) {
    let (nx, nz) = cfg.cells();
    let blade = RoundedBox::new(cfg);
    let iso = pose.isometry(cfg);
    // Cast in the blade's own frame (f32 near the origin keeps sub-um
    // precision): from deep in the tissue back along -y.
    let inv = iso.inverse();
    // From just beyond the blade's deepest point (short rays: f32 keeps
    // nanometres).
    let lean = pose.tilt_along_rad.sin().abs() + pose.tilt_across_rad.sin().abs();
    let reach = pose.depth_m.abs()
        + cfg.blade_thickness_m
        + 0.5 * (cfg.blade_width_m + cfg.blade_length_m) * lean
        + 1e-3;
    let h = cfg.cell_m;
    let mut out = vec![f64::NEG_INFINITY; nx * nz];
    let dir = inv * Vector3::new(0.0, -1.0, 0.0);
    let dir = G3::new(dir.x as f32, dir.y as f32, dir.z as f32);
    for k in 0..nz {
        for i in 0..nx {
            let x = -0.5 * nx as f64 * h + (i as f64 + 0.5) * h;
            let z = -0.5 * nz as f64 * h + (k as f64 + 0.5) * h;
            let surface_y = surface_height_m(cfg, x);
            let origin = inv * nalgebra::Point3::new(x, surface_y + reach, z);
            let ray = Ray::new(
                G3::new(origin.x as f32, origin.y as f32, origin.z as f32),
                dir,
            );
            if let Some(t) = blade.cast(&ray, (3.0 * reach) as f32) {
                // The blade's deepest surface point over the cell, below
                // the undeformed surface.
                let hit_y = surface_y + reach - t as f64;
                out[k * nx + i] = hit_y - surface_y;
            }
        }
    }
    (nx, nz, out)
}

/// The blade: a box with rounded edges, as the union of three boxes and
/// twelve capsules (the Minkowski sum of its inner box and a ball), so that
/// each part's ray cast is parry3d's exact one (a `RoundShape` goes through
/// GJK, whose tolerance is tens of micrometres at this scale).
struct RoundedBox {
    boxes: Vec<Cuboid>,
    capsules: Vec<Capsule>,
}

impl RoundedBox {
    fn new(cfg: &MapConfig) -> Self {
        let r = cfg.edge_radius_m;
        let a = (0.5 * cfg.blade_width_m - r).max(0.0) as f32;
        let b = (0.5 * cfg.blade_thickness_m - r).max(0.0) as f32;
        let c = (0.5 * cfg.blade_length_m - r).max(0.0) as f32;
        let rf = r as f32;
        let boxes = vec![
            Cuboid::new(G3::new(a + rf, b, c)),
            Cuboid::new(G3::new(a, b + rf, c)),
            Cuboid::new(G3::new(a, b, c + rf)),
        ];
        let mut capsules = Vec::new();
        if r > 0.0 {
            for s in [-1.0f32, 1.0] {
                for t in [-1.0f32, 1.0] {
                    capsules.push(Capsule::new(
                        G3::new(-a, s * b, t * c),
                        G3::new(a, s * b, t * c),
                        rf,
                    ));
                    capsules.push(Capsule::new(
                        G3::new(s * a, -b, t * c),
                        G3::new(s * a, b, t * c),
                        rf,
                    ));
                    capsules.push(Capsule::new(
                        G3::new(s * a, t * b, -c),
                        G3::new(s * a, t * b, c),
                        rf,
                    ));
                }
            }
        }
        Self { boxes, capsules }
    }

    /// The first hit of `ray` (in the blade's frame), if any.
    fn cast(&self, ray: &Ray, max_toi: f32) -> Option<f32> {
        let id = rapier3d::math::Pose::IDENTITY;
        let boxes = self
            .boxes
            .iter()
            .filter_map(|s| s.cast_ray(&id, ray, max_toi, true));
        let caps = self
            .capsules
            .iter()
            .filter_map(|s| s.cast_ray(&id, ray, max_toi, true));
        boxes.chain(caps).reduce(f32::min)
    }
}

/// The undeformed surface's height at `x`, m: 0 at the crown, receding
/// (negative y) across a curved fold.
fn surface_height_m(cfg: &MapConfig, x_m: f64) -> f64 {
    let r = cfg.surface_radius_m;
    if r.is_finite() {
        -(r - (r * r - x_m * x_m).max(0.0).sqrt())
    } else {
        0.0
    }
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
    pub fn contact_depths(max_depth_m: f64, n: usize) -> Vec<f64> {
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
    /// The tip's end row ([`PressureMap::end_rows_pa`]) over the mean.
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
    /// The table of `tissue` at [`RatioTable::contact_depths`]`(max_depth_m,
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

/// The harm of an episode's worst region under the blade: the ischaemia
/// models run on the peak cell's pressure (the map's peak-to-mean ratio at
/// each step's depth times the lumped pressure) instead of the blade's mean.
/// Both models are monotone in pressure, so this bounds every cell's harm
/// at the map's resolution from above, and is that cell's harm when one
/// cell is the peak at every depth ([`RatioTable::one_peak_cell`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RegionHarm {
    /// Largest ischaemic load of the worst region, min of
    /// complete-ischaemia equivalent ([`crate::ischaemia::IschaemiaState`]).
    pub peak_load_min: f64,
    /// Its infarct probability by the dose model.
    pub infarct_probability: f64,
    /// Its longest continuous time with perfusion pressure (MAP minus the
    /// region's pressure) under the human criterion's threshold, s.
    pub longest_low_rpp_s: f64,
}

/// [`RegionHarm`] of an episode: `steps` are `(t_s, x_m, pressure_pa)` at
/// each step's end (the pressure held over the step, as the clinical books
/// read it), `params` the episode's true ischaemia parameters, `map_mmhg(t)`
/// the mean arterial pressure over the step that starts at `t` (s), and
/// `rpp_threshold_mmhg` the human criterion's threshold. A `table` of ratio
/// 1 ([`RatioTable::uniform`]) gives the lumped model's own harm.
pub fn worst_region_harm(
    table: &RatioTable,
    params: &crate::ischaemia::IschaemiaParams,
    map_mmhg: impl Fn(f64) -> f64,
    rpp_threshold_mmhg: f64,
    steps: impl IntoIterator<Item = (f64, f64, f64)>,
) -> RegionHarm {
    let mut state = crate::ischaemia::IschaemiaState::new();
    let mut low = crate::task::LowPerfusion::default();
    let mut p = *params;
    let mut t_prev = 0.0;
    for (t_s, x_m, pressure_pa) in steps {
        let dt = t_s - t_prev;
        p.map_mmhg = map_mmhg(t_prev);
        let cell_pa = table.peak_cell_pa(x_m, pressure_pa);
        state.advance(&p, cell_pa, dt);
        low.advance(p.map_mmhg, cell_pa, rpp_threshold_mmhg, dt);
        t_prev = t_s;
    }
    RegionHarm {
        peak_load_min: state.peak_load(),
        infarct_probability: state.infarct_probability(&p),
        longest_low_rpp_s: low.longest_s,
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
