//! The shield on the contact map's peak cell (`task.shield.peak_cell_m`):
//! the bound on the peak-to-mean ratio holds between its depths and over
//! the tissues it covers, and adversaries through the kinematic model and
//! the arm keep the true peak cell (each step's pressure times the actual
//! tissue's own map ratio, tabulated finer than the shield's and at other
//! depths) at the limit: x 1.005 kinematic, x 1.01 arm, as the mean's.

use crate::common;
use common::{neuroretract, write_file};
use neuroretract::config::Config;
use neuroretract::control::peak_search::{
    arm_case, arm_worst, kinematic_case, kinematic_worst, peak_config, ratio_bound_draws,
    v_max_reach, ARM_CASES, KINEMATIC_CASES,
};
use neuroretract::env::EnvKind;
use neuroretract::safety::PeakRatio;
use neuroretract::task::Preset;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const KINEMATIC_TOLERANCE: f64 = 1.005;
const ARM_TOLERANCE: f64 = 1.01;
const CELL_M: f64 = 2e-3;

/// Asserts one case's worst peak cell over the limit `ratio`:
/// at most `tolerance`, above `floor` (the shield stops near the limit, not
/// far short).
fn judge(kind: &str, ratio: f64, label: String, tolerance: f64, floor: f64) {
    assert!(ratio <= tolerance, "{kind}, {label}: {ratio:.5} x limit");
    assert!(
        ratio > floor,
        "{kind}, {label}: the shield stops near the limit, not far short: {ratio:.4}"
    );
}

#[test]
fn the_ratio_bound_holds_between_its_depths_and_over_the_range() {
    // Draws over clinical-robust's range (alpha, L0 and mu), each tabulated
    // at other depths than the shield's: none is above the bound.
    let config = peak_config(Preset::ClinicalRobust, CELL_M);
    let env = EnvKind::Kinematic.build(&config, None).unwrap().boxed();
    let peak = env.core().shield().peak_ratio().clone();
    assert!(!peak.is_unit());
    let mut closest = f64::INFINITY;
    for (k, d, ratio, bound) in ratio_bound_draws(&config, CELL_M, 6, 29, 3).unwrap() {
        assert!(
            ratio <= bound,
            "draw {k} at {:.3} mm: ratio {ratio:.4} > bound {bound:.4}",
            d * 1e3
        );
        closest = closest.min(bound / ratio);
    }
    assert!(closest < 1.2, "the bound is tight to 20%: {closest}");
    // Past its table nothing is certified.
    assert_eq!(peak.sup(0.0, peak.max_depth_m() + 1e-3), f64::INFINITY);
    assert_eq!(PeakRatio::unit().sup(0.0, 1.0), 1.0);
}

#[test]
fn kinematic_adversaries_keep_the_peak_cell_under_the_limit() {
    let mut rng = ChaCha8Rng::seed_from_u64(41);
    for (preset, seed) in KINEMATIC_CASES {
        let config = kinematic_case(preset, CELL_M);
        let mut env = EnvKind::Kinematic.build(&config, None).unwrap().boxed();
        let worst = kinematic_worst(env.as_mut(), &config.task, CELL_M, seed, &mut rng);
        // On a known tissue the shield stops near the limit; on a drawn
        // patient its bound is the range's worst ratio, so it stops short
        // by the patient's distance from it (measured 0.87-0.98).
        let floor = if preset == Preset::ClinicalRobust {
            0.8
        } else {
            0.95
        };
        let label = format!("{} seed {seed}: {}", preset.name(), worst.1);
        judge("kinematic", worst.0, label, KINEMATIC_TOLERANCE, floor);
    }
}

#[test]
fn the_peak_shield_costs_the_clinical_exposure() {
    // What certifying the peak cell costs: the deepest the blade goes at
    // v_max, and the mean pressure there, against the mean's shield.
    let reached: Vec<(f64, f64)> = [None, Some(CELL_M)]
        .into_iter()
        .map(|peak| v_max_reach(peak, CELL_M).unwrap())
        .collect();
    let clinical_exposure_m = 10e-3;
    assert!(
        reached[0].0 >= clinical_exposure_m - 1e-4,
        "the mean's shield opens the exposure: {:?}",
        reached[0]
    );
    assert!(
        reached[0].1 > 2.0,
        "under the mean's shield the peak cell passes the limit: {:?}",
        reached[0]
    );
    assert!(
        reached[1].0 < 0.6 * reached[0].0,
        "the peak's shield stops far shallower: {reached:?}"
    );
    assert!(
        reached[1].1 <= KINEMATIC_TOLERANCE && reached[1].1 > 0.9,
        "{reached:?}"
    );
}

#[test]
fn arm_adversaries_keep_the_peak_cell_under_the_limit() {
    // The clinical patient and the seed's tissue, one burst sequence each.
    arm_peak_cell_adversaries(&ARM_CASES[..2], 1);
}

#[test]
#[ignore = "acceptance tier: a drawn clinical-robust patient too, three burst sequences each"]
fn arm_adversaries_keep_the_peak_cell_under_the_limit_on_every_case() {
    arm_peak_cell_adversaries(&ARM_CASES, 3);
}

/// Through the arm: the clinical patient (1 s steps, releases, the first
/// 60 s where the opening meets the limit), the seed's tissue in tension
/// with the fold that swings back (20 ms steps at v_max 30% of the time,
/// 15 mm target), a drawn clinical-robust patient: `(preset, horizon
/// steps, episode seed)` each against v_max, release-and-return and
/// `bursts` burst sequences.
fn arm_peak_cell_adversaries(cases: &[(Preset, usize, u64)], bursts_per_case: u64) {
    for (index, &(preset, horizon, seed)) in (0_u64..).zip(cases) {
        // Each case's bursts from its own stream: the quick tier's cases
        // play what they play in the acceptance tier.
        let mut rng = ChaCha8Rng::seed_from_u64(43 + 1000 * index);
        let config = arm_case(preset, horizon, CELL_M);
        let mut env = EnvKind::Arm.build(&config, None).unwrap().boxed();
        let worst = arm_worst(
            env.as_mut(),
            &config.task,
            CELL_M,
            seed,
            bursts_per_case,
            &mut rng,
        )
        .unwrap_or_else(|| panic!("{}: an episode faulted", preset.name()));
        let label = format!("{} seed {seed}: {}", preset.name(), worst.1);
        judge("arm", worst.0, label, ARM_TOLERANCE, 0.8);
    }
}

#[test]
fn a_bad_peak_cell_size_is_refused_by_name() {
    let mut config = Config::preset(Preset::Clinical);
    for bad in [0.0, -1e-3, 1e-4, 0.02, f64::NAN] {
        config.task.shield.peak_cell_m = Some(bad);
        let e = config.task.validate().unwrap_err().to_string();
        assert!(e.contains("task.shield.peak_cell_m"), "{e}");
    }
}

#[test]
fn eval_reports_the_peak_shield_and_refuses_a_bad_cell_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let good = write_file(
        dir.path(),
        "peak.toml",
        "[task.shield]\npeak_cell_m = 0.002\n",
    );
    // The seed's task: Eq. 1 opens 10 mm with the peak cell under the limit
    // (about 18.6 mmHg at 2 mm cells), so the shield leaves it alone.
    let (code, out, err) = neuroretract(&[
        "eval",
        "--preset",
        "variational",
        "--config",
        &good,
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["shield_certifies"], "peak_cell");
    assert_eq!(v["map_cell_m"], 0.002);
    let limit = Config::preset(Preset::Variational).task.pressure_limit_pa;
    let cell = v["peak_cell_pressure_Pa"].as_f64().unwrap();
    assert!(cell <= limit && cell > 0.8 * limit, "{cell} Pa");
    assert_eq!(v["success"], true);
    // The shield leaves Eq. 1 alone; Eq. 1 is the reference itself, so no
    // ratio is reported.
    assert_eq!(v["shield_interventions"], 0, "{v}");
    assert!(v["J_ratio"].is_null(), "{}", v["J_ratio"]);
    assert_eq!(v["J"], v["J_eq1"]);
    for (text, says) in [
        ("[task.shield]\npeak_cell_m = 0.0001\n", "0.0001"),
        ("[task.shield]\npeak_cell_m = \"big\"\n", "expected f64"),
    ] {
        let bad = write_file(dir.path(), "bad.toml", text);
        let (code, _, err) = neuroretract(&["eval", "--preset", "clinical", "--config", &bad]);
        assert_eq!(code, 2, "{err}");
        assert!(
            err.contains("task.shield.peak_cell_m") && err.contains(says),
            "{err}"
        );
    }
}
