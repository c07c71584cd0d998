//! The arm episode's speed against MuJoCo's on the same URDF: the 4 s
//! Eq. 1 episode of `benches/arm_episode.rs` at 1 ms and 2 ms physics
//! steps, without the contact map and with its ratio table every control
//! step, alternated round by round with `scripts/mujoco_arm_episode.py`
//! (MuJoCo at 1 ms). Written by `cargo run --release -p experiments --
//! arm_speed` (`bench/results/arm_speed.json`); rendered as
//! `docs/results/arm_speed.md`.

use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::Provenance;
use crate::stats::median;
use crate::Result;

/// The report's file name in `bench/results/`.
pub const JSON: &str = "arm_speed.json";

/// The rounds and the versions.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ArmSpeed {
    /// Where it ran.
    pub provenance: Provenance,
    /// rapier3d's version (`Cargo.lock`).
    pub rapier: String,
    /// MuJoCo's version.
    pub mujoco: String,
    /// The Python MuJoCo ran under.
    pub python: String,
    /// Episodes timed per setting and round (each setting's median).
    pub episodes_per_round: usize,
    /// The rounds, in order.
    pub rounds: Vec<SpeedRound>,
}

/// One round: every setting of ours, then MuJoCo's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SpeedRound {
    /// Ours, one entry per setting, in the same order every round.
    pub ours: Vec<OurSetting>,
    /// MuJoCo with the arm held still: median wall time per 4 s episode, ms.
    pub mujoco_held_still_ms: f64,
    /// MuJoCo with the resolved-rate law (the comparable episode), ms.
    pub mujoco_resolved_rate_ms: f64,
}

/// One of our settings in a round.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OurSetting {
    /// The physics step, s.
    pub physics_step_s: f64,
    /// The contact map's ratio table read every control step.
    pub map: bool,
    /// Median wall time per 4 s episode, ms.
    pub episode_ms: f64,
}

/// The page, from `arm_speed.json` in `dir`.
pub fn page(dir: &Path) -> Result<String> {
    let r: ArmSpeed = super::load(&dir.join(JSON))?;
    let mut s = String::from("# The arm episode against MuJoCo\n\n");
    let _ = writeln!(s, "{}\n", r.provenance.line("bench/results/arm_speed.json"));
    let mj: Vec<f64> = r.rounds.iter().map(|x| x.mujoco_resolved_rate_ms).collect();
    let mj_held = median(
        &r.rounds
            .iter()
            .map(|x| x.mujoco_held_still_ms)
            .collect::<Vec<_>>(),
    );
    let mj_med = median(&mj);
    let _ = writeln!(
        s,
        "The 4 s Eq. 1 episode of `benches/arm_episode.rs` (the project URDF, the \
         `variational` task) against `scripts/mujoco_arm_episode.py` (the same URDF, a box fold \
         on a spring, a resolved-rate law at 20 ms, MuJoCo's own loop between control steps, \
         1 ms steps): rapier3d {}, MuJoCo {} (Python {}). {} rounds, each every setting of ours \
         then MuJoCo's, {} episodes per setting and round (its median). Other work on the \
         machine slows single rounds, so the table gives the median over rounds, and each \
         round's ratio to MuJoCo's in the same round (the range shows the spread).\n\n\
         | physics step | map every 20 ms | ms per 4 s episode (median over rounds) | x real \
         time | MuJoCo's 1 ms time over ours, median over rounds [range] |\n\
         |---|---|---:|---:|---|",
        r.rapier,
        r.mujoco,
        r.python,
        r.rounds.len(),
        r.episodes_per_round,
    );
    let settings = r.rounds.first().map_or(0, |x| x.ours.len());
    for k in 0..settings {
        let Some(first) = r.rounds[0].ours.get(k) else {
            continue;
        };
        let ours: Vec<f64> = r
            .rounds
            .iter()
            .filter_map(|x| x.ours.get(k).map(|o| o.episode_ms))
            .collect();
        let ratios: Vec<f64> = r
            .rounds
            .iter()
            .filter_map(|x| {
                x.ours
                    .get(k)
                    .map(|o| x.mujoco_resolved_rate_ms / o.episode_ms)
            })
            .collect();
        let lo = ratios.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = ratios.iter().copied().fold(0.0, f64::max);
        let med = median(&ours);
        let _ = writeln!(
            s,
            "| {} ms | {} | {:.1} | {:.0} | {:.2} [{:.2}, {:.2}] |",
            first.physics_step_s * 1e3,
            if first.map {
                "peak cell from the ratio table"
            } else {
                "none"
            },
            med,
            4000.0 / med,
            median(&ratios),
            lo,
            hi
        );
    }
    let _ = writeln!(
        s,
        "| MuJoCo, 1 ms | none | {mj_med:.1} | {:.0} | 1 |\n\nMuJoCo with the arm held \
         still: {mj_held:.1} ms (median over rounds). A ratio above 1 means ours is faster.",
        4000.0 / mj_med
    );
    Ok(s)
}
