//! The blade's tilt as a control (`[task.tilt] max_rad`): the tilt table
//! against direct solves, the tilt evener against the square blade and the
//! oracle on an inclined fold, the tilt through the arm, and bad settings
//! refused by name.

use crate::common;
use neuroretract::config::Config;
use neuroretract::control::{
    rollout, ClinicalGeometry, Controller, Eq1, PressureRegulator, Rollout, TiltEvener,
};
use neuroretract::env::{Env, KinematicEnv, Obs};
use neuroretract::pressure_map::{solve, BladePose, MapConfig, TiltTable};
use neuroretract::task::{Preset, TiltSpec};

/// 5 deg, the range the example and these tests give the control.
const TILT_MAX_RAD: f64 = 0.087_266_462_599_716_48;

#[test]
fn the_tilt_table_is_the_map_between_its_points_and_mirrors_the_blade() {
    let c = Config::preset(Preset::Clinical);
    let tissue = c.tissue.build().unwrap();
    let cfg = MapConfig {
        cell_m: 0.004,
        ..MapConfig::default()
    };
    let table = TiltTable::new(&tissue, &cfg, 0.012, 12, TILT_MAX_RAD, 7);
    // Square: the two ends press alike.
    for x in [0.002, 0.005, 0.01] {
        let r = table.at(x, 0.0);
        assert!(r.imbalance().abs() < 1e-9, "square at {x}: {r:?}");
    }
    // Mirror: a tilt of either sign swaps tip and heel.
    let (p, m) = (table.at(0.007, 0.03), table.at(0.007, -0.03));
    assert_eq!(p.peak_over_mean, m.peak_over_mean);
    assert_eq!(p.tip_over_mean, m.heel_over_mean);
    assert!(p.imbalance() > 0.0 && (p.imbalance() + m.imbalance()).abs() < 1e-12);
    // The imbalance grows with the tilt at every depth.
    for x in [0.003, 0.006, 0.01] {
        let mut last = 0.0;
        for k in 1..=8 {
            let i = table.at(x, TILT_MAX_RAD * k as f64 / 8.0).imbalance();
            assert!(
                i > last,
                "imbalance at {x} m, tilt step {k}: {i} after {last}"
            );
            last = i;
        }
    }
    // Between the table's points, against a direct solve (off both grids).
    let mut worst: f64 = 0.0;
    for (x, t) in [(0.0043, 0.021), (0.0077, 0.05), (0.0101, 0.071)] {
        let map = solve(
            &tissue,
            &cfg,
            &BladePose {
                depth_m: x,
                tilt_along_rad: t,
                tilt_across_rad: 0.0,
            },
            1e-10,
            None,
        );
        let mean = map.mean_pa();
        let (heel, tip) = map.end_rows_pa();
        let r = table.at(x, t);
        for (got, want) in [
            (r.peak_over_mean, map.peak_pa() / mean),
            (r.tip_over_mean, tip / mean),
            (r.heel_over_mean, heel / mean),
        ] {
            worst = worst.max((got / want - 1.0).abs());
        }
    }
    assert!(worst < 0.02, "interpolation error {worst}");
}

/// The clinical task with its harm on the worst 4 mm cell, the tilt control
/// and a fold inclined by `incline_rad`.
fn inclined_clinical(incline_rad: f64) -> Config {
    let mut c = Config::preset(Preset::Clinical);
    if let Some(cl) = &mut c.task.clinical {
        cl.harm_cell_m = Some(0.004);
    }
    c.task.tilt = Some(TiltSpec {
        surface_incline_rad: Some(incline_rad),
        ..TiltSpec::new(TILT_MAX_RAD)
    });
    c.validate().expect("a valid task");
    c
}

fn last_imbalance(r: &Rollout) -> f64 {
    r.steps.last().and_then(|s| s.end_imbalance).unwrap()
}

#[test]
fn the_tilt_evener_reads_an_inclined_fold_and_matches_the_oracle() {
    // `cargo run --release -p experiments -- tilt_control --harm-cell-mm 4`:
    // square 2811.1 s, oracle 1486.3 s, evener (0.1 rad/s) 1486.6 s.
    let incline = 3f64.to_radians();
    let c = inclined_clinical(incline);
    let mut env = KinematicEnv::new(c.task.clone(), c.tissue.build().unwrap());
    assert_eq!(env.obs_dim(), 7, "the clinical features and two more");
    let g = ClinicalGeometry::of(&c.task, c.tissue.area_m2).unwrap();
    let square = rollout(&mut env, &mut PressureRegulator::tuned(g), 0);
    let oracle = rollout(
        &mut env,
        &mut TiltEvener::holding(PressureRegulator::tuned(g), -incline, &c.task),
        0,
    );
    let mut evener = TiltEvener::new(PressureRegulator::tuned(g), 0.1, &c.task);
    let even = rollout(&mut env, &mut evener, 0);
    // The square blade loads its tip: the imbalance says so.
    assert!(last_imbalance(&square) > 0.2);
    assert_eq!(square.steps.last().unwrap().tilt_rad, 0.0);
    // The evener finds minus the incline from the sensors alone.
    let end_tilt = even.steps.last().unwrap().tilt_rad;
    assert!((end_tilt + incline).abs() < 1e-5, "end tilt {end_tilt}");
    assert!(last_imbalance(&even).abs() < 1e-4);
    // And scores the oracle's J to 0.05%, far under the square blade's.
    assert!(
        (even.j / oracle.j - 1.0).abs() < 5e-4,
        "{} vs {}",
        even.j,
        oracle.j
    );
    assert!(square.j > 1.8 * even.j, "{} vs {}", square.j, even.j);
    // The peak cell: the evener's over the episode is the oracle's to 1%.
    let max_peak = |r: &Rollout| {
        r.steps
            .iter()
            .filter_map(|s| s.peak_cell_pa)
            .fold(0.0, f64::max)
    };
    assert!(max_peak(&even) < 1.01 * max_peak(&oracle));
    assert!(max_peak(&square) > 1.2 * max_peak(&oracle));
    // A square fold: the evener keeps the blade square, and the square
    // blade scores the task without the tilt control to the last bit.
    let flat = inclined_clinical(0.0);
    let mut env = KinematicEnv::new(flat.task.clone(), flat.tissue.build().unwrap());
    let kept = rollout(
        &mut env,
        &mut TiltEvener::new(PressureRegulator::tuned(g), 0.1, &flat.task),
        0,
    );
    assert_eq!(kept.steps.last().unwrap().tilt_rad, 0.0);
    let mut plain = Config::preset(Preset::Clinical);
    if let Some(cl) = &mut plain.task.clinical {
        cl.harm_cell_m = Some(0.004);
    }
    let mut env = KinematicEnv::new(plain.task.clone(), plain.tissue.build().unwrap());
    let no_tilt = rollout(&mut env, &mut PressureRegulator::tuned(g), 0);
    assert_eq!(kept.j, no_tilt.j);
}

/// Eq. 1, the blade turned towards `tilt_rad` at 1 deg/s from 0.5 s.
struct TurnFrom {
    eq1: Eq1,
    tilt_rad: f64,
    step: usize,
}

impl Controller for TurnFrom {
    fn act(&mut self, obs: &Obs) -> f64 {
        self.eq1.act(obs)
    }
    fn reset(&mut self) {
        self.step = 0;
    }
    fn tilt_rad(&mut self, _obs: &Obs) -> Option<f64> {
        self.step += 1;
        let turned = self.step.saturating_sub(25) as f64 * 1f64.to_radians() * 0.02;
        Some(turned.min(self.tilt_rad.abs()).copysign(self.tilt_rad))
    }
}

#[test]
fn through_the_arm_the_tilt_is_tracked_and_the_map_follows_the_pose() {
    let mut c = Config::preset(Preset::Variational);
    c.task.tilt = Some(TiltSpec::new(TILT_MAX_RAD));
    c.validate().unwrap();
    let mut arm = neuroretract::env::build::arm(&c, None).expect("arm env");
    let square = rollout(&mut arm, &mut Eq1::for_task(&c.task), 0);
    // The evener on the arm's square fold keeps the blade square.
    let even = rollout(
        &mut arm,
        &mut TiltEvener::new(Eq1::for_task(&c.task), 0.1, &c.task),
        0,
    );
    // The same episode as Eq. 1's up to the arm's own tilt (5e-9 rad square),
    // which the evener reads.
    // The measured figure is in the arm table of docs/results/tilt.md.
    assert!(
        (even.j / square.j - 1.0).abs() < 1e-5,
        "{} vs {}",
        even.j,
        square.j
    );
    assert!(even.steps.last().unwrap().tilt_rad.abs() < 1e-6);
    let tilt = -3f64.to_radians();
    let turned = rollout(
        &mut arm,
        &mut TurnFrom {
            eq1: Eq1::for_task(&c.task),
            tilt_rad: tilt,
            step: 0,
        },
        0,
    );
    assert!(turned.success, "{:?}", turned.termination);
    let end = turned.steps.last().unwrap();
    let held = arm.world().held_tilt_rad().0;
    assert!((held - tilt).abs() < 1e-12, "{held}");
    assert!((end.tilt_rad - tilt).abs() < 1e-4, "{}", end.tilt_rad);
    // The heel, pressed deeper, carries more.
    assert!(end.end_imbalance.unwrap() < -0.05);
    assert!(end.peak_cell_pa.unwrap() > square.steps.last().unwrap().peak_cell_pa.unwrap());
}

#[test]
fn bad_tilt_settings_are_refused_by_name() {
    for (text, field) in [
        ("[task.tilt]\nmax_rad = 0.2\n", "task.tilt.max_rad"),
        ("[task.tilt]\nmax_rad = -0.01\n", "task.tilt.max_rad"),
        ("[task.tilt]\nmax_rad = nan\n", "task.tilt.max_rad"),
        (
            "[task.tilt]\nmax_rad = 0.05\n[task.shield]\npeak_cell_m = 0.002\n",
            "task.tilt.max_rad",
        ),
        (
            "[task.tilt]\nsurface_incline_rad = 0.05\n",
            "`task.tilt`: missing field `max_rad`",
        ),
        (
            "[task.tilt]\nmax_rad = 0.05\nsurface_incline_rad = 0.3\n",
            "task.tilt.surface_incline_rad",
        ),
        ("[task.tilt]\nmax_rad = \"x\"\n", "task.tilt.max_rad"),
        (
            "[task.tilt]\nsurface_incline_range_rad = [-0.05, 0.05]\n",
            "`task.tilt`: missing field `max_rad`",
        ),
        (
            "[task.tilt]\nmax_rad = 0.05\nsurface_incline_range_rad = [0.05, -0.05]\n",
            "task.tilt.surface_incline_range_rad",
        ),
        (
            "[task.tilt]\nmax_rad = 0.05\nsurface_incline_range_rad = [-0.3, 0.05]\n",
            "task.tilt.surface_incline_range_rad",
        ),
        (
            "[task.tilt]\nmax_rad = 0.05\nsurface_incline_rad = 0.01\nsurface_incline_range_rad = [0.0, 0.05]\n",
            "task.tilt.surface_incline_range_rad",
        ),
        (
            "[task.tilt]\nmax_rad = 0.05\nsurface_incline_range_rad = 0.05\n",
            "task.tilt.surface_incline_range_rad",
        ),
        (
            "[task.tilt]\nmax_rad = 0.05\nsurface_incline_range_rad = [0.01, \"x\"]\n",
            "task.tilt.surface_incline_range_rad",
        ),
        // The feature's table is checked whole: a missing, unknown or
        // misplaced key is named.
        (
            "[task.tilt]\nmax_rad = 0.05\nincline_rad = 0.01\n",
            "task.tilt.incline_rad",
        ),
        ("[task]\ntilt = 0.05\n", "`task.tilt` expects a table"),
    ] {
        let e = Config::parse(text, "tilt.toml", Preset::Variational)
            .expect_err(text)
            .to_string();
        assert!(e.contains(field), "{text}: {e}");
    }
    let c = Config::parse(
        "[task.tilt]\nmax_rad = 0.05\nsurface_incline_rad = 0.02\n",
        "tilt.toml",
        Preset::Variational,
    )
    .expect("a valid tilt");
    assert_eq!(c.task.tilt_max_rad(), Some(0.05));
    // Written and read back.
    let again = Config::parse(&c.to_toml(), "again.toml", Preset::Variational).unwrap();
    assert_eq!(again, c);
    // The arm's fold is square: an inclined one is refused there by name.
    let e = neuroretract::env::build::arm(&c, None)
        .err()
        .expect("refused")
        .to_string();
    assert!(e.contains("task.tilt.surface_incline_rad"), "{e}");
    let drawn = Config::parse(
        "[task.tilt]\nmax_rad = 0.05\nsurface_incline_range_rad = [-0.02, 0.03]\n",
        "tilt.toml",
        Preset::Variational,
    )
    .expect("a valid range");
    assert_eq!(
        drawn.task.tilt.and_then(|t| t.surface_incline_range_rad),
        Some([-0.02, 0.03])
    );
    let again = Config::parse(&drawn.to_toml(), "again.toml", Preset::Variational).unwrap();
    assert_eq!(again, drawn);
    let e = neuroretract::env::build::arm(&drawn, None)
        .err()
        .expect("refused")
        .to_string();
    assert!(e.contains("task.tilt.surface_incline_range_rad"), "{e}");
}

#[test]
fn eval_evens_the_tilt_from_the_command_line_and_refuses_it_without_the_control() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("tilt.toml");
    std::fs::write(
        &cfg,
        "preset = \"clinical\"\n[task.tilt]\nmax_rad = 0.0873\nsurface_incline_rad = 0.0524\n\
         [task.clinical]\nharm_cell_m = 0.004\n",
    )
    .unwrap();
    let run = |extra: &[&str]| {
        let out = common::bin()
            // The clinical reference optimum is not what this test reads.
            .args([
                "eval",
                "--controller",
                "pressure",
                "--json",
                "--no-optimum",
                "--config",
            ])
            .arg(&cfg)
            .args(extra)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice::<serde_json::Value>(&out.stdout).unwrap()
    };
    let square = run(&[]);
    let even = run(&["--tilt-gain", "0.1"]);
    let (js, je) = (square["J"].as_f64().unwrap(), even["J"].as_f64().unwrap());
    let (ps, pe) = (
        square["peak_cell_pressure_mmHg"].as_f64().unwrap(),
        even["peak_cell_pressure_mmHg"].as_f64().unwrap(),
    );
    assert!(je < 0.6 * js && pe < 0.85 * ps, "{square}\n{even}");
    // Without the tilt control the gain is refused by name, exit 2.
    let out = common::bin()
        .args(["eval", "--preset", "clinical", "--controller", "pressure"])
        .args(["--tilt-gain", "0.1"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--tilt-gain"));
}

/// `clinical-robust` patients (stiffness, alpha, L0, relaxation, MAP and
/// sensor noise drawn per episode) with the tilt control, harm on the worst
/// 4 mm cell and the fold's incline set by `incline`; each patient's own
/// tilt table is solved at its reset.
fn robust_tilted(incline: impl FnOnce(&mut TiltSpec)) -> (Config, KinematicEnv, ClinicalGeometry) {
    let mut c = Config::preset(Preset::ClinicalRobust);
    if let Some(cl) = &mut c.task.clinical {
        cl.harm_cell_m = Some(0.004);
    }
    let mut tilt = TiltSpec::new(TILT_MAX_RAD);
    incline(&mut tilt);
    c.task.tilt = Some(tilt);
    c.validate().unwrap();
    let env = KinematicEnv::new(c.task.clone(), c.tissue.build().unwrap())
        .with_randomization(c.randomization.clone());
    let g = ClinicalGeometry::of(&c.task, c.tissue.area_m2).unwrap();
    (c, env, g)
}

#[test]
fn over_drawn_patients_the_evener_reads_each_map() {
    // The fold inclined 3 deg on every patient. The 20-patient
    // figures (docs/results/tilt.md) come from `eval`.
    let incline = 3f64.to_radians();
    let (c, mut env, g) = robust_tilted(|t| t.surface_incline_rad = Some(incline));
    let (mut square_j, mut even_j) = (0.0, 0.0);
    for seed in 0..6 {
        let s = rollout(&mut env, &mut PressureRegulator::tuned(g), seed);
        let e = rollout(
            &mut env,
            &mut TiltEvener::new(PressureRegulator::tuned(g), 0.1, &c.task),
            seed,
        );
        let end = e.steps.last().unwrap();
        assert!(
            (end.tilt_rad + incline).abs() < 1e-4,
            "patient {seed}: {}",
            end.tilt_rad
        );
        assert!(e.j <= s.j * 1.001, "patient {seed}: {} vs {}", e.j, s.j);
        square_j += s.j;
        even_j += e.j;
    }
    assert!(even_j < 0.8 * square_j, "{even_j} vs {square_j}");
}

#[test]
fn with_an_incline_drawn_per_patient_the_evener_is_the_oracle_and_no_constant_tilt_beats_it() {
    // `task.tilt.surface_incline_range_rad`: each patient's fold inclines by a
    // hidden draw in [-4, 4] deg. The evener reads each. The best constant
    // tilt is chosen here on the same patients it is scored on (an upper
    // bound on what tuning can give it). Measured on these 8: evener 193.3
    // s, oracle 193.3 s, best constant (-4 deg) 193.6 s, square 288 s: the
    // mean is carried by the few patients the incline harms.
    let max_incline = 4f64.to_radians();
    let (c, mut env, g) =
        robust_tilted(|t| t.surface_incline_range_rad = Some([-max_incline, max_incline]));
    let grid: Vec<f64> = (-4..=4).map(|d| f64::from(d).to_radians()).collect();
    let seeds = 1000..1008u64;
    let mut constant_j = vec![0.0; grid.len()];
    let mut even_j = 0.0;
    let mut inclines = Vec::new();
    for seed in seeds.clone() {
        let incline = c.task.incline_for_seed(seed);
        inclines.push(incline.to_degrees());
        for (k, &t) in grid.iter().enumerate() {
            let mut hold = TiltEvener::holding(PressureRegulator::tuned(g), t, &c.task);
            constant_j[k] += rollout(&mut env, &mut hold, seed).j;
        }
        let mut oracle = TiltEvener::holding(PressureRegulator::tuned(g), -incline, &c.task);
        let o = rollout(&mut env, &mut oracle, seed);
        assert_eq!(env.core().incline_rad(), incline);
        let e = rollout(
            &mut env,
            &mut TiltEvener::new(PressureRegulator::tuned(g), 0.1, &c.task),
            seed,
        );
        let end = e.steps.last().unwrap().tilt_rad;
        assert!(
            (end + incline).abs() < 1e-4,
            "patient {seed}: {end} vs {incline}"
        );
        assert!(
            e.j <= o.j * 1.002 + 1.0,
            "patient {seed}: {} vs the oracle's {}",
            e.j,
            o.j
        );
        even_j += e.j;
    }
    let best = constant_j.iter().copied().fold(f64::INFINITY, f64::min);
    // The draws differ: the inclines span more than half the range.
    let spread = inclines.iter().copied().fold(f64::MIN, f64::max)
        - inclines.iter().copied().fold(f64::MAX, f64::min);
    assert!(spread > 4.0, "{inclines:?}");
    assert!(even_j <= best, "evener {even_j} vs best constant {best}");
    let square = constant_j[grid.len() / 2];
    assert!(even_j < 0.8 * square, "evener {even_j} vs square {square}");
}
