//! What recording costs: kinematic Eq. 1 episodes per second with and
//! without recording every episode to an `.rrd` file (the file's writer
//! flushed and closed inside the timed region), and the cost of one
//! recorded episode in microseconds.
//!
//! ```sh
//! cargo run --release -p experiments -- record_overhead --episodes 2000
//! ```
//!
//! A kinematic episode is microseconds of arithmetic, so recording every
//! one of them is far more than 10% of it; the figure that matters for
//! training is the per-episode cost against a training episode's (network
//! updates every step, or the arm co-simulation), printed last.

use std::time::Instant;

use clap::Parser;
use neuroretract::config::Config;
use neuroretract::control::{rollout, Eq1};
use neuroretract::env::KinematicEnv;
use neuroretract::record::{RecordOptions, Recorder, Scene, Sink};
use neuroretract::task::Preset;

/// Options.
#[derive(Debug, Parser)]
struct Args {
    /// Episodes per measurement.
    #[arg(long, default_value_t = 2000)]
    episodes: u64,
    /// Record one episode in this many (1: every episode).
    #[arg(long, default_value_t = 1)]
    every: u64,
    /// Per-episode cost of a training episode to compare against, ms.
    #[arg(long, default_value_t = 20.0)]
    training_episode_ms: f64,
}

pub fn main() -> anyhow::Result<()> {
    let args = Args::parse_from(crate::args());
    run(&args)
}

fn run(args: &Args) -> anyhow::Result<()> {
    let config = Config::preset(Preset::Variational);
    let mut env = KinematicEnv::new(config.task.clone(), config.tissue.build()?);
    let mut eq1 = Eq1::for_task(&config.task);
    let n = args.episodes.max(1);
    let every = args.every.max(1);

    // Warm up, then the bare rollouts.
    for seed in 0..n.min(100) {
        std::hint::black_box(rollout(&mut env, &mut eq1, seed));
    }
    let start = Instant::now();
    for seed in 0..n {
        std::hint::black_box(rollout(&mut env, &mut eq1, seed));
    }
    let bare_s = start.elapsed().as_secs_f64();

    let dir = tempfile::tempdir()?;
    let path = dir.path().join("overhead.rrd");
    let start = Instant::now();
    let mut recorder = Recorder::open(
        Sink::File(path.clone()),
        Scene::kinematic(),
        RecordOptions::for_task(&config.task),
    )?;
    let mut recorded = 0_u64;
    let mut in_record_s = 0.0;
    for seed in 0..n {
        let r = rollout(&mut env, &mut eq1, seed);
        if seed % every == 0 {
            let t = Instant::now();
            recorder.record_episode(seed, &r, None)?;
            in_record_s += t.elapsed().as_secs_f64();
            recorded += 1;
        }
    }
    let t = Instant::now();
    recorder.finish()?;
    let finish_s = t.elapsed().as_secs_f64();
    let recorded_s = start.elapsed().as_secs_f64();
    let bytes = std::fs::metadata(&path)?.len();

    let per_episode_us = (recorded_s - bare_s) / recorded.max(1) as f64 * 1e6;
    let steps = config.task.horizon_steps;
    println!("episodes                      {n} ({steps} steps each), recorded {recorded}");
    println!(
        "without recording             {:>10.0} episodes/s",
        n as f64 / bare_s
    );
    println!(
        "recording to a file           {:>10.0} episodes/s",
        n as f64 / recorded_s
    );
    println!("cost per recorded episode     {per_episode_us:>10.1} us");
    println!(
        "  of which in record_episode  {:>10.1} us (the caller's thread)",
        in_record_s / recorded.max(1) as f64 * 1e6
    );
    println!("  finish (flush, close)       {:>10.1} ms", finish_s * 1e3);
    println!(
        "file                          {:>10.1} kB per recorded episode",
        bytes as f64 / 1e3 / recorded.max(1) as f64
    );
    println!(
        "overhead on a {:.1} ms training episode: {:.2}% (recording every {every})",
        args.training_episode_ms,
        per_episode_us / (args.training_episode_ms * 1e3 * every as f64) * 100.0
    );
    Ok(())
}
