//! The `surgery-v2` suite's model, the literature's hidden state: the
//! procedure lengths, the hidden tolerance, the fold's drift and the force
//! sensor drawn with the measured sizes; the drift and the sensor seen by
//! the tissue and the shield; the harm models fed the hidden sensitivity;
//! the two-parameter MPC recovering an offset and a scale; the arm refusing
//! what it does not model.

use neuroretract::bench::Suite;
use neuroretract::env::{Env, EnvKind, KinematicEnv};
use neuroretract::surgery::rules::{ConstantPosition, Mpc2};
use neuroretract::surgery::{run, SurgeryController, SurgeryObs, SurgerySpec};
use neuroretract::task::{LiteratureSpec, Procedure};
use neuroretract::tissue::PA_PER_MMHG;

fn v2_env(spec: &SurgerySpec) -> KinematicEnv {
    neuroretract::surgery::kinematic_env(spec).unwrap()
}

#[test]
fn the_drawn_patients_have_the_measured_lengths_tolerances_and_shifts() {
    let l = LiteratureSpec::default();
    let draws: Vec<_> = (0..20_000u64).map(|s| l.draw(s)).collect();
    let n = draws.len() as f64;
    let minutes: Vec<f64> = draws.iter().map(|d| d.0 / 60.0).collect();
    let mean = minutes.iter().sum::<f64>() / n;
    // Krayenbuhl 2011: 84 min on average, 14-290.
    assert!((mean - 84.0).abs() < 2.0, "mean length {mean:.2} min");
    let (lo, hi) = minutes
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), &m| (a.min(m), b.max(m)));
    assert!(lo >= 14.0 && hi <= 290.0, "{lo}-{hi} min");
    assert!(
        lo < 16.0 && hi > 280.0,
        "the range is reached: {lo}-{hi} min"
    );
    // The log-normal with the range as its 1-99% puts 23% past 110 min
    // (Godkov & Krylov 2009's threshold of risk).
    let long = minutes.iter().filter(|&&m| m > 110.0).count() as f64 / n;
    assert!((long - 0.229).abs() < 0.015, "{long:.3} past 110 min");
    // Rosenorn & Diemer 1982: 10-75 mL/100 g/min under the same pressure,
    // a ratio of 7.5 between the extremes.
    let s: Vec<f64> = draws.iter().map(|d| d.1.sensitivity).collect();
    let (smin, smax) = s
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), &x| (a.min(x), b.max(x)));
    assert!(
        smin >= 7.5f64.sqrt().recip() && smax <= 7.5f64.sqrt(),
        "{smin}-{smax}"
    );
    assert!(smax / smin > 7.4, "the spread is reached: {}", smax / smin);
    let log_mean = s.iter().map(|x| x.ln()).sum::<f64>() / n;
    assert!(
        log_mean.abs() < 0.02,
        "centred on the population: {log_mean}"
    );
    // Miga 2016: 6.1 +/- 3.4 mm, 0.8-14.3, times a uniform part along the
    // blade (mean 1/2): about 3.1 mm.
    let shifts: Vec<f64> = draws.iter().map(|d| d.1.shift_m * 1e3).collect();
    let shift_mean = shifts.iter().sum::<f64>() / n;
    assert!(
        (shift_mean - 3.09).abs() < 0.1,
        "mean shift {shift_mean:.3} mm"
    );
    assert!(shifts.iter().all(|&x| (0.0..=14.3).contains(&x)));
}

#[test]
fn without_the_literature_the_procedure_is_drawn_as_before() {
    // The literature's draws come from their own stream: switching them on
    // changes the length (so the phases past it) and nothing drawn before.
    let old = SurgerySpec::default();
    let new = SurgerySpec {
        literature: Some(LiteratureSpec::default()),
        duration_s: 290.0 * 60.0,
        ..old
    };
    for seed in 0..50 {
        let a = Procedure::draw(&old, seed);
        let b = Procedure::draw(&new, seed);
        assert_eq!(a.duration_s, old.duration_s);
        assert!(a.literature.is_none());
        assert_eq!(a.switches_s[0], b.switches_s[0], "seed {seed}");
        assert_eq!(a.exposures_m[0], b.exposures_m[0], "seed {seed}");
        let l = b.literature.unwrap();
        assert_eq!(b.sensitivity(), l.sensitivity);
        assert!(*b.switches_s.last().unwrap() >= b.duration_s);
    }
}

#[test]
fn the_longest_procedure_runs_to_its_end_in_the_kinematic_model() {
    let spec = SurgerySpec::literature();
    let seed = (0..2000u64)
        .find(|&s| spec.literature.unwrap().draw(s).0 >= 280.0 * 60.0)
        .expect("a procedure of 280 min or more among 2000");
    let mut env = v2_env(&spec);
    let out = run(&mut env, &mut ConstantPosition(0.009), seed, 3600.0);
    let p = env.core().procedure().unwrap().clone();
    assert!(p.duration_s >= 280.0 * 60.0);
    let books = env.core().clinical_outcome().unwrap();
    assert!(books.completed, "the procedure ran to its end");
    assert_eq!(
        env.core().steps() as f64,
        (p.duration_s / env.task().ts_s).ceil()
    );
    assert!(!out.nan && out.breaches == 0, "{out:?}");
    assert!(out.demand_s > 0.5 * p.duration_s, "{out:?}");
}

#[test]
fn the_fold_drifts_away_from_a_held_blade_and_its_pressure_falls() {
    let spec = SurgerySpec::literature();
    let still = SurgerySpec {
        literature: spec.literature.map(|l| LiteratureSpec {
            shift_fraction: [0.0, 0.0],
            ..l
        }),
        ..spec
    };
    // A patient whose fold moves at least 5 mm.
    let seed = (0..500u64)
        .find(|&s| spec.literature.unwrap().draw(s).1.shift_m > 5e-3)
        .unwrap();
    let hold = |spec: &SurgerySpec| {
        let mut env = v2_env(spec);
        let mut room = neuroretract::surgery::OperatingRoom::new(ConstantPosition(0.009), &env);
        let mut obs = env.reset_to(env.task().target.nominal_m(), seed);
        let mut last = (0.0, 0.0, 0.0);
        for _ in 0..(40 * 60) {
            let v = neuroretract::control::Controller::act(&mut room, &obs);
            let step = env.step(v);
            last = (
                step.info.x_m,
                step.info.pressure_pa,
                env.core().rest_offset_m(),
            );
            obs = step.obs;
        }
        last
    };
    let (x_drift, p_drift, offset) = hold(&spec);
    let (x_still, p_still, none) = hold(&still);
    assert_eq!(none, 0.0);
    let l = spec.literature.unwrap().draw(seed).1;
    let want = l.shift_m * (1.0 - (-40.0f64 / 30.0).exp());
    assert!(
        (offset - want).abs() < 1e-5,
        "offset {offset} m, want {want}"
    );
    assert!(
        (x_drift - x_still).abs() < 1e-4,
        "the blade held at {x_drift} and {x_still}"
    );
    assert!(
        p_drift < 0.5 * p_still,
        "the fold moved {:.1} mm away: {p_drift:.0} Pa against {p_still:.0} Pa",
        offset * 1e3
    );
}

#[test]
fn the_force_sensor_drifts_while_pressing_and_re_zeroes_when_free() {
    let spec = SurgerySpec::literature();
    let l = spec.literature.unwrap();
    let mut env = v2_env(&spec);
    // A procedure long enough for the three presses.
    let seed = (1_000_000..1_001_000u64)
        .find(|&s| l.draw(s).0 >= 95.0 * 60.0)
        .unwrap();
    let _ = env.reset_to(env.task().target.nominal_m(), seed);
    let mut worst_pressing: f64 = 0.0;
    let mut worst_free: f64 = 0.0;
    let mut x_m: f64 = 0.0;
    for k in 0..(90 * 60) {
        // Hold at 10 mm for 30 min, then let go for a minute, and again.
        let v = if (k / 60) % 31 == 30 {
            -0.01
        } else {
            (0.010 - x_m).clamp(-0.002, 0.002)
        };
        let s = env.step(v);
        x_m = s.info.x_m;
        let err = (s.info.sensed_force_n - s.info.force_n).abs();
        assert!(err <= l.force_error_bound_n() + 1e-9, "step {k}: {err} N");
        if s.info.force_n > 0.0 {
            worst_pressing = worst_pressing.max(err);
        } else {
            worst_free = worst_free.max(err);
        }
        if s.done() {
            break;
        }
    }
    // Free, the zero is back: only the noise (3 deviations).
    assert!(
        worst_free <= 3.0 * l.force_noise_sd_n + 1e-12,
        "{worst_free} N"
    );
    assert!(worst_free > 0.0, "the blade was released");
    // Pressing for 30 min, the zero has walked past the noise.
    assert!(
        worst_pressing > 3.0 * l.force_noise_sd_n,
        "{worst_pressing} N"
    );
}

#[test]
fn the_flow_monitor_reads_once_a_minute_what_the_hidden_tolerance_lets_through() {
    let spec = SurgerySpec::literature();
    let l = spec.literature.unwrap();
    let mut env = v2_env(&spec);
    assert_eq!(env.obs_dim(), 7);
    // A sensitive patient: 40 mmHg on the blade reads as over 80.
    let seed = (1_000_000..1_001_000u64)
        .find(|&s| l.draw(s).1.sensitivity > 2.0 && l.draw(s).0 >= 15.0 * 60.0)
        .unwrap();
    let obs = env.reset_to(env.task().target.nominal_m(), seed);
    assert_eq!(obs.dim, 7);
    assert_eq!(obs.surgery.unwrap().flow_fraction, Some(1.0));
    let mut readings = vec![];
    let mut room = neuroretract::surgery::OperatingRoom::new(ConstantPosition(0.012), &env);
    let mut obs = obs;
    for _ in 0..600 {
        let v = neuroretract::control::Controller::act(&mut room, &obs);
        obs = env.step(v).obs;
        readings.push(obs.surgery.unwrap().flow_fraction.unwrap());
    }
    for (k, w) in readings.windows(2).enumerate() {
        // A new reading only at a whole minute.
        if (k + 2) % 60 != 0 {
            assert_eq!(w[0], w[1], "step {}", k + 1);
        }
    }
    assert!(readings.iter().all(|f| f.is_finite() && *f >= 0.0));
    assert!(
        readings[599] < 1.0,
        "pressing lowers the flow: {}",
        readings[599]
    );
}

#[test]
fn the_harm_models_read_the_hidden_sensitivity() {
    // The same controller on many patients: those whose hidden
    // sensitivity is high are harmed more under every model.
    let spec = SurgerySpec::literature();
    let l = spec.literature.unwrap();
    let mut env = v2_env(&spec);
    let (mut high, mut low) = (vec![], vec![]);
    for seed in 0..200u64 {
        let s = l.draw(seed).1.sensitivity;
        if (0.5..=2.0).contains(&s) {
            continue;
        }
        let _ = run(&mut env, &mut ConstantPosition(0.0105), seed, 3600.0);
        let h = env.core().clinical_outcome().unwrap().harm_models.unwrap();
        assert!(h.iter().all(|p| (0.0..=1.0).contains(p)), "{h:?}");
        if s > 2.0 {
            high.push(h);
        } else {
            low.push(h);
        }
    }
    assert!(high.len() > 10 && low.len() > 10);
    for m in 0..3 {
        let mean = |v: &[[f64; 3]]| v.iter().map(|h| h[m]).sum::<f64>() / v.len() as f64;
        assert!(
            mean(&high) > mean(&low),
            "model {m}: {} against {}",
            mean(&high),
            mean(&low)
        );
    }
}

#[test]
fn the_two_parameter_mpc_recovers_an_offset_and_a_scale() {
    // Readings of an elastic fold 3 mm away, 1.3 times the nominal
    // stiffness, along a blade that moves: the fit finds both.
    let tissue = v2_env(&SurgerySpec::literature())
        .core()
        .nominal_tissue()
        .clone();
    let mut c = Mpc2::new(tissue.clone(), 0.0, 10.0);
    let (d, theta) = (3e-3, 1.3);
    for k in 0..200 {
        let x = 4e-3 + 6e-3 * (0.5 + 0.5 * (k as f64 / 10.0).sin());
        let p = theta * tissue.pressure_pa(tissue.elastic_force_n(x - d));
        c.act(&SurgeryObs {
            t_s: k as f64,
            demand: true,
            mean_arterial_mmhg: 85.0,
            x_m: x,
            pressure_pa: p,
            exposure_m: 0.01,
            tolerance_m: 1e-3,
            ts_s: 1.0,
            v_max_m_s: 0.005,
            overshoot_m: 0.012,
            flow_fraction: None,
        });
    }
    assert!((c.offset_m - d).abs() < 1e-9, "offset {} m", c.offset_m);
    assert!((c.estimate - theta).abs() < 1e-6, "scale {}", c.estimate);
    let _ = PA_PER_MMHG;
}

#[test]
fn the_arm_refuses_the_literatures_hidden_state() {
    let e = EnvKind::Arm
        .build(&Suite::SurgeryV2.config(), None)
        .err()
        .expect("the arm refuses it")
        .to_string();
    assert!(
        e.contains("task.clinical.surgery.literature") && e.contains("kinematic"),
        "{e}"
    );
}

#[test]
fn bad_literature_settings_name_the_field_and_value() {
    let base = SurgerySpec::literature();
    let l = base.literature.unwrap();
    let cases: Vec<(&str, LiteratureSpec)> = vec![
        (
            "tolerance_spread",
            LiteratureSpec {
                tolerance_spread: 0.5,
                ..l
            },
        ),
        (
            "duration_range_min",
            LiteratureSpec {
                duration_range_min: [14.0, 400.0],
                ..l
            },
        ),
        (
            "shift_fraction",
            LiteratureSpec {
                shift_fraction: [0.0, 1.5],
                ..l
            },
        ),
        (
            "force_drift_max_n",
            LiteratureSpec {
                force_drift_max_n: f64::NAN,
                ..l
            },
        ),
        (
            "shift_time_constant_min",
            LiteratureSpec {
                shift_time_constant_min: 0.0,
                ..l
            },
        ),
    ];
    for (field, bad) in cases {
        let spec = SurgerySpec {
            literature: Some(bad),
            ..base
        };
        let e = spec.validate().expect_err(field).to_string();
        assert!(
            e.contains(&format!("task.clinical.surgery.literature.{field}")),
            "{field}: {e}"
        );
    }
}

mod belief_planner {
    use super::*;
    use neuroretract::ischaemia::{flow_fraction, IschaemiaParams};
    use neuroretract::surgery::belief::{Belief, BeliefParams, BeliefPlanner, BELIEF_GRID};
    use rand::SeedableRng;

    const AREA_M2: f64 = 8e-4;
    const HOLD_M: f64 = 0.009775;

    fn planner(risk_threshold: f64, lookahead_s: f64) -> BeliefPlanner {
        BeliefPlanner::new(
            &SurgerySpec::literature(),
            AREA_M2,
            HOLD_M,
            BeliefParams {
                risk_threshold,
                lookahead_s,
            },
        )
        .unwrap()
    }

    #[test]
    fn it_is_deterministic_and_resets_between_procedures() {
        let spec = SurgerySpec::literature();
        let mut env = v2_env(&spec);
        let mut p = planner(0.01, 480.0);
        let a = run(&mut env, &mut p, 7, 3600.0);
        let _ = run(&mut env, &mut p, 11, 3600.0);
        let b = run(&mut env, &mut p, 7, 3600.0);
        let c = run(&mut env, &mut planner(0.01, 480.0), 7, 3600.0);
        assert_eq!(a, b);
        assert_eq!(a, c);
    }

    #[test]
    fn fed_the_monitor_readings_the_belief_concentrates_on_the_true_sensitivity() {
        // Readings drawn from the monitor's model at pressures over the
        // range a blade presses (10-90 mmHg, so every sensitivity of the
        // grid has its flow under normal at some of them), MAP 85 mmHg.
        let l = LiteratureSpec::default();
        let params = IschaemiaParams {
            mean_arterial_mmhg: 85.0,
            ..IschaemiaParams::default()
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for s_true in [0.4, 0.6, 0.9, 1.3, 1.9, 2.6] {
            let mut b = Belief::prior(l.tolerance_spread, BELIEF_GRID);
            let prior_mass = b.mass_near(s_true, 1.15);
            for k in 0..60 {
                let p_pa = (10.0 + 80.0 * (k % 9) as f64 / 8.0) * PA_PER_MMHG;
                let f = flow_fraction(&params, s_true * p_pa);
                let e = neuroretract::tissue::truncated_normal(&mut rng, l.flow_noise_sd);
                let reading = (f * (1.0 + e)).max(0.0);
                b.update_flow(reading, p_pa, 85.0, l.flow_noise_sd, 0.0);
            }
            let mass = b.mass_near(s_true, 1.15);
            assert!(
                mass > 0.9 && b.sd_ln() < 0.06,
                "s {s_true}: mass within 15% {mass:.3} (prior {prior_mass:.3}), sd of ln s {:.3}",
                b.sd_ln()
            );
            assert!(
                (b.mean_ln() - s_true.ln()).abs() < 0.05,
                "s {s_true}: posterior mean {}",
                b.mean_ln().exp()
            );
        }
    }

    #[test]
    fn on_sensitive_patients_the_procedures_readings_concentrate_the_belief() {
        // The first training patients more sensitive than 1.5, the blade
        // at the hold (threshold 1: no release). Where the hold's pressure
        // lowers the flow, the readings pin the sensitivity down; where it
        // does not (a soft tissue), they only bound it above. Either way the
        // truth stays inside the posterior's 1-99% interval.
        let spec = SurgerySpec::literature();
        let seeds: Vec<u64> = (0..400u64)
            .filter(|&s| Procedure::draw(&spec, s).sensitivity() > 1.5)
            .take(8)
            .collect();
        assert_eq!(seeds.len(), 8);
        let mut env = v2_env(&spec);
        let prior = Belief::prior(7.5, BELIEF_GRID);
        let mut masses = Vec::new();
        for &seed in &seeds {
            let s_true = Procedure::draw(&spec, seed).sensitivity();
            let mut p = planner(1.0, 0.0);
            run(&mut env, &mut p, seed, 3600.0);
            assert!(p.readings >= 14, "a reading a minute: {}", p.readings);
            let b = &p.belief;
            assert!(
                b.quantile(0.01) <= s_true && s_true <= b.quantile(0.99) * 1.0001,
                "seed {seed}, s {s_true:.2}: outside {:.2}-{:.2}",
                b.quantile(0.01),
                b.quantile(0.99)
            );
            masses.push(b.mass_near(s_true, 1.25) / prior.mass_near(s_true, 1.25));
        }
        masses.sort_by(f64::total_cmp);
        eprintln!("posterior over prior mass within 25% of the truth: {masses:?}");
        assert!(
            masses[4] > 3.0,
            "the median patient's mass within 25% is {:.2} times the prior's: {masses:?}",
            masses[4]
        );
    }

    #[test]
    fn it_never_breaches_the_ceiling() {
        let spec = SurgerySpec::literature();
        let mut env = v2_env(&spec);
        for seed in 0..5 {
            for (r, l) in [(0.01, 480.0), (0.1, 120.0)] {
                let out = run(&mut env, &mut planner(r, l), seed, 3600.0);
                assert!(out.breaches == 0 && !out.nan, "seed {seed}: {out:?}");
            }
        }
    }

    #[test]
    fn a_release_it_calls_averts_the_holds_infarct_on_a_sensitive_patient() {
        // Patient 501610 (neither a training nor a held-out patient),
        // sensitivity 2.43: the hold infarcts by the criterion.
        let spec = SurgerySpec::literature();
        let mut env = v2_env(&spec);
        let hold = run(&mut env, &mut ConstantPosition(HOLD_M), 501_610, 3600.0);
        assert_eq!(hold.infarct_criterion, 1.0, "{hold:?}");
        let p = run(&mut env, &mut planner(0.01, 480.0), 501_610, 3600.0);
        assert_eq!(p.infarct_criterion, 0.0, "{p:?}");
        assert!(p.breaches == 0);
        eprintln!(
            "hold J {} s, planner J {} s (lost {} s)",
            hold.j_s, p.j_s, p.lost_s
        );
        assert!(p.j_s < hold.j_s, "{p:?} against the hold's {hold:?}");
    }

    #[test]
    fn bad_parameters_are_refused_by_name() {
        let spec = SurgerySpec::literature();
        for (r, l, field) in [
            (0.0, 60.0, "belief_planner.risk_threshold"),
            (1.5, 60.0, "belief_planner.risk_threshold"),
            (f64::NAN, 60.0, "belief_planner.risk_threshold"),
            (0.1, -1.0, "belief_planner.lookahead_s"),
            (0.1, f64::INFINITY, "belief_planner.lookahead_s"),
        ] {
            let e = BeliefPlanner::new(
                &spec,
                AREA_M2,
                HOLD_M,
                BeliefParams {
                    risk_threshold: r,
                    lookahead_s: l,
                },
            )
            .unwrap_err()
            .to_string();
            assert!(e.contains(field), "{e}");
        }
        let e = BeliefPlanner::new(
            &SurgerySpec::default(),
            AREA_M2,
            HOLD_M,
            BeliefParams {
                risk_threshold: 0.1,
                lookahead_s: 60.0,
            },
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("belief-planner") && e.contains("surgery-v2"),
            "{e}"
        );
    }

    #[test]
    fn it_is_a_yardstick_of_surgery_v2_only() {
        assert!(Suite::SurgeryV2
            .yardstick_names()
            .contains(&"belief-planner"));
        assert!(!Suite::Surgery.yardstick_names().contains(&"belief-planner"));
    }
}

#[test]
fn the_packaged_learner_config_is_the_suite_and_trains_on_its_training_patients() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/surgery_v2.toml");
    let config =
        neuroretract::config::Config::load(&path, neuroretract::task::Preset::Surgery).unwrap();
    assert_eq!(
        neuroretract::bench::suite_of(&config),
        Some(Suite::SurgeryV2)
    );
    let text = std::fs::read_to_string(&path).unwrap();
    let table: toml::Table = text.parse().unwrap();
    let train = neuroretract::run::resolve::train_config_with(
        neuroretract::task::Preset::Surgery,
        table["train"].as_table().unwrap(),
        "assets/surgery_v2.toml",
    )
    .unwrap();
    train.validate().unwrap();
    // Every training episode a training patient (seeds 0-399), never a
    // held-out one (from 1000000); whole procedures (up to 290 min).
    assert_eq!(
        train.episode_seeds,
        Some(Suite::SurgeryV2.training_patients())
    );
    assert!(train.episode_seeds.unwrap() <= neuroretract::bench::HELD_OUT_FIRST_SEED);
    assert_eq!(train.max_steps_per_episode, config.task.horizon_steps);
    assert_eq!(
        (train.agent.history.steps, train.agent.history.stride),
        (8, 30)
    );
    assert_eq!(train.agent.gamma, 0.999);
}
