//! Training throughput, one thread: the cost of one DDPG gradient step
//! (batch 64, the seed's networks) alone.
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
        replay.push(&o, rng.random_range(0.0..1.0), -rng.random_range(0.0..1.0), &o, false);
    }
    replay
}

fn update(c: &mut Criterion) {
    for (name, cfg) in [("ddpg", DdpgConfig::default()), ("td3", DdpgConfig::default().td3())] {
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
