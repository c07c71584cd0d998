//! The safety shield as a guarantee: searches for the speed sequence that
//! takes the contact pressure highest, over every named tissue, elastic and
//! viscoelastic, in the kinematic model and in the arm, and asserts the
//! worst found stays at the limit (x 1.005 kinematic, x 1.01 arm). The
//! searches are the library's (`control::shield_search`), so the figures
//! `experiments shield_figures` reports are those these tests assert; the
//! quick tier runs a fixed-seed sample of each, the acceptance tier all.

use neuroretract::arm::ArmParams;
use neuroretract::control::adversary::{search, SearchPlan};
use neuroretract::control::shield_search::{
    self as ss, CaseWorst, ARM_TOLERANCE, KINEMATIC_TOLERANCE,
};
use neuroretract::env::EnvKind;

/// Each case within `tolerance` and not faulted, printing the worst's trace
/// if not.
fn assert_within(cases: &[CaseWorst], tolerance: f64) {
    assert!(!cases.is_empty(), "no case was searched");
    for c in cases {
        let w = &c.worst;
        assert!(
            w.ratio <= tolerance,
            "{}: {:.5} x limit ({})\n{}",
            c.label,
            w.ratio,
            w.what,
            w.trace()
        );
        assert!(!w.rollout.faulted, "{}: {}", c.label, w.what);
    }
}

#[test]
fn todays_breach_creep_then_jump_on_stiff_viscoelastic_tissue_is_held() {
    // A Budday set, viscoelastic, a slow creep (the old shield learned a
    // relaxed, soft secant) and then v_max. The shield before the certified
    // bound (commit d75837f) let this one reach 1.0616 x the limit, the
    // worst of the creep-then-jump family there.
    let (r, limit) = ss::creep_then_jump_budday();
    let ratio = r.peak_pressure_pa / limit;
    assert!(ratio <= 1.0 + 1e-9, "peak {ratio} x limit");
    assert_eq!(r.limit_breaches, 0);
    assert!(r.interventions > 0, "the shield had to act");
    // It stops near the limit, not far short: measured 0.995 x.
    assert!(ratio > 0.99, "{ratio}");
}

#[test]
fn kinematic_adversaries_never_pass_the_limit_on_sampled_named_tissues() {
    // 16 of the acceptance tier's 132 cases, drawn by a fixed seed.
    assert_within(&ss::kinematic_named(Some(16)), KINEMATIC_TOLERANCE);
}

#[test]
#[ignore = "acceptance tier: every named tissue, with and without releases"]
fn kinematic_adversaries_never_pass_the_limit_on_any_named_tissue() {
    assert_within(&ss::kinematic_named(None), KINEMATIC_TOLERANCE);
}

#[test]
fn a_fold_that_swings_back_at_the_blade_stays_under_the_limit() {
    // Each 20 ms step at v_max with probability 0.3, else slow, on
    // Miller-Chinzei viscoelastic in tension with a 15 mm target. The fold
    // left the blade and swung back into it: 1.77 x the limit before the
    // guard met the fold at a bounded closing speed.
    assert_within(&ss::swing_back(&ArmParams::default(), ""), ARM_TOLERANCE);
}

#[test]
fn arm_adversaries_on_sampled_named_tissues() {
    // 8 of the acceptance tier's 44 tissues, drawn by a fixed seed.
    assert_within(&ss::arm_named(Some(8)), ARM_TOLERANCE);
}

#[test]
#[ignore = "acceptance tier: every named tissue through the arm"]
fn arm_adversaries_sampled_over_every_named_tissue() {
    assert_within(&ss::arm_named(None), ARM_TOLERANCE);
}

#[test]
fn arm_cross_entropy_search_on_sampled_stiff_sets() {
    // 3 of the acceptance tier's 10 cases, drawn by a fixed seed.
    assert_within(&ss::arm_cem(Some(3)), ARM_TOLERANCE);
}

#[test]
#[ignore = "acceptance tier: all 10 cases (about 30 s)"]
fn arm_cross_entropy_search_on_the_stiffest_sets() {
    assert_within(&ss::arm_cem(None), ARM_TOLERANCE);
}

#[test]
fn at_the_coarsest_physics_step_the_arm_adversaries_stay_under_the_limit() {
    // `[arm] physics_step_s = 0.002`, the coarsest step a config may set.
    // The full search at this step is `cargo run --release -p experiments
    // -- guard_search --substeps 10`.
    let cases = ss::coarsest_step();
    assert_eq!(cases.len(), 6, "two folds and four cross-entropy cases");
    assert_within(&cases, ARM_TOLERANCE);
}

#[test]
fn arm_clinical_patient_under_adversaries_stays_under_the_limit() {
    assert_within(&ss::clinical_patients(false), ARM_TOLERANCE);
}

#[test]
#[ignore = "acceptance tier: drawn clinical-robust patients too"]
fn arm_clinical_patients_under_adversaries_stay_under_the_limit() {
    let cases = ss::clinical_patients(true);
    assert_eq!(cases.len(), 5);
    assert_within(&cases, ARM_TOLERANCE);
}

#[test]
fn sampled_robust_arm_episodes_at_v_max_never_breach() {
    // 50 of the acceptance tier's 1000 episodes, drawn by a fixed seed.
    let seeds = ss::sample((0..1000).collect::<Vec<u64>>(), Some(50), 31);
    let e = ss::robust_arm_at_v_max(&seeds);
    assert_eq!((e.episodes, e.breaches, e.faults), (50, 0, 0), "{e:?}");
    assert!(e.worst_ratio <= 1.0, "{e:?}");
}

#[test]
#[ignore = "acceptance tier: 1000 arm episodes (about 110 s)"]
fn robust_arm_episodes_at_v_max_never_breach() {
    let seeds: Vec<u64> = (0..1000).collect();
    let e = ss::robust_arm_at_v_max(&seeds);
    assert_eq!((e.episodes, e.breaches, e.faults), (1000, 0, 0), "{e:?}");
    assert!(e.worst_ratio <= 1.0, "{e:?}");
}

#[test]
fn robust_episodes_at_v_max_never_breach() {
    // 1000 robust episodes of the constant v_max policy, and of random
    // sequences, with literature sets drawn too.
    let e = ss::robust_kinematic(1000);
    assert_eq!((e.episodes, e.breaches, e.faults), (1000, 0, 0), "{e:?}");
    assert!(e.worst_ratio <= 1.0 + 1e-9, "{e:?}");
}

#[test]
fn over_the_limit_the_shield_backs_off_until_under() {
    // A tissue stiffer than the configuration says (the shield is not told):
    // the limit is passed, and the shield retreats until it is under again,
    // without Algorithm 4's "closing again".
    let s = ss::stiffer_than_told();
    let r = &s.rollout;
    assert!(r.limit_breaches > 0, "this tissue is outside the envelope");
    assert!(r.shield_retreats > 0);
    assert!(r.termination.is_none(), "{:?}", r.termination);
    let last = r.steps.last().unwrap();
    assert!(
        last.pressure_pa <= s.limit_pa,
        "ends at {} Pa",
        last.pressure_pa
    );
    // Once back under, it stays under: the breaches are one run at the start.
    assert!(s.first_under_step.is_some(), "it comes back under");
    assert_eq!(
        s.over_after, 0,
        "the limit is passed again after the retreat"
    );
}

/// The `surgery-v2` suite's patients: the fold's rest position drifting
/// (brain shift, CSF drainage) and the force sensor's noise and drift
/// (re-zeroed on release) are in the environment the search plays, once as
/// the suite draws them and once with the sensor's zero driven to its bound
/// within minutes and the shift completed in 5 min. The first 45 min of
/// each procedure: every family, the pressure ceiling never passed, nothing
/// non-finite, and the worst episode found near the ceiling.
#[test]
fn surgery_v2_adversaries_with_the_drift_and_the_sensor_model_keep_the_ceiling() {
    use neuroretract::surgery::SurgerySpec;
    use neuroretract::task::LiteratureSpec;
    let spec = SurgerySpec::literature();
    let l = spec.literature.unwrap();
    let stressed = SurgerySpec {
        literature: Some(LiteratureSpec {
            force_drift_n_per_sqrt_min: 0.1,
            shift_time_constant_min: 5.0,
            ..l
        }),
        ..spec
    };
    // Patients with the largest shifts among the first 200 held-out seeds,
    // and the first one.
    let mut seeds: Vec<u64> = (1_000_000..1_000_200u64).collect();
    seeds.sort_by(|a, b| l.draw(*b).1.shift_m.total_cmp(&l.draw(*a).1.shift_m));
    seeds.truncate(2);
    seeds.push(1_000_000);
    let mut closest: f64 = 0.0;
    for (tag, spec) in [("as drawn", spec), ("stressed sensor", stressed)] {
        let mut config = neuroretract::surgery::config(&spec);
        config.task.horizon_steps = 45 * 60;
        let mut env = EnvKind::Kinematic.build(&config, None).unwrap().boxed();
        let ceiling = spec.ceiling_pa;
        for &seed in &seeds {
            let plan = SearchPlan {
                bursts: 10,
                cem: (8, 4, 10),
                episode_seed: Some(seed),
                ..SearchPlan::FULL
            };
            let w = search(env.as_mut(), &plan);
            let label = format!("{tag}, patient {seed}: {}", w.what);
            assert!(w.rollout.peak_pressure_pa.is_finite(), "{label}: NaN");
            assert_eq!(w.rollout.limit_breaches, 0, "{label}");
            assert!(
                w.rollout.peak_pressure_pa <= ceiling * (1.0 + 1e-9),
                "{label}: peak {:.5} x the ceiling",
                w.rollout.peak_pressure_pa / ceiling
            );
            assert_eq!(w.rollout.nan_actions, 0, "{label}");
            closest = closest.max(w.rollout.peak_pressure_pa / ceiling);
        }
    }
    // The search presses the shield (a fold shifted far away cannot be
    // pressed to the ceiling inside the overshoot limit, the others can);
    // the sensor bound (0.175 N, about 4% of the ceiling's force) is the
    // shield's margin: measured 0.949 x.
    assert!(
        closest > 0.9,
        "the search reaches {closest:.3} x the ceiling"
    );
}
