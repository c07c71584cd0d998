//! The shield on the contact map's peak cell (`task.shield.peak_cell_m`):
//! the bound on the peak-to-mean ratio holds between its depths and over
//! the tissues it covers, and adversaries through the kinematic model and
//! the arm keep the true peak cell (each step's pressure times the actual
//! tissue's own map ratio, tabulated finer than the shield's and at other
//! depths) at the limit: x 1.005 kinematic, x 1.01 arm, as the mean's.

use crate::common;
use common::{neuroretract, write_file};
use neuroretract::config::Config;
use neuroretract::control::adversary::{
    bursts, cem_worst, creep_then_jump, piecewise, play, release_and_return,
};
use neuroretract::control::Rollout;
use neuroretract::env::EnvKind;
use neuroretract::pressure_map::{MapConfig, RatioTable};
use neuroretract::safety::PeakRatio;
use neuroretract::task::{Preset, Target};
use neuroretract::tissue::{Ogden, Tissue, TissueLaw};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const KINEMATIC_TOLERANCE: f64 = 1.005;
const ARM_TOLERANCE: f64 = 1.01;
const CELL_M: f64 = 2e-3;

/// A tissue's own map ratio, tabulated at `n` depths between the shield's
/// (and at 1 um), read as the linear interpolant.
struct Truth {
    depth_m: Vec<f64>,
    ratio: Vec<f64>,
}

impl Truth {
    fn new(tissue: &Tissue, max_depth_m: f64, n: usize) -> Self {
        let mut depths = vec![1e-6];
        depths.extend((0..n).map(|k| max_depth_m * (k as f64 + 0.37) / n as f64));
        let map = MapConfig {
            cell_m: CELL_M,
            ..MapConfig::default()
        };
        let t = RatioTable::at_depths(tissue, &map, &depths);
        let (depth_m, ratio) = t.points().unzip();
        Self { depth_m, ratio }
    }

    fn at(&self, x_m: f64) -> f64 {
        let d = &self.depth_m;
        let x = x_m.clamp(d[0], d[d.len() - 1]);
        let k = d.iter().position(|&v| v >= x).unwrap_or(d.len() - 1).max(1);
        let f = (x - d[k - 1]) / (d[k] - d[k - 1]);
        self.ratio[k - 1] + f * (self.ratio[k] - self.ratio[k - 1])
    }

    /// The largest ratio for a blade anywhere in `[a, b]`.
    fn sup(&self, a: f64, b: f64) -> f64 {
        let (a, b) = (a.min(b).max(0.0), a.max(b).max(0.0));
        self.depth_m
            .iter()
            .zip(&self.ratio)
            .filter(|(d, _)| **d >= a && **d <= b)
            .map(|(_, r)| *r)
            .fold(self.at(a).max(self.at(b)), f64::max)
    }
}

/// The true peak cell over the limit, the worst step of `r`: its end
/// pressure at its end depth (kinematic), or (`crossed`) its largest
/// substep pressure at the worst ratio over the depths it crossed.
fn peak_cell_over_limit(r: &Rollout, truth: &Truth, limit_pa: f64, crossed: bool) -> f64 {
    let mut x_prev = 0.0;
    let mut worst = 0.0_f64;
    for s in &r.steps {
        let ratio = if crossed {
            truth.sup(x_prev, s.x_m)
        } else {
            truth.at(s.x_m)
        };
        worst = worst.max(ratio * s.peak_pressure_pa / limit_pa);
        x_prev = s.x_m;
    }
    worst
}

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

fn peak_config(preset: Preset) -> Config {
    let mut c = Config::preset(preset);
    c.task.shield.peak_cell_m = Some(CELL_M);
    c
}

/// The families of speed sequences the adversaries play.
fn adversaries(
    v_max: f64,
    releases: bool,
    h: usize,
    rng: &mut ChaCha8Rng,
) -> Vec<(String, Vec<f64>)> {
    let lo = if releases { -v_max } else { 0.0 };
    let mut out = vec![
        ("v_max".to_string(), vec![v_max; h]),
        (
            "creep then jump".into(),
            creep_then_jump(0.05 * v_max, h / 3, v_max, h),
        ),
        (
            "release and return".into(),
            release_and_return(v_max, h / 4, h / 20 + 1, h),
        ),
    ];
    for k in 0..8 {
        out.push((
            format!("bursts {k}"),
            bursts(rng, 0.3, v_max, lo.max(-0.3 * v_max), 0.2 * v_max, h),
        ));
    }
    for k in 0..8 {
        let levels: Vec<f64> = (0..6)
            .map(|_| lo + (v_max - lo) * rng.random::<f64>())
            .collect();
        out.push((format!("piecewise {k}"), piecewise(&levels, h)));
    }
    out
}

#[test]
fn the_ratio_bound_holds_between_its_depths_and_over_the_range() {
    // Draws over clinical-robust's range (alpha, L0 and mu), each tabulated
    // at other depths than the shield's: none is above the bound.
    let config = peak_config(Preset::ClinicalRobust);
    let env = EnvKind::Kinematic.build(&config, None).unwrap().boxed();
    let peak = env.core().shield().peak_ratio().clone();
    assert!(!peak.is_unit());
    let nominal = env.core().nominal_tissue().clone();
    let TissueLaw::Ogden(o) = nominal.law else {
        panic!("the clinical tissue is Ogden")
    };
    let r = &config.randomization;
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let depth = config.task.deformation_limit_m;
    let mut closest = f64::INFINITY;
    for k in 0..6 {
        let pick = |rng: &mut ChaCha8Rng, [a, b]: [f64; 2]| a + (b - a) * rng.random::<f64>();
        let tissue = Tissue {
            law: TissueLaw::Ogden(Ogden {
                mu_pa: o.mu_pa * pick(&mut rng, r.mu_scale),
                alpha: pick(&mut rng, r.alpha),
            }),
            l0_m: pick(&mut rng, r.l0_m),
            ..nominal.clone()
        };
        let truth = Truth::new(&tissue, depth, 29);
        for (&d, &ratio) in truth.depth_m.iter().zip(&truth.ratio) {
            let bound = peak.sup(d, d);
            assert!(
                ratio <= bound,
                "draw {k} at {:.3} mm: ratio {ratio:.4} > bound {bound:.4}",
                d * 1e3
            );
            closest = closest.min(bound / ratio);
        }
    }
    assert!(closest < 1.2, "the bound is tight to 20%: {closest}");
    // Past its table nothing is certified.
    assert_eq!(peak.sup(0.0, peak.max_depth_m() + 1e-3), f64::INFINITY);
    assert_eq!(PeakRatio::unit().sup(0.0, 1.0), 1.0);
}

#[test]
fn kinematic_adversaries_keep_the_peak_cell_under_the_limit() {
    let mut rng = ChaCha8Rng::seed_from_u64(41);
    let mut cases = vec![
        (Preset::Clinical, 0),
        (Preset::ClinicalRobust, 1),
        (Preset::ClinicalRobust, 2),
        (Preset::ClinicalRobust, 3),
    ];
    cases.push((Preset::Variational, 0));
    for (preset, seed) in cases {
        let mut config = peak_config(preset);
        if preset == Preset::Variational {
            config.task.target = Target::Fixed { x_d_m: 0.018 };
        } else {
            // The opening, where the limit is met: the first 5 min.
            config.task.horizon_steps = config.task.horizon_steps.min(300);
        }
        let mut env = EnvKind::Kinematic.build(&config, None).unwrap().boxed();
        let task = config.task.clone();
        let limit = task.pressure_limit_pa;
        let h = task.horizon_steps;
        let mut truth: Option<Truth> = None;
        let mut worst = (0.0, String::new());
        for (what, speeds) in adversaries(task.v_max_m_s, task.releases_allowed, h, &mut rng) {
            let r = play(env.as_mut(), speeds, seed);
            let t = truth.get_or_insert_with(|| {
                Truth::new(env.tissue().unwrap(), task.deformation_limit_m, 37)
            });
            let ratio = peak_cell_over_limit(&r, t, limit, false);
            if ratio > worst.0 {
                worst = (ratio, what);
            }
        }
        // The cross-entropy search for the highest mean pressure, its worst
        // episode read on the peak cell.
        let w = cem_worst(env.as_mut(), 10, 8, 24, 5, seed);
        let t = truth.as_ref().unwrap();
        let ratio = peak_cell_over_limit(&w.rollout, t, limit, false);
        if ratio > worst.0 {
            worst = (ratio, format!("CEM: {}", w.what));
        }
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
    let mut reached = Vec::new();
    for peak in [false, true] {
        let mut config = Config::preset(Preset::Clinical);
        config.task.horizon_steps = 300;
        if peak {
            config.task.shield.peak_cell_m = Some(CELL_M);
        }
        let mut env = EnvKind::Kinematic.build(&config, None).unwrap().boxed();
        let r = play(env.as_mut(), vec![config.task.v_max_m_s; 300], 0);
        let x_max = r.steps.iter().map(|s| s.x_m).fold(0.0, f64::max);
        let truth = Truth::new(env.tissue().unwrap(), config.task.deformation_limit_m, 37);
        let cell = peak_cell_over_limit(&r, &truth, config.task.pressure_limit_pa, false);
        reached.push((x_max, cell));
    }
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
    arm_peak_cell_adversaries(
        &[(Preset::Clinical, 60, 0), (Preset::Variational, 200, 0)],
        1,
    );
}

#[test]
#[ignore = "acceptance tier: a drawn clinical-robust patient too, three burst sequences each"]
fn arm_adversaries_keep_the_peak_cell_under_the_limit_on_every_case() {
    arm_peak_cell_adversaries(
        &[
            (Preset::Clinical, 60, 0),
            (Preset::Variational, 200, 0),
            (Preset::ClinicalRobust, 60, 1),
        ],
        3,
    );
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
        let mut config = peak_config(preset);
        config.task.horizon_steps = horizon;
        if preset == Preset::Variational {
            config.task.target = Target::Fixed { x_d_m: 0.015 };
        }
        let mut env = EnvKind::Arm.build(&config, None).unwrap().boxed();
        let task = config.task.clone();
        let (v_max, h, limit) = (task.v_max_m_s, task.horizon_steps, task.pressure_limit_pa);
        let lo = if task.releases_allowed {
            -0.2 * v_max
        } else {
            0.0
        };
        let mut truth: Option<Truth> = None;
        let mut plays = vec![
            ("v_max".to_string(), vec![v_max; h]),
            (
                "release and return".into(),
                release_and_return(v_max, h / 3, h / 15 + 1, h),
            ),
        ];
        for k in 0..bursts_per_case {
            plays.push((
                format!("bursts {k}"),
                bursts(&mut rng, 0.3, v_max, lo, 0.1 * v_max, h),
            ));
        }
        let mut worst = (0.0, String::new());
        for (what, speeds) in plays {
            let r = play(env.as_mut(), speeds, seed);
            assert!(!r.faulted, "{}: {what} faulted", preset.name());
            // The episode's own tissue (a drawn patient's after the reset).
            let t = truth.get_or_insert_with(|| {
                Truth::new(env.tissue().unwrap(), task.deformation_limit_m, 37)
            });
            let ratio = peak_cell_over_limit(&r, t, limit, true);
            if ratio > worst.0 {
                worst = (ratio, what);
            }
        }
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
