//! Kinematic environment throughput (seed Eq. 2): env steps per second with
//! the Eq. 1 law in the loop, and the DP optimum's solve time.
//!
//! Run: `cargo bench --bench kinematic_env`. Goal: >= 1e6 steps/s.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use neuroretract::config::Config;
use neuroretract::control::{optimum, Controller, DpGrid, Eq1};
use neuroretract::env::{Env, KinematicEnv};
use neuroretract::task::Preset;

fn kinematic(c: &mut Criterion) {
    let config = Config::preset(Preset::Variational);
    let tissue = config.tissue.build().unwrap();
    let mut env = KinematicEnv::new(config.task.clone(), tissue.clone());
    let mut law = Eq1::new(config.task.weights);
    let mut group = c.benchmark_group("kinematic_env");
    group.throughput(Throughput::Elements(200));
    group.bench_function("episode_200_steps_eq1", |b| {
        b.iter(|| {
            let mut obs = env.reset(0);
            let mut ret = 0.0;
            loop {
                let s = env.step(law.act(&obs));
                ret += s.reward;
                obs = s.obs;
                if s.done() {
                    break;
                }
            }
            std::hint::black_box(ret)
        })
    });
    group.finish();
    let mut dp = c.benchmark_group("dp_optimum");
    dp.sample_size(10);
    dp.bench_function("variational_2000_cells", |b| {
        b.iter(|| optimum(&config.task, &tissue, 0.010, DpGrid::default()).j_opt)
    });
    dp.finish();
}

criterion_group!(benches, kinematic);
criterion_main!(benches);
