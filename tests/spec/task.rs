//! The task: presets, the seed's reward and terminal conditions to the
//! letter, and the variational reward's shaping.

use neuroretract::config::Config;
use neuroretract::control::{rollout, ConstantSpeed, Controller, Eq1};
use neuroretract::env::{Env, KinematicEnv, Obs};
use neuroretract::task::{PaperReward, Preset, RewardMode, Target, Task, Termination};
use neuroretract::tissue::Tissue;

#[test]
fn presets_have_the_documented_defaults() {
    let v = Task::preset(Preset::Variational);
    assert_eq!(v.target, Target::Fixed { x_d_m: 0.010 });
    assert_eq!(v.overshoot_tolerance_m, 0.001);
    assert_eq!(v.ts_s, 0.02);
    assert_eq!(v.horizon_steps, 200);
    assert_eq!(v.v_max_m_s, 0.05);
    assert_eq!(
        (v.weights.lambda_f, v.weights.lambda_err, v.weights.lambda_v),
        (1.0, 1e-4, 1e-3)
    );
    assert_eq!(v.success_tolerance_m, 1e-4);
    assert!(matches!(v.reward, RewardMode::Variational(_)));
    let t = Tissue::default();
    assert_eq!((t.l0_m, t.area_m2), (0.020, 8e-4));

    let g = Task::preset(Preset::Goal);
    assert_eq!(
        g.target,
        Target::Uniform {
            min_m: 0.005,
            max_m: 0.015
        }
    );
    assert!(g.target_in_observation);

    let p = Task::preset(Preset::Paper);
    let RewardMode::Paper(r) = p.reward else {
        panic!("paper preset uses Eq. 6")
    };
    assert_eq!((r.l1, r.l2, r.l3, r.penalty), (0.9, 0.2, 0.2, -15.0));
    // Algorithm 1's x_desired = 0.1 and dx = 0.01 in the seed's unit.
    assert!((p.target.nominal_m() / r.length_unit_m - 0.1).abs() < 1e-12);
    assert!((p.overshoot_tolerance_m / r.length_unit_m - 0.01).abs() < 1e-12);
    assert_eq!((p.ts_s, p.horizon_steps), (0.02, 200));
    for preset in [Preset::Paper, Preset::Variational, Preset::Goal] {
        Config::preset(preset).validate().unwrap();
    }
}

#[test]
fn paper_reward_is_eq6_on_hand_computed_steps() {
    let r = PaperReward::default();
    // In seed units (decimetres): x = 0.04 -> e = 0.06; v = 0.5; F = 0.3 N.
    let e: f64 = 0.06;
    let v = 0.5;
    let f = 0.3;
    let hand = -((0.9 * e * e * f * f + 0.9 * 0.2 * e * e) / (v + 1e-4) + 0.2 * v);
    let got = r.value(e * 0.1, f, v * 0.1, false);
    assert!((got - hand).abs() < 1e-15, "{got} vs {hand}");
    assert!((got - (-0.101_878_8)).abs() < 1e-6);
    // Stopped short of the target: the 1e-4 guard decides the size.
    let hand_stop = -(0.9 * 0.01f64.powi(2) * (0.2f64.powi(2) + 0.2) / 1e-4);
    assert!((r.value(0.001, 0.2, 0.0, false) - hand_stop).abs() < 1e-12);
    // Termination adds the penalty.
    assert!((r.value(e * 0.1, f, v * 0.1, true) - (hand - 15.0)).abs() < 1e-12);
}

#[test]
fn paper_env_applies_eq6_to_the_post_step_state() {
    let config = Config::preset(Preset::Paper);
    let tissue = config.tissue.build().unwrap();
    let mut env = KinematicEnv::new(config.task.clone(), tissue.clone());
    let _ = env.reset(0);
    let step = env.step(0.025); // 25 mm/s for 20 ms: x' = 0.5 mm
    let x1 = 0.025 * 0.02;
    assert!((step.info.x_m - x1).abs() < 1e-15);
    let f1 = tissue.elastic_force_n(x1);
    assert!((step.info.force_n - f1).abs() < 1e-12);
    let hand = PaperReward::default().value(0.010 - x1, f1, 0.025, false);
    assert!((step.reward - hand).abs() < 1e-12);
    assert!(!step.terminated && !step.truncated);
}

#[test]
fn terminal_conditions_fire_exactly_as_algorithm_4() {
    let t = Task::preset(Preset::Paper);
    let (xd, dx) = (0.010, 0.001);
    assert_eq!(
        t.terminal(xd, 0.0105, xd + dx),
        None,
        "x = x_d + dx is allowed"
    );
    assert_eq!(
        t.terminal(xd, 0.0105, xd + dx + 1e-12),
        Some(Termination::Overshoot)
    );
    assert_eq!(t.terminal(xd, 0.0, -1e-12), Some(Termination::Negative));
    assert_eq!(
        t.terminal(xd, 0.005, 0.005),
        None,
        "standing still is not closing"
    );
    assert_eq!(
        t.terminal(xd, 0.005, 0.005 - 1e-12),
        Some(Termination::Closing)
    );
    // Overshoot is checked first, as in Algorithm 4.
    assert_eq!(t.terminal(xd, 0.02, 0.0125), Some(Termination::Overshoot));
    // In the environment: overshoot terminates with the penalty.
    let config = Config::preset(Preset::Paper);
    let mut env = KinematicEnv::new(config.task.clone(), config.tissue.build().unwrap());
    let _ = env.reset(0);
    let mut last = None;
    for _ in 0..12 {
        let s = env.step(0.05);
        if s.done() {
            last = Some(s);
            break;
        }
    }
    let s = last.expect("12 steps at 50 mm/s pass 11 mm");
    assert!(s.terminated && !s.truncated);
    assert_eq!(s.info.termination, Some(Termination::Overshoot));
    assert!(s.reward < -15.0);
}

#[test]
fn episodes_truncate_at_the_horizon_and_nan_actions_stop_the_blade() {
    let config = Config::preset(Preset::Variational);
    let mut env = KinematicEnv::new(config.task.clone(), config.tissue.build().unwrap());
    let _ = env.reset(0);
    let s = env.step(f64::NAN);
    assert_eq!(s.info.v_cmd_m_s, 0.0);
    assert!(s.info.fault.is_some() && s.reward.is_finite() && s.obs.x_m == 0.0);
    let s = env.step(-1.0);
    assert_eq!(s.info.v_cmd_m_s, 0.0);
    let s = env.step(1e9);
    assert_eq!(s.info.v_cmd_m_s, 0.05);
    let mut n = 3;
    loop {
        let s = env.step(0.0);
        n += 1;
        if s.done() {
            assert!(s.truncated && !s.terminated);
            break;
        }
    }
    assert_eq!(n, 200);
}

/// `v = scale * Eq.1 + offset`, a family around the optimum.
struct Perturbed {
    eq1: Eq1,
    scale: f64,
    offset_m_s: f64,
}

impl Controller for Perturbed {
    fn act(&mut self, obs: &Obs) -> f64 {
        let remaining = (obs.x_d_m - obs.x_m).max(0.0) / 0.02;
        (self.scale * self.eq1.act(obs) + self.offset_m_s).min(remaining)
    }
}

fn discounted(rewards: impl Iterator<Item = f64>, gamma: f64) -> f64 {
    rewards
        .fold((0.0, 1.0), |(sum, w), r| (sum + w * r, w * gamma))
        .0
}

#[test]
fn shaping_leaves_eq1_the_best_of_a_perturbed_family() {
    let config = Config::preset(Preset::Variational);
    let task = config.task.clone();
    let mut env = KinematicEnv::new(task.clone(), config.tissue.build().unwrap());
    let eq1 = rollout(&mut env, &mut Eq1::new(task.weights), 0);
    assert!(eq1.success);
    let score = |r: &neuroretract::control::Rollout, gamma: f64| {
        discounted(r.steps.iter().map(|s| s.reward), gamma)
    };
    let mut family: Vec<(String, neuroretract::control::Rollout)> = Vec::new();
    for scale in [0.0, 0.5, 0.8, 0.9, 0.95, 1.05, 1.1, 1.25, 2.0] {
        for offset in [0.0, 0.002, -0.002] {
            let mut c = Perturbed {
                eq1: Eq1::new(task.weights),
                scale,
                offset_m_s: offset,
            };
            family.push((
                format!("{scale} x Eq.1 + {offset} m/s"),
                rollout(&mut env, &mut c, 0),
            ));
        }
    }
    for speed in [0.005, 0.02, 0.05] {
        let mut c = ConstantSpeed {
            speed_m_s: speed,
            ts_s: task.ts_s,
        };
        family.push((
            format!("constant {speed} m/s"),
            rollout(&mut env, &mut c, 0),
        ));
    }
    // Undiscounted (the objective J measures): Eq. 1 beats every perturbation.
    let best = score(&eq1, 1.0);
    for (name, r) in &family {
        if r.steps == eq1.steps {
            continue; // scale 1, offset 0 is Eq. 1 itself
        }
        let s = score(r, 1.0);
        assert!(s < best, "{name} scores {s} >= Eq. 1's {best}");
    }
    // Discounted as the learner sees it, at the tuned gamma and the seed's:
    // with K = 0 the shaped reward is Eq. 1's advantage, so whatever member
    // wins is Eq. 1 or costs at most 0.5% more (discretisation)...
    let with_eq1 = ("Eq. 1".to_string(), eq1.clone());
    for gamma in [0.98, 0.99] {
        let (winner, w) = family
            .iter()
            .chain(std::iter::once(&with_eq1))
            .max_by(|a, b| score(&a.1, gamma).total_cmp(&score(&b.1, gamma)))
            .unwrap();
        assert!(
            w.success && w.j <= 1.005 * eq1.j,
            "gamma {gamma} prefers {winner}: J ratio {}",
            w.j / eq1.j
        );
        // ...and standing still is worse than Eq. 1 under discounting too.
        let still = &family[0].1;
        assert!(
            score(still, gamma) < score(&eq1, gamma),
            "gamma {gamma}: standing still {} vs Eq. 1 {}",
            score(still, gamma),
            score(&eq1, gamma)
        );
    }
    // The undiscounted return telescopes to 1 + K - J/J* - (1 + K) V(x_T)/J*.
    let RewardMode::Variational(vr) = task.reward else {
        unreachable!()
    };
    let k = vr.end_weight;
    let j_star = env.core().j_star();
    let v_end = env.core().cost_to_go().value(eq1.x_end_m, eq1.x_d_m);
    let telescoped = 1.0 + k - eq1.j / j_star - (1.0 + k) * v_end / j_star;
    assert!((eq1.episode_return - telescoped).abs() < 1e-9);
}

#[test]
fn invalid_tasks_are_rejected_with_the_field_named() {
    let bad = |f: &dyn Fn(&mut Task)| {
        let mut t = Task::default();
        f(&mut t);
        t.validate().unwrap_err().to_string()
    };
    assert!(bad(&|t| t.ts_s = -0.02).contains("task.ts_s"));
    assert!(bad(&|t| t.ts_s = f64::NAN).contains("task.ts_s"));
    assert!(bad(&|t| t.target = Target::Fixed { x_d_m: 0.025 }).contains("deformation limit"));
    assert!(bad(&|t| t.horizon_steps = 0).contains("task.horizon_steps"));
    assert!(bad(&|t| t.target = Target::Uniform {
        min_m: 0.01,
        max_m: 0.005
    })
    .contains("task.target"));
}

#[test]
fn under_eq6_full_speed_then_stop_wins_and_the_seed_threshold_is_out_of_reach() {
    // Sum_t l2 v_t = l2 x_T / Ts whatever the speed profile, so every policy
    // that reaches x_d = 0.1 (seed units) scores at most -0.2 * 0.1 / 0.02 = -1:
    // the seed's save threshold of -0.3605 cannot be met by one that finishes.
    let config = Config::preset(Preset::Paper);
    let task = config.task.clone();
    let mut env = KinematicEnv::new(task.clone(), config.tissue.build().unwrap());
    let bang = rollout(
        &mut env,
        &mut ConstantSpeed {
            speed_m_s: task.v_max_m_s,
            ts_s: task.ts_s,
        },
        0,
    );
    let eq1 = rollout(&mut env, &mut Eq1::for_task(&task), 0);
    let slow = rollout(
        &mut env,
        &mut ConstantSpeed {
            speed_m_s: 0.01,
            ts_s: task.ts_s,
        },
        0,
    );
    for r in [&bang, &eq1, &slow] {
        assert!(r.success);
        assert!(r.episode_return <= -1.0 + 1e-9, "{}", r.episode_return);
    }
    // Dividing by v rewards speed: full speed then stop beats the optimal law.
    assert!(bang.episode_return > slow.episode_return);
    assert!(bang.episode_return > eq1.episode_return + 0.3);
    assert!(bang.episode_return > -1.02);
}

#[test]
fn negative_position_uses_the_sensing_resolution() {
    let exact = Task::preset(Preset::Variational);
    assert_eq!(
        exact.terminal(0.01, 0.0, -1e-9),
        Some(Termination::Negative)
    );
    let sensed = Task {
        position_resolution_m: 1e-6,
        ..exact
    };
    assert_eq!(sensed.terminal(0.01, -0.5e-6, -0.5e-6), None);
    assert_eq!(
        sensed.terminal(0.01, -2e-6, -2e-6),
        Some(Termination::Negative)
    );
    // The arm reads its own resolution into the task.
    let env = neuroretract::env::ArmEnv::default_arm(
        Task::preset(Preset::Variational),
        neuroretract::tissue::Tissue::default(),
    )
    .unwrap();
    assert_eq!(
        env.task().position_resolution_m,
        neuroretract::arm::ArmParams::default().position_resolution_m
    );
}

/// The names and codes the Python package reports come from the library's
/// tables, which must match the enums' own serialisation.
#[test]
fn outcome_names_are_the_serialised_names() {
    use neuroretract::env::Fault;
    use neuroretract::safety::Intervention;
    use neuroretract::task::Termination;
    for (k, t) in Termination::ALL.iter().enumerate() {
        assert_eq!(serde_json::to_value(t).unwrap(), t.name());
        assert_eq!(Termination::code(Some(*t)) as usize, k + 1);
    }
    assert_eq!(Termination::code(None), 0);
    for (k, i) in Intervention::ALL.iter().enumerate() {
        assert_eq!(serde_json::to_value(i).unwrap(), i.name());
        assert_eq!(Intervention::code(Some(*i)) as usize, k + 1);
    }
    assert_eq!(Intervention::code(None), 0);
    let faults = [
        Fault::NanAction,
        Fault::PhysicsBlowUp("v".into()),
        Fault::Collision("c".into()),
        Fault::JointLimit("j".into()),
    ];
    for (k, f) in faults.iter().enumerate() {
        let v = serde_json::to_value(f).unwrap();
        let serialised = match &v {
            serde_json::Value::String(s) => s.clone(),
            serde_json::Value::Object(m) => m.keys().next().unwrap().clone(),
            other => panic!("unexpected {other}"),
        };
        assert_eq!(serialised, f.kind());
        assert_eq!(Fault::KINDS[k], f.kind());
        assert_eq!(Fault::code(Some(f)) as usize, k + 1);
    }
    assert_eq!(Fault::code(None), 0);
    assert_eq!(faults[2].describe(), "collision: c");
}
