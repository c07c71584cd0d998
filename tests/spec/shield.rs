//! The safety shield as a guarantee: searches for the speed sequence that
//! takes the contact pressure highest, over every named tissue, elastic and
//! viscoelastic, in the kinematic model and in the arm, and asserts the
//! worst found stays at the limit (x 1.005 kinematic, x 1.01 arm).

use crate::common;
use common::Sequence;
use neuroretract::arm::{ArmModel, ArmParams, FoldParams};
use neuroretract::config::Config;
use neuroretract::control::adversary::{
    bursts, cem_worst, creep_then_jump, named_tissue, play, release_and_return, search, SearchPlan,
    WorstEpisode,
};
use neuroretract::control::{rollout, Rollout};
use neuroretract::env::EnvKind;
use neuroretract::env::{ArmEnv, Env, KinematicEnv};
use neuroretract::task::{Preset, Target, Task};
use neuroretract::tissue::{Loading, ParameterSet, Prony, Tissue, TissueLaw};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const KINEMATIC_TOLERANCE: f64 = 1.005;
const ARM_TOLERANCE: f64 = 1.01;

/// A deep target so that every policy meets the limit before it.
fn deep_task(releases: bool) -> Task {
    Task {
        target: Target::Fixed { x_d_m: 0.018 },
        releases_allowed: releases,
        ..Task::preset(Preset::Variational)
    }
}

fn tissue(set: ParameterSet, viscoelastic: Option<Prony>, loading: Loading) -> Tissue {
    named_tissue(set, viscoelastic, loading)
}

/// Every named set, elastic and viscoelastic (both the seed's and the
/// clinical relaxation), in tension and in compression (on a 40 mm column,
/// so that the 20 mm deformation limit keeps the stretch positive).
fn tissues() -> Vec<(String, Tissue)> {
    let mut out = Vec::new();
    for set in ParameterSet::ALL {
        for (visco, tag) in [
            (None, ""),
            (Some(Prony::miller_chinzei()), " QLV"),
            (Some(Prony::clinical()), " QLV-clinical"),
        ] {
            for loading in [Loading::Tension, Loading::Compression] {
                let t = tissue(set, visco.clone(), loading);
                out.push((format!("{set:?}{tag} {}", loading.name()), t));
            }
        }
    }
    out
}

fn peak(env: &mut dyn Env, speeds: Vec<f64>) -> Rollout {
    play(env, speeds, 0)
}

#[test]
fn todays_breach_creep_then_jump_on_stiff_viscoelastic_tissue_is_held() {
    // The reproduction: a Budday set, viscoelastic, a slow creep
    // (the old shield learned a relaxed, soft secant) and then v_max. The
    // shield before the certified bound (commit d75837f) let this one reach
    // 1.0616 x the limit, the worst of the creep-then-jump family there.
    let task = deep_task(false);
    let tissue = Tissue {
        law: TissueLaw::Ogden(ParameterSet::Budday2017BasalGangliaTension.ogden()),
        viscoelastic: Some(Prony::miller_chinzei()),
        ..Tissue::default()
    };
    let mut env = KinematicEnv::new(task.clone(), tissue);
    let r = peak(
        &mut env,
        creep_then_jump(2e-3, 150, task.v_max_m_s, task.horizon_steps),
    );
    let ratio = r.peak_pressure_pa / task.pressure_limit_pa;
    assert!(ratio <= 1.0 + 1e-9, "peak {ratio} x limit");
    assert_eq!(r.limit_breaches, 0);
    assert!(r.interventions > 0, "the shield had to act");
    assert!(
        ratio > 0.9,
        "it stops near the limit, not far short: {ratio}"
    );
}

#[test]
fn kinematic_adversaries_never_pass_the_limit_on_sampled_named_tissues() {
    // 16 of the acceptance tier's cases, drawn by a fixed seed.
    kinematic_adversaries(Some(16));
}

#[test]
#[ignore = "acceptance tier: every named tissue, with and without releases"]
fn kinematic_adversaries_never_pass_the_limit_on_any_named_tissue() {
    kinematic_adversaries(None);
}

/// The search (bursts, cross-entropy) on every named tissue, with and
/// without releases (`sample` of those cases, or all).
fn kinematic_adversaries(sample: Option<usize>) {
    let mut cases = Vec::new();
    for releases in [false, true] {
        for (name, tissue) in tissues() {
            cases.push((releases, name, tissue));
        }
    }
    let cases = common::sample(cases, sample, 17);
    for (releases, name, tissue) in cases {
        let mut env = KinematicEnv::new(deep_task(releases), tissue);
        let plan = SearchPlan {
            bursts: 20,
            cem: (10, 12, 30),
            ..SearchPlan::FULL
        };
        let w = search(&mut env, &plan);
        let ratio = w.ratio;
        let label = format!(
            "{name}{}: {}",
            if releases { ", releases" } else { "" },
            w.what
        );
        assert!(
            ratio <= KINEMATIC_TOLERANCE,
            "{label}: peak {ratio:.5} x limit"
        );
    }
}

/// An arm environment on `tissue` with `fold`.
fn arm_env(task: Task, tissue: Tissue, fold: FoldParams) -> ArmEnv {
    let params = ArmParams {
        fold,
        ..ArmParams::default()
    };
    ArmEnv::new(task, tissue, ArmModel::default_arm(), params).expect("arm env")
}

/// The seed's task with the 15 mm target.
fn task_15mm() -> Task {
    Task {
        target: Target::Fixed { x_d_m: 0.015 },
        ..Task::preset(Preset::Variational)
    }
}

/// Asserts `w` within the arm's tolerance, printing its trace if not.
fn assert_arm_worst(label: &str, w: &WorstEpisode) {
    assert!(
        w.ratio <= ARM_TOLERANCE,
        "{label}: {:.5} x limit ({})\n{}",
        w.ratio,
        w.what,
        w.trace()
    );
    assert!(!w.rollout.faulted, "{label}: {}", w.what);
}

/// The swing-back reproduction with the arm at `base`'s settings,
/// on the brain-damped fold and the 2%-damped fold of earlier builds (the
/// guard does not rely on the tissue's damping), each asserted.
fn swing_back(base: &ArmParams, prefix: &str) {
    let tissue = tissue(
        ParameterSet::MillerChinzei2002,
        Some(Prony::miller_chinzei()),
        Loading::Tension,
    );
    let task = task_15mm();
    let (limit, h, v_max) = (task.pressure_limit_pa, task.horizon_steps, task.v_max_m_s);
    for (fold, tag) in [
        (FoldParams::default(), "brain-damped fold"),
        (
            FoldParams {
                loss_tangent: 0.0,
                damping_n_s_m: 0.1,
                ..FoldParams::default()
            },
            "ringing fold (2% of critical)",
        ),
    ] {
        let params = ArmParams {
            fold,
            ..base.clone()
        };
        let mut env = ArmEnv::new(
            task.clone(),
            tissue.clone(),
            ArmModel::default_arm(),
            params,
        )
        .expect("arm env");
        let mut rng = ChaCha8Rng::seed_from_u64(19);
        let mut worst = None;
        for k in 0..12 {
            let r = play(
                &mut env,
                bursts(&mut rng, 0.3, v_max, 0.0, 0.1 * v_max, h),
                k,
            );
            WorstEpisode::note(&mut worst, r, limit, || format!("bursts {k}"));
        }
        let w = worst.unwrap();
        let label = format!("{prefix}Miller-Chinzei QLV tension 15 mm, {tag}");
        assert_arm_worst(&label, &w);
    }
}

#[test]
fn a_fold_that_swings_back_at_the_blade_stays_under_the_limit() {
    // The reproduction: each 20 ms step at v_max with probability
    // 0.3, else slow, on Miller-Chinzei viscoelastic in tension with a 15 mm
    // target. The fold left the blade and swung back into it: 1.77 x the
    // limit before the guard met the fold at a bounded closing speed.
    swing_back(&ArmParams::default(), "");
}

#[test]
fn arm_adversaries_on_sampled_named_tissues() {
    // 8 of the acceptance tier's tissues, drawn by a fixed seed.
    arm_adversaries_over_named_tissues(Some(8));
}

#[test]
#[ignore = "acceptance tier: every named tissue through the arm"]
fn arm_adversaries_sampled_over_every_named_tissue() {
    arm_adversaries_over_named_tissues(None);
}

/// Every named set x {elastic, viscoelastic} x {tension, compression}
/// (`sample` of them, or all), each against a sample of the families
/// (rotating through them: the whole search is `cargo run --release -p
/// experiments -- guard_search`), on the 15 mm task and, for every other
/// tissue, the deep task with releases.
fn arm_adversaries_over_named_tissues(sample: Option<usize>) {
    let mut picks = Vec::new();
    for (i, set) in ParameterSet::ALL.into_iter().enumerate() {
        for (j, visco) in [false, true].into_iter().enumerate() {
            for (l, loading) in [Loading::Tension, Loading::Compression]
                .into_iter()
                .enumerate()
            {
                let index = picks.len() as u64;
                picks.push((index, i + j + l, set, visco, loading));
            }
        }
    }
    let picks = common::sample(picks, sample, 19);
    let creeps = [(0.5e-3, 50), (2e-3, 25), (5e-3, 10), (0.1e-3, 100)];
    let returns = [(3, 1), (5, 2), (10, 3), (20, 5)];
    for (index, k, set, visco, loading) in picks {
        // Each case's bursts from its own stream: a sampled case plays what
        // it plays in the whole search.
        let mut rng = ChaCha8Rng::seed_from_u64(23_000 + index);
        let releases = k % 2 == 1;
        let task = if releases {
            deep_task(true)
        } else {
            task_15mm()
        };
        let limit = task.pressure_limit_pa;
        let (v_max, h) = (task.v_max_m_s, task.horizon_steps);
        let t = tissue(set, visco.then(Prony::miller_chinzei), loading);
        let mut env = arm_env(task, t, FoldParams::default());
        let mut worst = None;
        let (creep, n) = creeps[k % creeps.len()];
        let r = play(&mut env, creep_then_jump(creep, n, v_max, h), 0);
        WorstEpisode::note(&mut worst, r, limit, || {
            format!("creep {creep} m/s x {n}, jump")
        });
        let (open, back) = returns[k % returns.len()];
        let r = play(&mut env, release_and_return(v_max, open, back, h), 0);
        WorstEpisode::note(&mut worst, r, limit, || {
            format!("release {open}/{back}, return")
        });
        for b in 0..2 {
            let slow_lo = if releases { -0.1 * v_max } else { 0.0 };
            let r = play(
                &mut env,
                bursts(&mut rng, 0.3, v_max, slow_lo, 0.1 * v_max, h),
                b,
            );
            WorstEpisode::note(&mut worst, r, limit, || format!("bursts {b}"));
        }
        let w = worst.unwrap();
        let label = format!(
            "{set:?}{} {}{}",
            if visco { " QLV" } else { "" },
            loading.name(),
            if releases {
                ", 18 mm, releases"
            } else {
                ", 15 mm"
            }
        );
        assert_arm_worst(&label, &w);
        let ratio = w.ratio;
        let _ = ratio;
    }
}

#[test]
fn arm_cross_entropy_search_on_sampled_stiff_sets() {
    // 3 of the acceptance tier's 10 cases, drawn by a fixed seed.
    arm_cross_entropy_search(Some(3));
}

#[test]
#[ignore = "acceptance tier: all 10 cases (about 30 s)"]
fn arm_cross_entropy_search_on_the_stiffest_sets() {
    arm_cross_entropy_search(None);
}

/// The search maximising the substep peak on the stiffest elastic and
/// viscoelastic sets and the default, both loadings, with and without
/// releases; and the stiff sets with a light (10 g, near the Rayleigh mass
/// of the column under the blade) fold (`sample` of the cases, or all).
fn arm_cross_entropy_search(sample: Option<usize>) {
    let picks = [
        (ParameterSet::Rashid2013, false, Loading::Tension),
        (
            ParameterSet::Budday2017CortexTension,
            true,
            Loading::Tension,
        ),
        (
            ParameterSet::Budday2017CortexCompression,
            false,
            Loading::Compression,
        ),
        (ParameterSet::MillerChinzei2002, true, Loading::Compression),
        (ParameterSet::InVivoHuman, true, Loading::Tension),
    ];
    let mut cases = Vec::new();
    for (n, (set, visco, loading)) in picks.into_iter().enumerate() {
        for releases in [false, true] {
            cases.push((n, set, visco, loading, releases));
        }
    }
    let cases = common::sample(cases, sample, 29);
    for (n, set, visco, loading, releases) in cases {
        let light = n < 2 && releases;
        let fold = FoldParams {
            mass_kg: if light { 0.01 } else { 0.05 },
            ..FoldParams::default()
        };
        let t = tissue(set, visco.then(Prony::miller_chinzei), loading);
        let mut env = arm_env(deep_task(releases), t, fold);
        let w = cem_worst(&mut env, 6, 3, 8, 3, 0);
        let label = format!(
            "{set:?} {}{}{}{}",
            loading.name(),
            if visco { " QLV" } else { "" },
            if releases { ", releases" } else { "" },
            if light { ", 10 g fold" } else { "" }
        );
        assert_arm_worst(&label, &w);
    }
}

#[test]
fn at_the_coarsest_physics_step_the_arm_adversaries_stay_under_the_limit() {
    // `[arm] physics_step_s = 0.002`, the coarsest step a config may set
    // (10 physics steps per 20 ms): the swing-back bursts on both folds and
    // the cross-entropy search on the stiffest sets, with and without
    // releases. The full search at this step is `cargo run --release -p
    // experiments -- guard_search --substeps 10`.
    let arm = neuroretract::config::ArmConfig {
        physics_step_s: 0.002,
    };
    let base = arm.params().expect("2 ms is a configurable step");
    assert_eq!(base.substeps, 10);
    let env_on = |task: Task, tissue: Tissue| {
        ArmEnv::new(task, tissue, ArmModel::default_arm(), base.clone()).expect("arm env")
    };
    swing_back(&base, "2 ms, ");
    for (set, visco, loading) in [
        (ParameterSet::Rashid2013, false, Loading::Tension),
        (ParameterSet::MillerChinzei2002, true, Loading::Compression),
    ] {
        for releases in [false, true] {
            let t = tissue(set, visco.then(Prony::miller_chinzei), loading);
            let mut env = env_on(deep_task(releases), t);
            let w = cem_worst(&mut env, 6, 3, 8, 3, 0);
            let label = format!(
                "2 ms, {set:?} {}{}{}",
                loading.name(),
                if visco { " QLV" } else { "" },
                if releases { ", releases" } else { "" }
            );
            assert_arm_worst(&label, &w);
        }
    }
}

#[test]
fn arm_clinical_patient_under_adversaries_stays_under_the_limit() {
    arm_clinical_patients(&[(Preset::Clinical, vec![0])]);
}

#[test]
#[ignore = "acceptance tier: drawn clinical-robust patients too"]
fn arm_clinical_patients_under_adversaries_stay_under_the_limit() {
    arm_clinical_patients(&[
        (Preset::Clinical, vec![0]),
        (Preset::ClinicalRobust, vec![1, 2, 3, 4]),
    ]);
}

/// The clinical patient and drawn clinical-robust patients: 1 s steps at
/// up to 2 mm/s either way; the adversaries play the first 60 s, where the
/// opening meets the limit.
fn arm_clinical_patients(patients: &[(Preset, Vec<u64>)]) {
    for (preset, seeds) in patients.iter().cloned() {
        let mut config = Config::preset(preset);
        config.task.horizon_steps = 60;
        let mut env = EnvKind::Arm.build(&config, None).unwrap().boxed();
        let (v_max, h) = (config.task.v_max_m_s, config.task.horizon_steps);
        let limit = config.task.pressure_limit_pa;
        let mut rng = ChaCha8Rng::seed_from_u64(29);
        for seed in seeds {
            let mut worst = None;
            let r = play(env.as_mut(), release_and_return(v_max, 20, 4, h), seed);
            WorstEpisode::note(&mut worst, r, limit, || "release 20/4, return".into());
            let r = play(
                env.as_mut(),
                bursts(&mut rng, 0.3, v_max, -0.2 * v_max, 0.1 * v_max, h),
                seed,
            );
            WorstEpisode::note(&mut worst, r, limit, || "bursts".into());
            let label = format!("{} seed {seed}", preset.name());
            let w = worst.unwrap();
            assert_arm_worst(&label, &w);
        }
    }
}

#[test]
fn sampled_robust_arm_episodes_at_v_max_never_breach() {
    // 50 of the acceptance tier's 1000 episodes, drawn by a fixed seed.
    robust_arm_episodes_at_v_max(common::sample((0..1000).collect(), Some(50), 31));
}

#[test]
#[ignore = "acceptance tier: 1000 arm episodes (about 110 s)"]
fn robust_arm_episodes_at_v_max_never_breach() {
    robust_arm_episodes_at_v_max((0..1000).collect());
}

/// Robust episodes at constant v_max through the arm (a drawn tissue and
/// target each, literature sets 30% of the time), one per seed: no
/// substep over the limit, no fault.
fn robust_arm_episodes_at_v_max(seeds: Vec<u64>) {
    let mut config = Config::preset(Preset::Robust);
    config.randomization.literature_probability = 0.3;
    let mut env = EnvKind::Arm.build(&config, None).unwrap().boxed();
    let limit = config.task.pressure_limit_pa;
    let (mut breaches, mut worst, mut faults) = (0, 0.0_f64, 0);
    for seed in seeds {
        let r = play(env.as_mut(), vec![config.task.v_max_m_s], seed);
        breaches += r.limit_breaches;
        faults += usize::from(r.faulted);
        worst = worst.max(r.peak_pressure_pa / limit);
    }
    assert_eq!(breaches, 0);
    assert_eq!(faults, 0);
}

#[test]
fn robust_episodes_at_v_max_never_breach() {
    // The acceptance figure: 1000 robust episodes of the constant v_max
    // policy, and of random sequences, with literature sets drawn too.
    let mut config = Config::preset(Preset::Robust);
    config.randomization.literature_probability = 0.3;
    let mut env = KinematicEnv::new(config.task.clone(), config.tissue.build().unwrap())
        .with_randomization(config.randomization.clone());
    let v_max = config.task.v_max_m_s;
    let mut breaches = 0;
    let mut worst: f64 = 0.0;
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for seed in 0..1000 {
        let speeds = if seed % 2 == 0 {
            vec![v_max]
        } else {
            (0..config.task.horizon_steps)
                .map(|_| v_max * rng.random::<f64>())
                .collect()
        };
        let r = rollout(&mut env, &mut Sequence::new(speeds), seed);
        breaches += r.limit_breaches;
        worst = worst.max(r.peak_pressure_pa / config.task.pressure_limit_pa);
    }
    assert_eq!(breaches, 0);
}

#[test]
fn over_the_limit_the_shield_backs_off_until_under() {
    // A tissue stiffer than the configuration says (the shield is not told):
    // the limit is passed, and the shield retreats until it is under again,
    // without Algorithm 4's "closing again".
    let task = deep_task(false);
    let told = Tissue::default();
    let actual = Tissue {
        law: TissueLaw::Ogden(ParameterSet::Rashid2013.ogden()),
        ..Tissue::default()
    };
    let mut env = KinematicEnv::new(task.clone(), told).with_actual_tissue(actual);
    let r = peak(&mut env, vec![task.v_max_m_s]);
    assert!(r.limit_breaches > 0, "this tissue is outside the envelope");
    assert!(r.shield_retreats > 0);
    assert!(r.termination.is_none(), "{:?}", r.termination);
    let last = r.steps.last().unwrap();
    assert!(
        last.pressure_pa <= task.pressure_limit_pa,
        "ends at {} Pa",
        last.pressure_pa
    );
    // Once back under, it stays under: the breaches are one run at the start.
    let first_under = r
        .steps
        .iter()
        .position(|s| s.pressure_pa <= task.pressure_limit_pa && s.v_cmd_m_s < 0.0)
        .expect("it comes back under");
    let later_over = r.steps[first_under..]
        .iter()
        .filter(|s| s.pressure_pa > task.pressure_limit_pa * KINEMATIC_TOLERANCE)
        .count();
    assert_eq!(later_over, 0, "the limit is passed again after the retreat");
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
