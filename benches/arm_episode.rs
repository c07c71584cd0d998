//! Speed of the arm co-simulation: one 4 s Eq. 1 episode on the `variational`
//! task at the default physics settings, and the cost of one physics substep.
//!
//! Run: `cargo bench --bench arm_episode`. Besides criterion's statistics it
//! prints the wall time per episode, the real-time factor and the cost per
//! physics step for the default and a few alternative settings.
//!
//! Measured on a 2-core machine (rapier 0.36.1, release, 2026-12-13):
//! default 20 substeps x 1 iteration 61.8 ms per episode (65x real time,
//! 15.4 us per physics step); 40 x 4 327 ms; 10 x 2 47 ms; 5 x 1 15.8 ms.
//! Eq. 1's `J` against the 40 x 4 reference: 10 substeps -1.02%, 20 -0.33%,
//! 40 +0.01% (solver iterations change it by under 0.02%).
//! The same host on 2026-12-18, about 25% slower: default 82 ms (49x);
//! 10 x 1 (`[arm] physics_step_s = 0.002`) 42-43 ms (94-95x); with the map's
//! peak cell from the ratio table every control step 79-82 ms at 1 ms and
//! 40-43 ms at 2 ms (93-100x over three runs); with the whole map solved
//! every control step 383-390 and 360-366 ms (10-11x).

use std::time::Instant;

use criterion::{criterion_group, criterion_main, Criterion};
use neuroretract::arm::{ArmModel, ArmParams};
use neuroretract::config::{ArmConfig, Config};
use neuroretract::control::map_watch::MapWatch;
use neuroretract::control::{rollout, Eq1};
use neuroretract::env::ArmEnv;
use neuroretract::pressure_map::MapConfig;
use neuroretract::task::Preset;

fn env(params: ArmParams) -> ArmEnv {
    let c = Config::preset(Preset::Variational);
    match ArmEnv::new(
        c.task.clone(),
        c.tissue.build().expect("tissue"),
        ArmModel::default_arm(),
        params,
    ) {
        Ok(e) => e,
        Err(e) => panic!("arm environment: {e}"),
    }
}

/// A full-horizon episode: Eq. 1 reaches the target in about 1.5 s and then
/// holds, so every one of the 200 control steps is simulated.
fn episode(e: &mut ArmEnv, task: &neuroretract::task::Task) -> usize {
    rollout(e, &mut Eq1::for_task(task), 0).steps.len()
}

fn report(label: &str, params: ArmParams) {
    let task = Config::preset(Preset::Variational).task;
    let mut e = env(params.clone());
    let _ = episode(&mut e, &task);
    let n = 10;
    let start = Instant::now();
    let mut steps = 0;
    for _ in 0..n {
        steps += episode(&mut e, &task);
    }
    let wall = start.elapsed().as_secs_f64() / f64::from(n);
    let sim_s = steps as f64 / f64::from(n) * task.ts_s;
    let physics_steps = steps as f64 / f64::from(n) * f64::from(params.substeps);
    println!(
        "{label}: {} substeps x {} iterations: {:.2} ms per episode ({:.2} s simulated, {:.0}x real time), {:.1} us per physics step",
        params.substeps,
        params.solver_iterations,
        wall * 1e3,
        sim_s,
        sim_s / wall,
        wall / physics_steps * 1e6
    );
}

/// The 4 s episode at `params` with the map at every control step.
fn report_with_map(params: ArmParams, whole_map: bool) {
    let c = Config::preset(Preset::Variational);
    let tissue = c.tissue.build().expect("tissue");
    let mut e = env(params.clone());
    let mut ctl = MapWatch::new(&c.task, tissue, MapConfig::default(), whole_map);
    let _ = rollout(&mut e, &mut ctl, 0);
    let n = 10;
    let start = Instant::now();
    let mut steps = 0;
    for _ in 0..n {
        steps += rollout(&mut e, &mut ctl, 0).steps.len();
    }
    let wall = start.elapsed().as_secs_f64() / f64::from(n);
    let sim_s = steps as f64 / f64::from(n) * c.task.ts_s;
    println!(
        "with the map ({}) every 20 ms: {} substeps x {} iterations: {:.2} ms per episode ({:.0}x real time; peak cell {:.1} mmHg)",
        if whole_map { "the whole map solved, warm-started" } else { "the ratio table" },
        params.substeps,
        params.solver_iterations,
        wall * 1e3,
        sim_s / wall,
        neuroretract::tissue::pa_to_mmhg(ctl.peak_pa)
    );
}

fn bench(c: &mut Criterion) {
    report("default", ArmParams::default());
    let two_ms = ArmConfig {
        physics_step_s: 0.002,
    }
    .params()
    .expect("2 ms");
    for params in [ArmParams::default(), two_ms.clone()] {
        report_with_map(params.clone(), false);
        report_with_map(params, true);
    }
    for (s, i) in [(40, 4), (20, 1), (10, 2), (10, 1), (5, 1)] {
        report(
            "alternative",
            ArmParams {
                substeps: s,
                solver_iterations: i,
                ..Default::default()
            },
        );
    }
    let task = Config::preset(Preset::Variational).task;
    let mut e = env(ArmParams::default());
    c.bench_function("arm_episode_4s_default", |b| {
        b.iter(|| episode(&mut e, &task))
    });
    let mut e = env(two_ms);
    c.bench_function("arm_episode_4s_2ms", |b| b.iter(|| episode(&mut e, &task)));
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench
}
criterion_main!(benches);
