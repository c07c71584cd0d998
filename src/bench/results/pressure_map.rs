//! The contact map's validation ([`crate::pressure_map`]): its checks
//! against exact solutions, the finite-element comparison
//! (`scripts/fem_punch.py`), the blade's edges, corners and tilt, the harm
//! of the worst region, and the peak-cell shield's searches and costs.
//! Written by `cargo run --release -p experiments -- pressure_map_figures`
//! (`bench/results/pressure_map.json`) and `python scripts/fem_punch.py
//! --json bench/results/fem_punch.json`; rendered as
//! `docs/results/pressure_map.md`.

use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{sig, Provenance};
use crate::pressure_map::{
    shear_stiffness_n_per_m, small_strain_stiffness_pa_per_m, solve, BladePose, MapConfig,
};
use crate::tissue::{Loading, Tissue};
use crate::{Error, Result};

/// The report's file name in `bench/results/`.
pub const JSON: &str = "pressure_map.json";
/// The finite-element comparison's file name in `bench/results/`.
pub const FEM_JSON: &str = "fem_punch.json";

/// The contact map's figures.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MapFigures {
    /// Where they were measured.
    pub provenance: Provenance,
    /// An evenly pressed blade's centre against the 1-D law.
    pub even_blade: EvenBlade,
    /// A long rigid punch against the foundation's exact solution.
    pub punch: Punch,
    /// A 20 mm blade across a 20 mm fold (the FEM's case).
    pub strip: Strip,
    /// Flat and tilted blades on the default and clinical folds.
    pub cases: Vec<BladeCase>,
    /// The clinical fold's flat blade at three cell sizes.
    pub resolution: Vec<Resolution>,
    /// `eval --preset clinical`: the books against the worst region.
    pub clinical_region: Vec<RegionRow>,
    /// `eval --preset robust --episodes 20`: the mean and the peak cell.
    pub robust: RobustMap,
    /// The peak-cell shield's adversarial searches.
    pub peak_shield: PeakShieldSearch,
    /// What the peak-cell shield costs on the clinical task.
    pub shield_cost: Vec<ShieldCost>,
    /// Harm on the worst region scored by the books.
    pub harm_cell: Vec<HarmCell>,
}

/// An evenly pressed blade (decay length 1 mm): its centre cell against
/// the 1-D law at each depth.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvenBlade {
    /// The depths, m.
    pub depths_m: Vec<f64>,
    /// The largest |centre / law - 1| over them.
    pub max_relative_error: f64,
}

/// A long sharp-edged rigid punch pressed 1 um, across the middle of its
/// length.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Punch {
    /// The cell side, m.
    pub cell_m: f64,
    /// The decay length `sqrt(G / k)`, m.
    pub decay_length_m: f64,
    /// The edge cell's pressure over the centre's.
    pub edge_over_centre: f64,
    /// The foundation's exact discrete value of it.
    pub exact_edge_over_centre: f64,
    /// The centre's pressure, Pa.
    pub centre_pa: f64,
    /// `k w0`, Pa.
    pub k_w0_pa: f64,
    /// The excess line force at one edge, N/m.
    pub excess_n_per_m: f64,
    /// Its exact discrete value `G w0 (1 - r) / h`, N/m.
    pub discrete_n_per_m: f64,
    /// Its continuum value `sqrt(k G) w0`, N/m.
    pub continuum_n_per_m: f64,
}

/// A 20 mm blade pressed 10 um across a 20 mm fold (0.5 mm cells).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Strip {
    /// The centre's pressure over the row's mean.
    pub centre_over_mean: f64,
}

/// The clinical tasks' fold: the default law in compression.
pub fn clinical_fold() -> Tissue {
    Tissue {
        loading: Loading::Compression,
        ..Tissue::default()
    }
}

/// A flat blade `depth_m` into the fold.
pub fn flat(depth_m: f64) -> BladePose {
    BladePose {
        depth_m,
        ..Default::default()
    }
}

impl EvenBlade {
    /// The 20 mm blade pressed 0.1, 1, 3 and 5 mm into the clinical fold
    /// with a 1 mm decay length (its centre ten decay lengths from any
    /// edge): the centre's largest relative error against the 1-D law.
    pub fn measure() -> Self {
        let t = clinical_fold();
        let cfg = MapConfig {
            decay_length_over_l0: 0.05,
            margin_m: 5e-3,
            ..MapConfig::default()
        };
        let depths_m = vec![1e-4, 1e-3, 3e-3, 5e-3];
        let max_relative_error = depths_m
            .iter()
            .map(|&d| {
                let map = solve(&t, &cfg, &flat(d), 1e-12, None);
                (map.pressure_at(0.0, 0.0) / t.stress_pa(d) - 1.0).abs()
            })
            .fold(0.0, f64::max);
        EvenBlade {
            depths_m,
            max_relative_error,
        }
    }
}

impl Punch {
    /// A long sharp-edged strip (0.5 mm cells, 200 mm long) pressed 1 um
    /// (small strain) into the clinical fold: across the middle of its
    /// length the map is the 1-D foundation problem, whose free surface
    /// decays as `r^n` with `r + 1/r = 2 + (h / lambda)^2`.
    pub fn measure() -> Self {
        let t = clinical_fold();
        let cfg = MapConfig {
            cell_m: 0.5e-3,
            blade_length_m: 0.2,
            edge_radius_m: 0.0,
            decay_length_over_l0: 0.1,
            margin_m: 10e-3,
            ..MapConfig::default()
        };
        let map = solve(&t, &cfg, &flat(1e-6), 1e-16, None);
        let k = small_strain_stiffness_pa_per_m(&t);
        let g = shear_stiffness_n_per_m(&t, &cfg);
        let lambda = (g / k).sqrt();
        let h = cfg.cell_m;
        let q = (h / lambda).powi(2);
        let r = 1.0 + 0.5 * q - (q + 0.25 * q * q).sqrt();
        let half = 0.5 * cfg.blade_width_m;
        let centre = map.pressure_at(0.0, 0.0);
        // The blade's own penetration (f32 ray casts: within nanometres of
        // the 1 um commanded).
        let w0 = map.penetration_m[(map.nz / 2) * map.nx + map.nx / 2];
        let row: f64 = (0..map.nx)
            .map(|i| map.pressure_pa[(map.nz / 2) * map.nx + i])
            .sum::<f64>()
            * h;
        Punch {
            cell_m: h,
            decay_length_m: lambda,
            edge_over_centre: map.pressure_at(half - 0.5 * h, 0.0) / centre,
            exact_edge_over_centre: 1.0 + (1.0 - r) / q,
            centre_pa: centre,
            k_w0_pa: k * w0,
            excess_n_per_m: 0.5 * (row - centre * cfg.blade_width_m),
            discrete_n_per_m: g * w0 * (1.0 - r) / h,
            continuum_n_per_m: (k * g).sqrt() * w0,
        }
    }
}

impl Strip {
    /// A rigid 20 mm blade 10 um into a 20 mm layer of the clinical fold
    /// (0.5 mm cells, 200 mm long): the centre's pressure over the middle
    /// row's mean, the figure `scripts/fem_punch.py` solves by finite
    /// elements.
    pub fn measure() -> Self {
        let t = Tissue {
            l0_m: 0.020,
            ..clinical_fold()
        };
        let cfg = MapConfig {
            cell_m: 0.5e-3,
            blade_length_m: 0.2,
            edge_radius_m: 0.0,
            margin_m: 20e-3,
            ..MapConfig::default()
        };
        let map = solve(&t, &cfg, &flat(1e-5), 1e-16, None);
        let k = map.nz / 2;
        let row: f64 = (0..map.nx)
            .map(|i| map.pressure_pa[k * map.nx + i])
            .sum::<f64>()
            * cfg.cell_m;
        Strip {
            centre_over_mean: map.pressure_at(0.0, 0.0) / (row / cfg.blade_width_m),
        }
    }
}

/// A blade's map at 5 mm on 2 mm cells.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BladeCase {
    /// The case in words.
    pub case: String,
    /// The fold's `L0`, m.
    pub l0_m: f64,
    /// The tilt about the blade's width (tip deeper), deg.
    pub tilt_deg: f64,
    /// The centre cell's pressure, Pa.
    pub centre_pa: f64,
    /// The blade's mean pressure, Pa.
    pub mean_pa: f64,
    /// The middle of a long edge's cell, Pa (the flat blade).
    pub edge_pa: f64,
    /// The tip's end cell (on the axis), Pa.
    pub tip_end_pa: f64,
    /// The heel's end cell (on the axis), Pa.
    pub heel_end_pa: f64,
    /// The peak cell over the mean.
    pub peak_over_mean: f64,
    /// Where the peak cell is: `corner`, `edge`, `end` or `inside`.
    pub peak_at: String,
}

/// The clinical fold's flat blade at 5 mm on cells of one size.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Resolution {
    /// The cell side, m.
    pub cell_m: f64,
    /// The peak cell over the mean.
    pub peak_over_mean: f64,
    /// The centre over the mean.
    pub centre_over_mean: f64,
}

/// One controller's clinical episode (`eval --preset clinical --json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RegionRow {
    /// The controller.
    pub controller: String,
    /// The blade's peak mean pressure, mmHg.
    pub peak_mean_mmhg: f64,
    /// The peak cell's pressure, mmHg.
    pub peak_cell_mmhg: f64,
    /// The books' (the blade's mean) peak ischaemic load, min.
    pub books_peak_load_min: f64,
    /// The books' infarct probability.
    pub books_infarct_probability: f64,
    /// The worst region's peak ischaemic load, min.
    pub region_peak_load_min: f64,
    /// The worst region's infarct probability.
    pub region_infarct_probability: f64,
    /// The worst region's longest perfusion under 10 mmHg, s.
    pub region_longest_low_rpp_s: f64,
    /// One cell is the peak at every depth.
    pub one_peak_cell: bool,
}

/// `eval --preset robust`: the largest mean and peak cell over episodes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RobustMap {
    /// Episodes.
    pub episodes: u64,
    /// The blade's mean pressure at the worst cell, mmHg.
    pub mean_mmhg: f64,
    /// The worst cell's pressure, mmHg.
    pub peak_cell_mmhg: f64,
}

/// The peak-cell shield's searches (`task.shield.peak_cell_m` = 2 mm).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PeakShieldSearch {
    /// Tissues drawn over clinical-robust's range.
    pub draws: usize,
    /// Depths each draw is tabulated at.
    pub depths: usize,
    /// The smallest ratio bound over a draw's own ratio.
    pub min_bound_over_ratio: f64,
    /// The kinematic model's cases.
    pub kinematic: Vec<SearchCase>,
    /// The arm's cases.
    pub arm: Vec<SearchCase>,
    /// The kinematic tolerance on the limit.
    pub kinematic_tolerance: f64,
    /// The arm's tolerance on the limit.
    pub arm_tolerance: f64,
    /// At v_max for 5 min on the clinical task, the deepest the blade goes
    /// under the mean's shield, m.
    pub v_max_reach_mean_shield_m: f64,
    /// The same under the peak cell's, m.
    pub v_max_reach_peak_shield_m: f64,
}

/// One case of a search: its worst true peak cell over the limit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SearchCase {
    /// The case (task, patient, horizon).
    pub case: String,
    /// The worst peak cell over the limit.
    pub worst_over_limit: f64,
    /// The adversary that reached it.
    pub by: String,
}

/// Eq. 1 on the clinical task under one shield.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShieldCost {
    /// The peak cell's edge, m (None: the mean's shield).
    pub peak_cell_m: Option<f64>,
    /// The blade's depth at the end, m.
    pub x_end_m: f64,
    /// The exposure's depth, m.
    pub x_d_m: f64,
    /// The blade's peak mean pressure, mmHg.
    pub peak_mean_mmhg: f64,
    /// The peak cell's pressure (2 mm cells under the mean's shield), mmHg.
    pub peak_cell_mmhg: f64,
    /// The cost, s.
    pub j_s: f64,
    /// The worst region's infarct probability.
    pub region_infarct_probability: f64,
    /// The evaluation's wall time, s (this machine, shared).
    pub wall_s: f64,
}

/// Eq. 1 and the reference optimum on the clinical task with harm scored
/// on one region.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HarmCell {
    /// The harm cell's edge, m (None: the blade's mean).
    pub harm_cell_m: Option<f64>,
    /// Eq. 1's cost, s.
    pub eq1_j_s: f64,
    /// Eq. 1 succeeds.
    pub eq1_success: bool,
    /// The reference optimum's cost, s.
    pub j_opt_s: f64,
}

/// The finite-element comparison (`scripts/fem_punch.py --json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FemPunch {
    /// Where it was computed.
    pub provenance: Provenance,
    /// The scikit-fem version.
    pub scikit_fem: String,
    /// The run's wall time, s.
    pub wall_s: f64,
    /// One row per layer depth and Poisson ratio.
    pub rows: Vec<FemRow>,
}

/// The FEM's rigid 20 mm blade on one layer.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FemRow {
    /// The layer's depth H, m.
    pub layer_depth_m: f64,
    /// Poisson's ratio.
    pub poisson_ratio: f64,
    /// The force over `k 2a w0`.
    pub force_over_k_2a_w0: f64,
    /// The decay length that reproduces the force, m.
    pub decay_length_m: f64,
    /// The FEM's centre pressure over the mean.
    pub centre_over_mean: f64,
    /// The foundation's centre over mean at that decay length.
    pub foundation_centre_over_mean: f64,
}

fn mm(m: f64) -> String {
    format!("{:.1}", m * 1e3)
}

/// The page, from `pressure_map.json` and `fem_punch.json` in `dir`.
pub fn page(dir: &Path) -> Result<String> {
    let m: MapFigures = super::load(&dir.join(JSON))?;
    let fem: FemPunch = super::load(&dir.join(FEM_JSON))?;
    let fem_ref = fem
        .rows
        .iter()
        .find(|r| (r.layer_depth_m - 0.02).abs() < 1e-9 && (r.poisson_ratio - 0.45).abs() < 1e-9)
        .ok_or_else(|| {
            Error::config(
                dir.join(FEM_JSON).display().to_string(),
                "rows: no row of a 20 mm layer at Poisson ratio 0.45 (the map's reference)",
            )
        })?;
    let mut s = String::from("# The contact map's validation\n\n");
    let _ = writeln!(
        s,
        "{}\n",
        m.provenance.line("bench/results/pressure_map.json")
    );
    let _ = writeln!(
        s,
        "What the figures mean is on [the contact map's page](../pressure_map.md). \
         The wall times are of a machine other builds shared.\n"
    );
    let p = &m.punch;
    let _ = writeln!(
        s,
        "## Checks against exact solutions\n\n| check | map | reference |\n|---|---:|---:|\n\
         | centre of an evenly pressed blade (decay length 1 mm), {}-{} mm deep | the 1-D law to \
         {:.4}% | within 0.1% |\n\
         | edge cell over centre of a long rigid punch, 1 um deep, decay {} mm, {} mm cells | {:.4} \
         | {:.4}, the foundation's exact discrete solution |\n\
         | the same punch's centre pressure | {} Pa | `k w0` = {} Pa |\n\
         | its excess line force at one edge | {:.3e} N/m | {:.3e} N/m discrete \
         (`G w0 (1 - r) / h`); {:.3e} continuum (`sqrt(k G) w0`) |\n\
         | centre over mean pressure, 20 mm blade across a 20 mm fold, 10 um deep | {:.3} | \
         {:.3}, FEM (below) |\n",
        sig(m.even_blade.depths_m.first().copied().unwrap_or(0.0) * 1e3, 1),
        sig(m.even_blade.depths_m.last().copied().unwrap_or(0.0) * 1e3, 1),
        m.even_blade.max_relative_error * 100.0,
        sig(p.decay_length_m * 1e3, 2),
        sig(p.cell_m * 1e3, 1),
        p.edge_over_centre,
        p.exact_edge_over_centre,
        sig(p.centre_pa, 5),
        sig(p.k_w0_pa, 5),
        p.excess_n_per_m,
        p.discrete_n_per_m,
        p.continuum_n_per_m,
        m.strip.centre_over_mean,
        fem_ref.centre_over_mean,
    );
    let _ = writeln!(
        s,
        "## The finite-element comparison\n\n{}\n\nscikit-fem {}, {:.0} s. A rigid frictionless \
         20 mm blade pressed 10 um into a linear elastic layer: plane strain, on a sliding base, \
         linear triangles of 0.1 mm at the surface.\n\n\
         | layer depth H | Poisson ratio | force / (k 2a w0) | fitted decay length | decay / H | \
         FEM centre / mean | foundation centre / mean at that decay |\n\
         |---:|---:|---:|---:|---:|---:|---:|",
        fem.provenance.line("bench/results/fem_punch.json"),
        fem.scikit_fem,
        fem.wall_s,
    );
    for r in &fem.rows {
        let _ = writeln!(
            s,
            "| {:.0} mm | {:.2} | {:.3} | {:.2} mm | {:.3} | {:.3} | {:.3} |",
            r.layer_depth_m * 1e3,
            r.poisson_ratio,
            r.force_over_k_2a_w0,
            r.decay_length_m * 1e3,
            r.decay_length_m / r.layer_depth_m,
            r.centre_over_mean,
            r.foundation_centre_over_mean
        );
    }
    let _ = writeln!(
        s,
        "\n## Edges, corners and tilt\n\n2 mm cells, 5 mm deep; the end cells are on the \
         blade's axis, the edge cell at the middle of a long side.\n\n\
         | case | fold `L0` | tilt about the width | centre | edge | tip end | heel end | \
         peak / mean |\n|---|---:|---:|---:|---:|---:|---:|---:|"
    );
    for c in &m.cases {
        let _ = writeln!(
            s,
            "| {} | {} mm | {} deg | {:.0} Pa ({:.3} x mean) | {:.0} Pa | {:.0} Pa | {:.0} Pa | \
             {:.2} (at {} cell) |",
            c.case,
            mm(c.l0_m),
            c.tilt_deg,
            c.centre_pa,
            c.centre_pa / c.mean_pa,
            c.edge_pa,
            c.tip_end_pa,
            c.heel_end_pa,
            c.peak_over_mean,
            if c.peak_at == "inside" {
                "an inside".into()
            } else {
                format!("a {}", c.peak_at)
            }
        );
    }
    let _ = writeln!(
        s,
        "\nThe clinical fold (`L0` 60 mm), flat blade at 5 mm, by cell size:\n\n\
         | cell | peak / mean | centre / mean |\n|---:|---:|---:|"
    );
    for r in &m.resolution {
        let _ = writeln!(
            s,
            "| {} mm | {:.2} | {:.3} |",
            sig(r.cell_m * 1e3, 1),
            r.peak_over_mean,
            r.centre_over_mean
        );
    }
    let _ = writeln!(
        s,
        "\n## Harm by region\n\n`eval --preset clinical --json` (2 mm cells):\n\n\
         | controller | mean pressure (peak) | peak cell | peak load (min) | infarct probability | \
         longest perfusion under 10 mmHg (s) |\n|---|---:|---:|---:|---:|---:|"
    );
    for r in &m.clinical_region {
        let _ = writeln!(
            s,
            "| {}, blade mean (the books) | {:.2} mmHg | | {:.2} | {:.3} | |\n\
             | {}, worst region ({}) | | {:.1} mmHg | {:.1} | {:.3} | {:.0} |",
            r.controller,
            r.peak_mean_mmhg,
            r.books_peak_load_min,
            r.books_infarct_probability,
            r.controller,
            if r.one_peak_cell {
                "one cell, the peak at every depth"
            } else {
                "the peak cell of each depth"
            },
            r.peak_cell_mmhg,
            r.region_peak_load_min,
            r.region_infarct_probability,
            r.region_longest_low_rpp_s
        );
    }
    let _ = writeln!(
        s,
        "\n`eval --preset robust --episodes {}`: a mean of {:.1} mmHg where the worst cell, \
         {:.1} mmHg, was reached.",
        m.robust.episodes, m.robust.mean_mmhg, m.robust.peak_cell_mmhg
    );
    let ps = &m.peak_shield;
    let _ = writeln!(
        s,
        "\n## The peak-cell shield's searches\n\n2 mm cells; the true peak cell is each step's \
         pressure times the actual tissue's own ratio, tabulated at other depths than the \
         shield's. The ratio bound over the ratio, {} clinical-robust draws (mu, alpha, L0) at \
         {} depths each: at least {:.3} (never below 1).\n\n\
         | search | case | worst peak cell / limit | by |\n|---|---|---:|---|",
        ps.draws, ps.depths, ps.min_bound_over_ratio
    );
    for (kind, cases, tol) in [
        (
            "kinematic: v_max, creep then jump, release and return, 8 bursts, 8 piecewise, a \
             cross-entropy search",
            &ps.kinematic,
            ps.kinematic_tolerance,
        ),
        (
            "through the arm: v_max, release and return, 3 bursts",
            &ps.arm,
            ps.arm_tolerance,
        ),
    ] {
        for c in cases {
            let _ = writeln!(
                s,
                "| {kind} (tolerance {tol}) | {} | {:.3} | {} |",
                c.case, c.worst_over_limit, c.by
            );
        }
    }
    let _ = writeln!(
        s,
        "\nAt v_max for 5 min (kinematic, clinical) the blade goes {} mm deep under the mean's \
         shield and {} mm under the peak cell's.",
        sig(ps.v_max_reach_mean_shield_m * 1e3, 4),
        sig(ps.v_max_reach_peak_shield_m * 1e3, 3)
    );
    let _ = writeln!(
        s,
        "\n## What the peak-cell shield costs\n\n`eval --preset clinical --config peak.toml \
         --json`, Eq. 1, a 15-min hold:\n\n\
         | shield | cell | blade at the end | mean pressure (peak) | peak cell | `J` (s) | worst \
         region's infarct probability | episode wall (s) |\n|---|---:|---:|---:|---:|---:|---:|---:|"
    );
    for c in &m.shield_cost {
        let _ = writeln!(
            s,
            "| {} | {} | {} mm{} | {:.2} mmHg | {:.1} mmHg | {:.1} | {:.3} | {:.2} |",
            if c.peak_cell_m.is_some() {
                "the peak cell"
            } else {
                "the mean"
            },
            c.peak_cell_m
                .map_or(String::new(), |v| format!("{} mm", sig(v * 1e3, 1))),
            mm(c.x_end_m),
            if c.x_end_m < c.x_d_m - 1e-4 {
                format!(" (the exposure, {} mm, never reached)", mm(c.x_d_m))
            } else {
                String::new()
            },
            c.peak_mean_mmhg,
            c.peak_cell_mmhg,
            c.j_s,
            c.region_infarct_probability,
            c.wall_s
        );
    }
    let _ = writeln!(
        s,
        "\n## Harm on the worst region, scored\n\n`eval --preset clinical` (the mean's shield) \
         with `[task.clinical] harm_cell_m`:\n\n\
         | harm on | Eq. 1 `J` (s) | Eq. 1 succeeds | the reference optimum's `J_opt` (s) |\n\
         |---|---:|:---:|---:|"
    );
    for h in &m.harm_cell {
        let _ = writeln!(
            s,
            "| {} | {:.1} | {} | {:.1} |",
            h.harm_cell_m.map_or("the blade's mean".into(), |c| format!(
                "the worst {} mm cell",
                sig(c * 1e3, 1)
            )),
            h.eq1_j_s,
            if h.eq1_success { "yes" } else { "no" },
            h.j_opt_s
        );
    }
    Ok(s)
}
