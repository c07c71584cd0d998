//! The contact map's validation figures (`docs/pressure_map.md`): the
//! checks against exact solutions, the blade's edges, corners and tilt, the
//! clinical fold at three cell sizes, the harm of the worst region, the
//! peak-cell shield's adversarial searches (the acceptance tier's arm
//! cases) and what that shield costs, and harm scored on the worst region.
//! Writes the typed report `bench/results/pressure_map.json`, which
//! `neuroretract bench pages` renders as `docs/results/pressure_map.md`
//! (with the finite-element comparison of `scripts/fem_punch.py --json`).
//! About 10 min on 2 cores.
//!
//! `cargo run --release -p experiments -- pressure_map_figures [--out FILE] [--force]`

use neuroretract::bench::results::pressure_map::{
    clinical_fold, flat, BladeCase, EvenBlade, HarmCell, MapFigures, PeakShieldSearch, Punch,
    RegionRow, Resolution, RobustMap, SearchCase, ShieldCost, Strip,
};
use neuroretract::config::Config;
use neuroretract::control::peak_search::{
    arm_case, arm_worst, kinematic_case, kinematic_worst, peak_config, ratio_bound_draws,
    v_max_reach, ARM_CASES, KINEMATIC_CASES,
};
use neuroretract::env::EnvKind;
use neuroretract::pressure_map::{solve, BladePose, MapConfig, PressureMap};
use neuroretract::run::eval::{clinical_reference, eval, ControllerKind, Request};
use neuroretract::task::Preset;
use neuroretract::tissue::Tissue;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The shield's and the searches' cell edge, m.
const CELL_M: f64 = 2e-3;

/// Where the peak cell is on the blade's face.
fn peak_at(map: &PressureMap) -> String {
    let peak = map.peak_pa();
    let j = map.pressure_pa.iter().position(|&p| p == peak).unwrap_or(0);
    let (x, z) = map.cell_centre(j % map.nx, j / map.nx);
    let c = &map.config;
    let at_side = x.abs() > 0.5 * c.blade_width_m - c.cell_m;
    let at_end = z.abs() > 0.5 * c.blade_length_m - c.cell_m;
    match (at_side, at_end) {
        (true, true) => "corner",
        (true, false) => "edge",
        (false, true) => "end",
        (false, false) => "inside",
    }
    .into()
}

fn blade_case(case: &str, l0_m: f64, tilt_deg: f64) -> BladeCase {
    let t = Tissue {
        l0_m,
        ..clinical_fold()
    };
    let cfg = MapConfig::default();
    let map = solve(
        &t,
        &cfg,
        &BladePose {
            depth_m: 5e-3,
            tilt_along_rad: tilt_deg.to_radians(),
            ..Default::default()
        },
        1e-12,
        None,
    );
    let h = cfg.cell_m;
    let end = 0.5 * cfg.blade_length_m - 0.5 * h;
    BladeCase {
        case: case.into(),
        l0_m,
        tilt_deg,
        centre_pa: map.pressure_at(0.0, 0.0),
        mean_pa: map.mean_pa(),
        edge_pa: map.pressure_at(0.5 * cfg.blade_width_m - 0.5 * h, 0.0),
        tip_end_pa: map.pressure_at(0.0, end),
        heel_end_pa: map.pressure_at(0.0, -end),
        peak_over_mean: map.peak_pa() / map.mean_pa(),
        peak_at: peak_at(&map),
    }
}

fn resolution(cell_m: f64) -> Resolution {
    let t = Tissue {
        l0_m: 0.060,
        ..clinical_fold()
    };
    let cfg = MapConfig {
        cell_m,
        ..MapConfig::default()
    };
    let map = solve(&t, &cfg, &flat(5e-3), 1e-12, None);
    Resolution {
        cell_m,
        peak_over_mean: map.peak_pa() / map.mean_pa(),
        centre_over_mean: map.pressure_at(0.0, 0.0) / map.mean_pa(),
    }
}

/// `eval` of `controller` on `config` (kinematic), its JSON report.
fn eval_json(
    config: &Config,
    controller: ControllerKind,
    episodes: u64,
) -> anyhow::Result<(serde_json::Value, f64)> {
    let request = Request {
        episodes,
        clinical_optimum: false,
        ..Request::new(controller)
    };
    let t0 = std::time::Instant::now();
    let e = eval(config.clone(), &request)?;
    let wall_s = t0.elapsed().as_secs_f64();
    Ok((serde_json::to_value(&e.report)?, wall_s))
}

fn num(v: &serde_json::Value, key: &str) -> anyhow::Result<f64> {
    v[key]
        .as_f64()
        .ok_or_else(|| anyhow::anyhow!("eval's report has no number `{key}`: {v}"))
}

fn clinical_region() -> anyhow::Result<Vec<RegionRow>> {
    let config = Config::preset(Preset::Clinical);
    [
        (ControllerKind::Eq1, "Eq. 1"),
        (ControllerKind::Pressure, "pressure PI regulator"),
    ]
    .into_iter()
    .map(|(kind, name)| {
        let (v, _) = eval_json(&config, kind, 1)?;
        let w = &v["worst_region"];
        Ok(RegionRow {
            controller: name.into(),
            peak_mean_mmhg: num(&v, "peak_pressure_mmHg")?,
            peak_cell_mmhg: num(&v, "peak_cell_pressure_mmHg")?,
            books_peak_load_min: num(&v, "peak_ischaemic_load")?,
            books_infarct_probability: num(&v, "infarct_probability")?,
            region_peak_load_min: num(w, "peak_ischaemic_load")?,
            region_infarct_probability: num(w, "infarct_probability")?,
            region_longest_low_rpp_s: num(w, "longest_low_rpp_s")?,
            one_peak_cell: w["one_peak_cell"].as_bool().unwrap_or(false),
        })
    })
    .collect()
}

fn robust() -> anyhow::Result<RobustMap> {
    let episodes = 20;
    let (v, _) = eval_json(
        &Config::preset(Preset::Robust),
        ControllerKind::Eq1,
        episodes,
    )?;
    Ok(RobustMap {
        episodes,
        mean_mmhg: neuroretract::tissue::pa_to_mmhg(num(&v, "mean_pressure_Pa")?),
        peak_cell_mmhg: num(&v, "peak_cell_pressure_mmHg")?,
    })
}

fn peak_shield() -> anyhow::Result<PeakShieldSearch> {
    let (draws, depths) = (6, 29);
    let config = peak_config(Preset::ClinicalRobust, CELL_M);
    let min_bound_over_ratio = ratio_bound_draws(&config, CELL_M, draws, depths, 3)?
        .iter()
        .map(|&(_, _, ratio, bound)| bound / ratio)
        .fold(f64::INFINITY, f64::min);
    // The same stream and cases as tests/spec/peak_shield.rs.
    let mut rng = ChaCha8Rng::seed_from_u64(41);
    let mut kinematic = Vec::new();
    for (preset, seed) in KINEMATIC_CASES {
        let config = kinematic_case(preset, CELL_M);
        let mut env = EnvKind::Kinematic.build(&config, None)?.boxed();
        let (worst, by) = kinematic_worst(env.as_mut(), &config.task, CELL_M, seed, &mut rng);
        let case = format!("{} patient {seed}", preset.name());
        println!("kinematic {case}: {worst:.4} ({by})");
        kinematic.push(SearchCase {
            case,
            worst_over_limit: worst,
            by,
        });
    }
    let mut arm = Vec::new();
    for (index, &(preset, horizon, seed)) in (0_u64..).zip(&ARM_CASES) {
        let mut rng = ChaCha8Rng::seed_from_u64(43 + 1000 * index);
        let config = arm_case(preset, horizon, CELL_M);
        let mut env = EnvKind::Arm.build(&config, None)?.boxed();
        let (worst, by) = arm_worst(env.as_mut(), &config.task, CELL_M, seed, 3, &mut rng)
            .ok_or_else(|| anyhow::anyhow!("{}: an arm episode faulted", preset.name()))?;
        let case = format!(
            "{} patient {seed}, {horizon} steps of {} s",
            preset.name(),
            config.task.ts_s
        );
        println!("arm {case}: {worst:.4} ({by})");
        arm.push(SearchCase {
            case,
            worst_over_limit: worst,
            by,
        });
    }
    let (mean_reach, _) = v_max_reach(None, CELL_M)?;
    let (peak_reach, _) = v_max_reach(Some(CELL_M), CELL_M)?;
    Ok(PeakShieldSearch {
        draws,
        depths,
        min_bound_over_ratio,
        kinematic,
        arm,
        kinematic_tolerance: 1.005,
        arm_tolerance: 1.01,
        v_max_reach_mean_shield_m: mean_reach,
        v_max_reach_peak_shield_m: peak_reach,
    })
}

fn shield_cost() -> anyhow::Result<Vec<ShieldCost>> {
    [None, Some(4e-3), Some(2e-3), Some(1e-3)]
        .into_iter()
        .map(|cell| {
            let mut config = Config::preset(Preset::Clinical);
            config.task.shield.peak_cell_m = cell;
            config.validate()?;
            let (v, wall_s) = eval_json(&config, ControllerKind::Eq1, 1)?;
            let w = &v["worst_region"];
            let row = ShieldCost {
                peak_cell_m: cell,
                x_end_m: num(&v, "x_end")?,
                x_d_m: num(&v, "x_d")?,
                peak_mean_mmhg: num(&v, "peak_pressure_mmHg")?,
                peak_cell_mmhg: num(&v, "peak_cell_pressure_mmHg")?,
                j_s: num(&v, "J")?,
                region_infarct_probability: num(w, "infarct_probability")?,
                wall_s,
            };
            println!("shield {cell:?}: {row:?}");
            Ok(row)
        })
        .collect()
}

fn harm_cell() -> anyhow::Result<Vec<HarmCell>> {
    [None, Some(4e-3), Some(2e-3)]
        .into_iter()
        .map(|cell| {
            let mut config = Config::preset(Preset::Clinical);
            if let Some(c) = config.task.clinical.as_mut() {
                c.harm_cell_m = cell;
            }
            config.validate()?;
            let (v, _) = eval_json(&config, ControllerKind::Eq1, 1)?;
            let row = HarmCell {
                harm_cell_m: cell,
                eq1_j_s: num(&v, "J")?,
                eq1_success: v["success"].as_bool().unwrap_or(false),
                j_opt_s: clinical_reference(&config)?.j_opt,
            };
            println!("harm {cell:?}: {row:?}");
            Ok(row)
        })
        .collect()
}

pub fn main() -> anyhow::Result<()> {
    let (out, force, provenance) =
        crate::report_target(neuroretract::bench::results::pressure_map::JSON)?;
    let figures = MapFigures {
        even_blade: EvenBlade::measure(),
        punch: Punch::measure(),
        strip: Strip::measure(),
        cases: vec![
            blade_case("flat blade, default fold", 0.020, 0.0),
            blade_case("the same, tilted about its width (tip deeper)", 0.020, 2.0),
            blade_case("flat blade, clinical fold", 0.060, 0.0),
        ],
        resolution: [2e-3, 1e-3, 0.5e-3].map(resolution).to_vec(),
        clinical_region: clinical_region()?,
        robust: robust()?,
        peak_shield: peak_shield()?,
        shield_cost: shield_cost()?,
        harm_cell: harm_cell()?,
        provenance,
    };
    neuroretract::bench::results::write(&out, &figures, force, "--out")?;
    println!("wrote {}", out.display());
    Ok(())
}
