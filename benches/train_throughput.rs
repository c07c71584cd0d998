//! Training throughput, one thread: environment steps per second of the
//! training loop on the kinematic environment with one batch-64 gradient
//! update per step (the seed's networks, and the tuned ones), printed; and
//! the cost of one DDPG gradient step alone (criterion).
//!
//! Run: `cargo bench --bench train_throughput`.

use criterion::{criterion_group, criterion_main, Criterion};
use neuroretract::agent::{Batch, Ddpg, DdpgConfig, ReplayBuffer};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn filled_replay(rng: &mut ChaCha8Rng) -> ReplayBuffer {
    let mut replay = ReplayBuffer::new(10_000, 2);
    for _ in 0..10_000 {
        let o = [rng.random_range(0.0..1.0), rng.random_range(0.0..1.0)];
        replay.push(
            &o,
            &[rng.random_range(0.0..1.0)],
            -rng.random_range(0.0..1.0),
            &o,
            false,
        );
    }
    replay
}

/// Env steps per second of `train` for `steps` steps after a 1000-step warm-up.
fn loop_throughput(label: &str, agent: DdpgConfig, steps: u64) {
    use neuroretract::config::Config;
    use neuroretract::env::KinematicEnv;
    use neuroretract::task::Preset;
    use neuroretract::train::{train, Quiet, TrainConfig};
    let c = Config::preset(Preset::Variational);
    let mut env = KinematicEnv::new(c.task.clone(), c.tissue.build().expect("tissue"));
    let cfg = TrainConfig {
        max_episodes: usize::MAX,
        max_env_steps: Some(steps),
        warmup_steps: 1000,
        eval_every_episodes: 0,
        stop_eval_j_ratio: None,
        checkpoint_every_episodes: 0,
        agent,
        ..TrainConfig::preset(Preset::Variational)
    };
    let out = train(&mut env, &cfg, 0, None, &mut Quiet);
    let s = &out.summary;
    println!(
        "{label}: {} env steps, {} gradient steps in {:.3} s: {:.0} env steps/s (one batch-64 update per step)",
        s.env_steps, s.gradient_steps, s.wall_s, s.env_steps_per_s
    );
}

fn update(c: &mut Criterion) {
    loop_throughput("paper networks", DdpgConfig::default(), 100_000);
    loop_throughput(
        "tuned networks (variational)",
        neuroretract::train::TrainConfig::preset(neuroretract::task::Preset::Variational).agent,
        100_000,
    );
    for (name, cfg) in [
        ("ddpg", DdpgConfig::default()),
        ("td3", DdpgConfig::default().td3()),
    ] {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let replay = filled_replay(&mut rng);
        let mut agent = Ddpg::new(2, cfg, &mut rng);
        let mut batch = Batch::new(64, 2);
        c.bench_function(&format!("{name}_update_batch64_paper_nets"), |b| {
            b.iter(|| {
                replay.sample_into(&mut rng, &mut batch);
                agent.update(&batch, &mut rng)
            })
        });
    }
}

criterion_group!(benches, update);
criterion_main!(benches);
