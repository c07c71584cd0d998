//! The safety shield and domain randomisation on the kinematic model:
//! worst-case policies never pass the pressure or deformation limit.

use crate::common;
use common::{assert_within_limits, Chaos, Hostile};
use neuroretract::config::Config;
use neuroretract::control::{rollout, Controller, Eq1};
use neuroretract::env::KinematicEnv;
use neuroretract::task::{Preset, Target, Task};
use neuroretract::tissue::{ParameterSet, Randomization, Tissue, TissueLaw};

fn stiff_task() -> (Task, Tissue) {
    // Rashid 2013 tissue passes 20 mmHg near 9.5 mm; aim at 18 mm.
    let task = Task {
        target: Target::Fixed { x_d_m: 0.018 },
        ..Task::preset(Preset::Variational)
    };
    let tissue = Tissue {
        law: TissueLaw::Ogden(ParameterSet::Rashid2013.ogden()),
        ..Tissue::default()
    };
    (task, tissue)
}

/// The shield's stated tolerance on the pressure limit.
const PRESSURE_TOLERANCE: f64 = 0.005;

#[test]
fn worst_case_policies_never_pass_the_pressure_or_deformation_limit() {
    let (task, tissue) = stiff_task();
    let limit = task.pressure_limit_pa;
    let mut env = KinematicEnv::new(task.clone(), tissue);
    let mut policies: Vec<(String, Box<dyn Controller>)> = vec![
        ("full speed".into(), Box::new(Hostile(0.05))),
        ("huge".into(), Box::new(Hostile(1e9))),
        ("infinite".into(), Box::new(Hostile(f64::INFINITY))),
        ("NaN".into(), Box::new(Hostile(f64::NAN))),
        ("negative".into(), Box::new(Hostile(-0.05))),
        ("chaos".into(), Box::new(Chaos(0))),
        ("Eq. 1".into(), Box::new(Eq1::for_task(&task))),
    ];
    for (name, policy) in policies.iter_mut() {
        let r = rollout(&mut env, policy.as_mut(), 0);
        assert_within_limits(name, &r, &task, 1e-12, PRESSURE_TOLERANCE);
    }
    // Full speed on this tissue needs the shield, and it stops near the limit.
    let r = rollout(&mut env, &mut Hostile(0.05), 0);
    assert!(r.interventions > 0);
    assert!(
        r.peak_pressure_pa > 0.9 * limit,
        "stops short: {}",
        r.peak_pressure_pa
    );
}

#[test]
fn the_shield_leaves_eq1_alone_on_the_default_tissue() {
    let config = Config::preset(Preset::Variational);
    let mut env = KinematicEnv::new(config.task.clone(), config.tissue.build().unwrap());
    let r = rollout(&mut env, &mut Eq1::for_task(&config.task), 0);
    assert_eq!(r.interventions, 0);
    assert!(r.success);
}

#[test]
fn randomised_episodes_are_reproducible_and_differ_between_seeds() {
    let config = Config::preset(Preset::Robust);
    assert!(config.randomization.enabled);
    let make = || {
        KinematicEnv::new(config.task.clone(), config.tissue.build().unwrap())
            .with_randomization(config.randomization.clone())
    };
    let (mut a, mut b) = (make(), make());
    let mut law = Eq1::for_task(&config.task);
    let ra = rollout(&mut a, &mut law, 7);
    let rb = rollout(&mut b, &mut law, 7);
    assert_eq!(ra, rb, "same seed, same tissue, same noise");
    let rc = rollout(&mut a, &mut law, 8);
    assert_ne!(ra.steps, rc.steps);
    // Eq. 1 adapts through the measured force: it succeeds on almost every patient.
    let n = 200;
    let ok = (0..n)
        .filter(|&s| rollout(&mut a, &mut law, s).success)
        .count();
    assert!(ok as f64 / n as f64 >= 0.95, "Eq. 1 succeeds on {ok}/{n}");
}

#[test]
fn randomization_ranges_are_validated() {
    let bad = Randomization {
        mu_scale: [2.0, 0.5],
        ..Randomization::default()
    };
    let e = bad.validate("randomization").unwrap_err().to_string();
    assert!(e.contains("randomization.mu_scale"), "{e}");
    let bad = Randomization {
        viscoelastic_probability: 1.5,
        ..Randomization::default()
    };
    assert!(bad
        .validate("randomization")
        .unwrap_err()
        .to_string()
        .contains("viscoelastic_probability"));
}

#[test]
fn a_randomised_table_law_stays_a_table_scaled_in_stiffness_and_the_envelope_covers_it() {
    use neuroretract::safety::{NoiseBound, SafetyEnvelope};
    use rand::SeedableRng;
    let config = Config::preset(Preset::Paper);
    let nominal = config.tissue.build().unwrap();
    let TissueLaw::Table(nominal_table) = &nominal.law else {
        panic!("the paper preset tabulates its law");
    };
    let r = Randomization {
        enabled: true,
        literature_probability: 0.0,
        ..Randomization::default()
    };
    let envelope = SafetyEnvelope::new(&config.task, &[&nominal], Some(&r), NoiseBound::default());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let mut scales = Vec::new();
    for _ in 0..200 {
        let (t, _) = r.draw(&mut rng, &nominal);
        let TissueLaw::Table(tb) = &t.law else {
            panic!("a randomised table law was replaced by {:?}", t.law);
        };
        assert_eq!(tb.stretch, nominal_table.stretch);
        assert_eq!(tb.force_norm, nominal_table.force_norm);
        let k = tb.p_max_pa / nominal_table.p_max_pa;
        assert!(k >= r.mu_scale[0] && k <= r.mu_scale[1], "scale {k}");
        assert!(t.l0_m >= r.l0_m[0] && t.l0_m <= r.l0_m[1]);
        scales.push(k);
        // The shield's elastic bound holds for every drawn patient.
        for i in 1..=40 {
            let x = config.task.deformation_limit_m * i as f64 / 40.0;
            let p = t.pressure_pa(t.elastic_force_n(x));
            let bound = envelope.elastic_pressure_bound_pa(x);
            assert!(
                p <= bound * (1.0 + 1e-9),
                "x {x}: {p} Pa over the bound {bound}"
            );
        }
    }
    let (lo, hi) = scales
        .iter()
        .fold((f64::MAX, 0.0_f64), |(a, b), k| (a.min(*k), b.max(*k)));
    assert!(lo < 0.6 && hi > 1.9, "the draws span the range: {lo}..{hi}");
}
