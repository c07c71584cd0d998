//! What an exact-resume checkpoint costs: the size of the training state
//! (`last.safetensors`) and the time to write and read it, for each preset's
//! settings with its replay buffer full (the largest the file gets).
//!
//! `cargo run --release -p experiments -- checkpoint_cost`

use std::time::Instant;

use neuroretract::config::Config;
use neuroretract::env::{Env, KinematicEnv};
use neuroretract::task::Preset;
use neuroretract::train::state_file as train_state;
use neuroretract::train::{TrainConfig, TrainState};
use rand::{Rng, SeedableRng};

pub fn main() -> anyhow::Result<()> {
    let dir = tempfile::tempdir()?;
    println!("preset       transitions  obs  size (MB)  write (ms)  read (ms)");
    for preset in [Preset::Paper, Preset::Variational, Preset::Clinical] {
        let c = Config::preset(preset);
        let env = KinematicEnv::new(c.task.clone(), c.tissue.build()?);
        let cfg = TrainConfig::preset(preset);
        let d = env.obs_dim();
        let mut state = TrainState::new(d, 1, &cfg, 0, None);
        // A full buffer of arbitrary transitions: the cost depends on the sizes only.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let obs: Vec<f64> = (0..d).map(|_| rng.random()).collect();
        for _ in 0..cfg.replay_capacity {
            state
                .replay
                .push(&obs, &[rng.random()], rng.random(), &obs, false);
        }
        state.best = Some(state.agent.clone());
        let path = dir.path().join("last.safetensors");
        let (mut write_ms, mut read_ms) = (f64::INFINITY, f64::INFINITY);
        for _ in 0..5 {
            let t = Instant::now();
            train_state::save(&state, None, "bench", &path)?;
            write_ms = write_ms.min(t.elapsed().as_secs_f64() * 1e3);
            let t = Instant::now();
            let back = train_state::load(&path, d, 1, &cfg)?;
            read_ms = read_ms.min(t.elapsed().as_secs_f64() * 1e3);
            assert_eq!(back.replay.len(), cfg.replay_capacity);
        }
        let mb = std::fs::metadata(&path)?.len() as f64 / 1e6;
        println!(
            "{:<12} {:>11}  {d:>3}  {mb:>9.2}  {write_ms:>10.1}  {read_ms:>9.1}",
            format!("{preset:?}").to_lowercase(),
            cfg.replay_capacity,
        );
    }
    println!("(best of 5; the write includes an fsync; one checkpoint every checkpoint_every_episodes = 25 episodes by default)");
    Ok(())
}
