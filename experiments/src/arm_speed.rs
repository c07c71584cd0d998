//! The arm episode's speed against MuJoCo's, alternated: each round times
//! the 4 s Eq. 1 episode of `benches/arm_episode.rs` at 1 ms and 2 ms
//! physics steps, without the contact map and with its ratio table every
//! control step (`control::map_watch::MapWatch`), then runs
//! `scripts/mujoco_arm_episode.py --json` (MuJoCo at 1 ms) for the same
//! number of episodes. Writes the typed report `bench/results/arm_speed.json`,
//! which `neuroretract bench pages` renders as `docs/results/arm_speed.md`.
//!
//! `cargo run --release -p experiments -- arm_speed [--rounds N]
//! [--episodes N] [--python PATH] [--out FILE] [--force]` (defaults 5
//! rounds, 10 episodes, `python3`; MuJoCo from the package index: `pip
//! install mujoco numpy`).

use std::path::Path;
use std::time::Instant;

use neuroretract::arm::{ArmModel, ArmParams};
use neuroretract::bench::results::speed::{ArmSpeed, OurSetting, SpeedRound};
use neuroretract::config::{ArmConfig, Config};
use neuroretract::control::map_watch::MapWatch;
use neuroretract::control::{rollout, Controller, Eq1};
use neuroretract::env::ArmEnv;
use neuroretract::pressure_map::MapConfig;
use neuroretract::task::Preset;

use crate::flag;

/// The median wall time of `n` episodes (after one untimed), ms.
fn time_episodes(params: &ArmParams, map: bool, n: usize) -> anyhow::Result<f64> {
    let c = Config::preset(Preset::Variational);
    let tissue = c.tissue.build()?;
    let mut env = ArmEnv::new(
        c.task.clone(),
        tissue.clone(),
        ArmModel::default_arm(),
        params.clone(),
    )?;
    let mut ctl: Box<dyn Controller> = if map {
        Box::new(MapWatch::new(&c.task, tissue, MapConfig::default(), false))
    } else {
        Box::new(Eq1::for_task(&c.task))
    };
    let steps = rollout(&mut env, ctl.as_mut(), 0).steps.len();
    anyhow::ensure!(
        steps == c.task.horizon_steps,
        "the episode ran {steps} of {} steps",
        c.task.horizon_steps
    );
    let mut walls: Vec<f64> = (0..n)
        .map(|_| {
            let t = Instant::now();
            let _ = rollout(&mut env, ctl.as_mut(), 0);
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    walls.sort_by(f64::total_cmp);
    Ok(walls[walls.len() / 2])
}

/// The MuJoCo script's JSON line.
fn mujoco(python: &str, episodes: usize) -> anyhow::Result<serde_json::Value> {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/mujoco_arm_episode.py");
    let out = std::process::Command::new(python)
        .arg(&script)
        .args(["--episodes", &episodes.to_string(), "--json"])
        .output()
        .map_err(|e| anyhow::anyhow!("--python {python}: {e}"))?;
    anyhow::ensure!(
        out.status.success(),
        "{} failed: {}",
        script.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text
        .lines()
        .last()
        .ok_or_else(|| anyhow::anyhow!("{}: no output", script.display()))?;
    Ok(serde_json::from_str(line)?)
}

/// rapier3d's version in the workspace's `Cargo.lock`.
fn rapier_version() -> String {
    let lock = Path::new(env!("CARGO_MANIFEST_DIR")).join("../Cargo.lock");
    std::fs::read_to_string(lock)
        .ok()
        .and_then(|t| {
            let i = t.find("name = \"rapier3d\"\n")?;
            let rest = &t[i..];
            let v = rest.lines().nth(1)?.strip_prefix("version = \"")?;
            Some(v.trim_end_matches('"').to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}

pub fn main() -> anyhow::Result<()> {
    let rounds: usize = flag("--rounds")?.unwrap_or(5);
    let episodes: usize = flag("--episodes")?.unwrap_or(10);
    anyhow::ensure!(rounds >= 1, "--rounds: must be at least 1");
    anyhow::ensure!(episodes >= 1, "--episodes: must be at least 1");
    let python: String = flag("--python")?.unwrap_or_else(|| "python3".into());
    let (out, force, provenance) = crate::report_target(neuroretract::bench::results::speed::JSON)?;
    let one_ms = ArmParams::default();
    let two_ms = ArmConfig {
        physics_step_s: 0.002,
    }
    .params()?;
    let settings = [(0.001, &one_ms), (0.002, &two_ms)];
    let (mut mj_version, mut py_version) = (String::new(), String::new());
    let mut all = Vec::new();
    for round in 0..rounds {
        let mut ours = Vec::new();
        for (step_s, params) in settings {
            for map in [false, true] {
                let ms = time_episodes(params, map, episodes)?;
                ours.push(OurSetting {
                    physics_step_s: step_s,
                    map,
                    episode_ms: ms,
                });
            }
        }
        let v = mujoco(&python, episodes)?;
        let num = |k: &str| {
            v[k].as_f64()
                .ok_or_else(|| anyhow::anyhow!("the MuJoCo script's JSON has no `{k}`: {v}"))
        };
        mj_version = v["mujoco"].as_str().unwrap_or("unknown").to_string();
        py_version = v["python"].as_str().unwrap_or("unknown").to_string();
        let r = SpeedRound {
            ours,
            mujoco_held_still_ms: num("held_still_ms")?,
            mujoco_resolved_rate_ms: num("resolved_rate_ms")?,
        };
        println!("round {round}: {r:?}");
        all.push(r);
    }
    let report = ArmSpeed {
        provenance,
        rapier: rapier_version(),
        mujoco: mj_version,
        python: py_version,
        episodes_per_round: episodes,
        rounds: all,
    };
    neuroretract::bench::results::write(&out, &report, force, "--out")?;
    println!("wrote {}", out.display());
    Ok(())
}
