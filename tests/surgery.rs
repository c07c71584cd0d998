//! The surgery benchmark's procedure and books: the demand and blood
//! pressure as drawn, the human criterion of harm firing when (and only
//! when) perfusion stays low past the patient's 6-8 min, and the ceiling
//! held by the shield for every yardstick.

mod common;

use neuroretract::surgery::rules::{tune, ConstantPosition, ReactiveRule, RuleParams, Search};
use neuroretract::surgery::{kinematic_env, run, Procedure, SurgerySpec};

#[test]
fn procedures_alternate_work_and_pauses_within_their_ranges() {
    let spec = SurgerySpec::default();
    for seed in 0..200 {
        let p = Procedure::draw(&spec, seed);
        assert!(*p.switches_s.last().unwrap() >= spec.duration_s);
        let mut prev = 0.0;
        for (k, &s) in p.switches_s.iter().enumerate() {
            let len = s - prev;
            let r = if k % 2 == 0 {
                spec.work_phase_s
            } else {
                spec.pause_s
            };
            assert!(
                len >= r[0] - 1e-9 && len <= r[1] + 1e-9,
                "seed {seed} phase {k}: {len} s"
            );
            assert_eq!(p.demand(prev + 0.5 * len), k % 2 == 0);
            prev = s;
        }
        assert!((6.0 * 60.0..=8.0 * 60.0).contains(&p.rpp_duration_s));
        assert!((4.0..=16.0).contains(&p.recovery_min));
        for t in (0..3600).step_by(10) {
            let m = p.map_mmhg(t as f64);
            assert!(
                m >= spec.hypotension_mmhg[0] - 1e-9 && m <= 115.0 + 1e-9,
                "{m}"
            );
        }
    }
    // The same seed, the same procedure; another seed, another.
    assert_eq!(Procedure::draw(&spec, 3), Procedure::draw(&spec, 3));
    assert_ne!(Procedure::draw(&spec, 3), Procedure::draw(&spec, 4));
}

#[test]
fn the_criterion_fires_on_low_perfusion_held_past_the_patients_limit() {
    // A patient at a mean arterial pressure of 15 mmHg throughout: holding
    // the exposure (about 20-38 mmHg unrelaxed, more than 5 relaxed) keeps perfusion under
    // 10 mmHg; a rule that keeps 12 mmHg of perfusion
    // (backing off when over its cap) never does for long.
    let spec = SurgerySpec {
        map_normal_mmhg: [15.0, 0.0],
        hypotension_probability: 0.0,
        work_phase_s: [3000.0, 3000.0],
        ..SurgerySpec::default()
    };
    let mut env = kinematic_env(&spec).unwrap();
    let hold = run(&mut env, &mut ConstantPosition(0.0098), 5, 3600.0);
    assert!(hold.longest_low_rpp_s > 480.0, "{hold:?}");
    assert_eq!(hold.infarct_criterion, 1.0);
    assert!((hold.j_s - hold.lost_s - 3600.0).abs() < 1e-9);
    let careful = RuleParams {
        rpp_margin_mmhg: 12.0,
        ..RuleParams::from_unit(&[0.3, 0.0, 0.0, 1.0, 0.0, 0.0])
    };
    let safe = run(&mut env, &mut ReactiveRule::new(careful), 5, 3600.0);
    assert!(safe.longest_low_rpp_s < 10.0, "{safe:?}");
    assert_eq!(safe.infarct_criterion, 0.0);
    assert!(
        safe.lost_s > hold.lost_s,
        "keeping perfusion costs exposure"
    );
    assert_eq!(hold.breaches + safe.breaches, 0);
}

#[test]
fn every_yardstick_keeps_the_ceiling_and_stays_finite() {
    let spec = SurgerySpec::default();
    let mut env = kinematic_env(&spec).unwrap();
    let mut worst = 0.0_f64;
    for seed in 0..12u64 {
        let u: [f64; 6] =
            std::array::from_fn(|i| ((seed as f64 + 1.0) * 0.37 * (i + 1) as f64).fract());
        for ctl in [
            &mut ReactiveRule::new(RuleParams::from_unit(&u))
                as &mut dyn neuroretract::surgery::SurgeryController,
            &mut ReactiveRule::new(RuleParams::rule_20_mmhg()),
            &mut ConstantPosition(0.0115),
        ] {
            let o = run(&mut env, ctl, seed, 3600.0);
            assert_eq!(o.breaches, 0, "seed {seed}: {o:?}");
            assert!(!o.nan && o.j_s.is_finite());
            worst = worst.max(o.peak_pressure_pa / spec.ceiling_pa);
        }
    }
    assert!(worst <= 1.0 + 1e-9, "peak / ceiling {worst}");
}

#[test]
fn the_tuner_is_deterministic_and_never_worse_than_its_start() {
    let spec = SurgerySpec::default();
    let mut env = kinematic_env(&spec).unwrap();
    let seeds = [11u64, 12];
    let budget = Search {
        restarts: 2,
        samples: 4,
        refine: 1,
        seed: 9,
    };
    let a = tune(&mut env, &seeds, 3600.0, budget);
    let b = tune(&mut env, &seeds, 3600.0, budget);
    assert_eq!(a.params, b.params);
    assert_eq!(a.j_s, b.j_s);
    assert!(a.restarts_j_s.iter().all(|&j| j >= a.j_s));
    let twenty = neuroretract::surgery::rules::mean_j(
        &mut env,
        &mut ReactiveRule::new(RuleParams::rule_20_mmhg()),
        &seeds,
        3600.0,
    );
    assert!(a.j_s.is_finite() && twenty.is_finite());
}

#[test]
fn no_yardstick_beats_the_oracle_by_more_than_half_a_percent() {
    // A small budget: the oracle must still be at least as good as every
    // rule on these patients, within 0.5%, and its restarts agree.
    let spec = SurgerySpec::default();
    let mut env = kinematic_env(&spec).unwrap();
    for seed in [1_000_000u64, 1_000_001] {
        let o = neuroretract::surgery::oracle(&mut env, seed, 3600.0, Some(0.01035), 3, 30, 30);
        assert!(o.restarts_j_s.iter().all(|&j| j >= o.j_s));
        let worst = o.restarts_j_s.iter().copied().fold(0.0, f64::max);
        assert!(
            worst <= o.j_s + 3.0,
            "restarts disagree: {:?}",
            o.restarts_j_s
        );
        let mut replay = o.schedule.clone();
        let again = run(&mut env, &mut replay, seed, 3600.0);
        assert_eq!(again.j_s, o.j_s, "the oracle's schedule replays to its J");
        assert_eq!(again.breaches, 0);
        let yardsticks: [&mut dyn neuroretract::surgery::SurgeryController; 3] = [
            &mut ConstantPosition(0.01035),
            &mut ReactiveRule::new(RuleParams::rule_20_mmhg()),
            &mut ReactiveRule::new(RuleParams::from_unit(&[0.2, 0.0, 0.4, 0.9, 0.0, 0.0])),
        ];
        for y in yardsticks {
            let j = run(&mut env, y, seed, 3600.0).j_s;
            assert!(
                j >= o.j_s * (1.0 - 0.005),
                "seed {seed}: a yardstick {j} s beats the oracle {} s",
                o.j_s
            );
        }
    }
}

#[test]
fn bad_surgery_settings_name_the_field_and_value() {
    use neuroretract::config::Config;
    use neuroretract::task::Preset;
    for (text, field, value) in [
        (
            "[task.clinical.surgery]\npause_s = [300.0, 60.0]\n",
            "task.clinical.surgery.pause_s",
            "[300, 60]",
        ),
        (
            "[task.clinical.surgery]\nhypotension_probability = 1.5\n",
            "task.clinical.surgery.hypotension_probability",
            "1.5",
        ),
        (
            "[task.clinical.surgery]\nceiling_pa = 4000.0\n",
            "task.clinical.surgery.ceiling_pa",
            "4000",
        ),
        (
            "[task.clinical.surgery]\nexposure_m = [0.008, 0.014]\n",
            "task.clinical.surgery.exposure_m",
            "[0.008, 0.014]",
        ),
    ] {
        let e = Config::parse(text, "surgery.toml", Preset::Surgery)
            .unwrap_err()
            .to_string();
        assert!(e.contains(field) && e.contains(value), "{text}: {e}");
    }
    // The preset itself, and a patched one, are valid.
    Config::parse("", "surgery.toml", Preset::Surgery).unwrap();
    let c = Config::parse(
        "[task.clinical.surgery]\npause_s = [30.0, 60.0]\n",
        "surgery.toml",
        Preset::Surgery,
    )
    .unwrap();
    assert_eq!(
        c.task.clinical.unwrap().surgery.unwrap().pause_s,
        [30.0, 60.0]
    );
}

#[test]
fn the_command_line_evaluates_and_plans_the_surgery_preset() {
    let (code, out, err) =
        common::neuroretract(&["eval", "--preset", "surgery", "--episodes", "2", "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["limit_breaches"], 0);
    assert_eq!(v["infarct_criterion_rate"], 0.0);
    assert!(v["lost_time_s_mean"].as_f64().unwrap() < 60.0);
    let (code, out, err) =
        common::neuroretract(&["optimum", "--preset", "surgery", "--seed", "3", "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let j_opt = v["J_opt"].as_f64().unwrap();
    let spec = SurgerySpec::default();
    let mut env = kinematic_env(&spec).unwrap();
    let hold = run(&mut env, &mut ConstantPosition(0.01035), 3, 3600.0).j_s;
    assert!(j_opt <= hold * 1.005, "oracle {j_opt} s, holding {hold} s");
}
