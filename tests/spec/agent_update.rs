//! The DDPG/TD3 update on synthetic data: it learns a known optimum, it is
//! bit-for-bit deterministic by seed, and its parts (Adam, replay, noise,
//! soft update) do what they claim.

use neuroretract::agent::{
    soft_update, Adam, AdamConfig, Batch, Ddpg, DdpgConfig, Noise, NoiseConfig, NoiseKind,
    ReplayBuffer,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Best action of the synthetic one-step task.
fn optimum(obs: &[f64]) -> f64 {
    0.2 + 0.5 * obs[0] * obs[1]
}

/// Trains on a one-step task (`reward = -(a - a*(obs))^2`, always terminated)
/// and returns the agent and the mean absolute greedy-action error after.
fn train_bandit(cfg: DdpgConfig, seed: u64, steps: usize) -> (Ddpg, f64, f64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut agent = Ddpg::new(2, cfg, &mut rng);
    let mut replay = ReplayBuffer::new(5000, 2);
    let mut batch = Batch::new(agent.config.batch_size, 2);
    let probe: Vec<[f64; 2]> = (0..50)
        .map(|_| [rng.random_range(0.0..1.0), rng.random_range(0.0..1.0)])
        .collect();
    let err = |agent: &mut Ddpg| {
        probe
            .iter()
            .map(|o| (agent.act(o) - optimum(o)).abs())
            .sum::<f64>()
            / 50.0
    };
    let before = err(&mut agent);
    for _ in 0..steps {
        let obs = [rng.random_range(0.0..1.0), rng.random_range(0.0..1.0)];
        let a = (agent.act(&obs) + 0.2 * rng.random_range(-1.0..1.0)).clamp(0.0, 1.0);
        let r = -(a - optimum(&obs)).powi(2);
        replay.push(&obs, &[a], r, &obs, true);
        replay.sample_into(&mut rng, &mut batch);
        agent.update(&batch, &mut rng);
    }
    let after = err(&mut agent);
    (agent, before, after)
}

#[test]
fn ddpg_update_learns_the_optimum_of_a_one_step_task() {
    let cfg = DdpgConfig {
        gamma: 0.0,
        ..DdpgConfig::default()
    };
    let (_, before, after) = train_bandit(cfg, 7, 3000);
    assert!(
        after < 0.05 && after < 0.5 * before,
        "action error {before} -> {after}"
    );
}

#[test]
fn td3_update_runs_and_learns_the_optimum_of_a_one_step_task() {
    let cfg = DdpgConfig {
        gamma: 0.0,
        ..DdpgConfig::default()
    }
    .td3();
    let (agent, before, after) = train_bandit(cfg, 8, 3000);
    assert!(agent.critic2.is_some());
    assert!(
        after < 0.05 && after < 0.5 * before,
        "action error {before} -> {after}"
    );
}

#[test]
fn same_seed_gives_bit_identical_weights_and_another_seed_does_not() {
    let cfg = DdpgConfig::default().td3();
    let (a, ..) = train_bandit(cfg.clone(), 11, 300);
    let (b, ..) = train_bandit(cfg.clone(), 11, 300);
    let (c, ..) = train_bandit(cfg, 12, 300);
    assert_eq!(a.actor.params, b.actor.params);
    assert_eq!(a.critic.net.params, b.critic.net.params);
    assert_eq!(
        a.critic2.as_ref().unwrap().target.params,
        b.critic2.as_ref().unwrap().target.params
    );
    assert_ne!(a.actor.params, c.actor.params);
}

#[test]
fn bootstrap_is_masked_by_terminated_only() {
    // With a zero reward and gamma 1 the critic's target is Q'(s', pi'(s'))
    // for a non-terminal transition and exactly 0 for a terminal one.
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let cfg = DdpgConfig {
        gamma: 1.0,
        batch_size: 1,
        ..DdpgConfig::default()
    };
    let mut batch = Batch::new(1, 2);
    batch.obs.fill(0.5);
    batch.next_obs.fill(0.5);
    batch.act.fill(0.5);
    let loss_with = |mask: f64, rng: &mut ChaCha8Rng| {
        let mut agent = Ddpg::new(2, cfg.clone(), &mut ChaCha8Rng::seed_from_u64(5));
        let mut b = batch.clone();
        b.not_terminated.fill(mask);
        agent.update(&b, rng).critic_loss
    };
    let terminal = loss_with(0.0, &mut rng);
    let bootstrapped = loss_with(1.0, &mut rng);
    // Terminal: loss = Q(s,a)^2; bootstrapped with s' = s and a' = pi'(s): differs.
    assert!(terminal > 0.0);
    assert_ne!(terminal, bootstrapped);
}

#[test]
fn adam_minimises_a_quadratic_with_l2_and_clipping() {
    let target = [3.0, -2.0, 0.5];
    for cfg in [
        AdamConfig {
            lr: 0.05,
            ..AdamConfig::default()
        },
        AdamConfig {
            lr: 0.05,
            grad_clip_norm: Some(0.1),
            ..AdamConfig::default()
        },
    ] {
        let mut p = vec![0.0; 3];
        let mut adam = Adam::new(3, cfg);
        for _ in 0..2000 {
            let mut g: Vec<f64> = p.iter().zip(&target).map(|(p, t)| 2.0 * (p - t)).collect();
            adam.step(&mut p, &mut g);
        }
        for (p, t) in p.iter().zip(&target) {
            assert!((p - t).abs() < 1e-3, "{p} vs {t}");
        }
    }
    // L2 pulls the minimum of (p - 3)^2 + (l2 / 2) p^2 to 3 * 2 / (2 + l2).
    let mut p = vec![0.0];
    let mut adam = Adam::new(
        1,
        AdamConfig {
            lr: 0.05,
            l2: 2.0,
            ..AdamConfig::default()
        },
    );
    for _ in 0..4000 {
        let mut g = vec![2.0 * (p[0] - 3.0)];
        adam.step(&mut p, &mut g);
    }
    assert!((p[0] - 1.5).abs() < 1e-3, "{}", p[0]);
}

#[test]
fn replay_ring_overwrites_the_oldest_and_samples_only_stored() {
    let mut replay = ReplayBuffer::new(4, 1);
    for i in 0..6 {
        replay.push(&[i as f64], &[0.0], i as f64, &[0.0], i % 2 == 0);
    }
    assert_eq!(replay.len(), 4);
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut batch = Batch::new(256, 1);
    replay.sample_into(&mut rng, &mut batch);
    let mut seen = [false; 6];
    for r in 0..256 {
        let i = batch.reward[r] as usize;
        seen[i] = true;
        assert_eq!(batch.obs[(r, 0)], i as f64);
        assert_eq!(
            batch.not_terminated[r],
            if i.is_multiple_of(2) { 0.0 } else { 1.0 }
        );
    }
    assert_eq!(seen, [false, false, true, true, true, true]);
}

#[test]
fn ou_noise_reverts_to_its_mean_and_sigma_decays_to_its_floor() {
    let cfg = NoiseConfig {
        kind: NoiseKind::OrnsteinUhlenbeck,
        sigma: 0.3,
        theta: 0.15,
        mean: 0.2,
        sigma_decay_per_step: 1e-3,
        sigma_min: 0.05,
    };
    let mut noise = Noise::new(cfg);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let ts = 0.02;
    let n = 200_000;
    let mean = (0..n).map(|_| noise.sample(&mut rng, ts)).sum::<f64>() / n as f64;
    assert!((mean - 0.2).abs() < 0.05, "long-run mean {mean}");
    assert_eq!(noise.sigma(), 0.05);
    let mut g = Noise::new(NoiseConfig {
        kind: NoiseKind::None,
        ..NoiseConfig::default()
    });
    assert_eq!(g.sample(&mut rng, ts), 0.0);
}

#[test]
fn soft_update_moves_target_by_tau() {
    let mut t = vec![0.0, 1.0];
    soft_update(&mut t, &[1.0, 1.0], 0.25);
    assert_eq!(t, vec![0.25, 1.0]);
}

#[test]
fn td3_target_smoothing_uses_the_published_scale_of_a_minus_one_to_one_action() {
    use neuroretract::agent::smoothed_target_action;
    let cfg = DdpgConfig::default().td3();
    assert_eq!((cfg.target_noise, cfg.target_noise_clip), (0.2, 0.5));
    // On [-1, 1], z = 1 moves the action by 0.2 (a tenth of the range);
    // on [0, 1] the same tenth is 0.1.
    assert!((smoothed_target_action(&cfg, 0.5, 1.0) - 0.6).abs() < 1e-12);
    assert!((smoothed_target_action(&cfg, 0.5, -1.0) - 0.4).abs() < 1e-12);
    // The clip 0.5 is a quarter of [-1, 1]: 0.25 here.
    assert!((smoothed_target_action(&cfg, 0.5, 100.0) - 0.75).abs() < 1e-12);
    assert!((smoothed_target_action(&cfg, 0.5, -100.0) - 0.25).abs() < 1e-12);
    // And the result stays an action.
    assert_eq!(smoothed_target_action(&cfg, 0.95, 100.0), 1.0);
    assert_eq!(smoothed_target_action(&cfg, 0.05, -100.0), 0.0);
}

#[test]
fn a_zeroed_output_layer_starts_at_the_middle_and_burn_in_holds_the_actor() {
    // `init_output_scale = 0`: the middle action for every observation (the
    // base controller, in residual learning). `critic_burn_in_steps = K`:
    // the first K updates leave the actor untouched and move the critic;
    // the next one moves the actor.
    use neuroretract::agent::{ActorArch, ActorOutput};
    let cfg = DdpgConfig {
        actor: ActorArch {
            hidden: vec![16, 16],
            output: ActorOutput::TanhScaled,
        },
        init_output_scale: 0.0,
        critic_burn_in_steps: 20,
        ..DdpgConfig::default()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut agent = Ddpg::new(3, cfg.clone(), &mut rng);
    for _ in 0..200 {
        let o: Vec<f64> = (0..3).map(|_| rng.random_range(-20.0..20.0)).collect();
        assert_eq!(agent.act(&o), 0.5, "{o:?}");
    }
    let mut replay = ReplayBuffer::new(500, 3);
    for _ in 0..500 {
        let o: Vec<f64> = (0..3).map(|_| rng.random_range(-1.0..1.0)).collect();
        let a = rng.random::<f64>();
        replay.push(&o, &[a], -(a - 0.8).powi(2), &o, true);
    }
    let mut batch = Batch::new(cfg.batch_size, 3);
    let actor0 = agent.actor.params.clone();
    let critic0 = agent.critic.net.params.clone();
    for _ in 0..20 {
        replay.sample_into(&mut rng, &mut batch);
        let stats = agent.update(&batch, &mut rng);
        assert!(stats.actor_loss.is_none());
    }
    assert_eq!(agent.actor.params, actor0, "the actor waited");
    assert_ne!(agent.critic.net.params, critic0, "the critic learned");
    replay.sample_into(&mut rng, &mut batch);
    assert!(agent.update(&batch, &mut rng).actor_loss.is_some());
    assert_ne!(agent.actor.params, actor0, "then the actor moved");
    // The default keeps the initialisation: not the middle everywhere.
    let mut plain = Ddpg::new(
        3,
        DdpgConfig {
            init_output_scale: 1.0,
            critic_burn_in_steps: 0,
            ..cfg
        },
        &mut ChaCha8Rng::seed_from_u64(5),
    );
    assert_ne!(plain.act(&[10.0, -10.0, 5.0]), 0.5);
}
