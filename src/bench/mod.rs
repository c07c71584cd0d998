//! `neuroretract bench`: score a controller on a suite's held-out patients
//! beside every yardstick of the suite, on the same patients.
//!
//! A [`Suite`] names a task, its training patients (episode seeds
//! `0..TRAINING_PATIENTS`, on which the yardsticks are tuned) and its
//! held-out patients (seeds from [`HELD_OUT_FIRST_SEED`], on which every
//! controller is scored). A [`Yardstick`] is a named controller of the
//! suite's family, its free parameters tuned once on the training patients
//! by [`tune`] and kept, with their per-patient scores, in a file
//! ([`Yardsticks`], `bench/SUITE.json` in the repository): scoring one
//! controller does not rerun them.
//!
//! A controller of the environment's observation (Eq. 1, the constant
//! laws, a learned policy, a policy in Python) runs on [`PatientEpisode`],
//! which keeps the same books as [`crate::control::rollout`] and scores
//! surgery as [`crate::surgery::run`] does; the surgery yardsticks, which
//! read what the operating room shows, run on [`crate::surgery::run`].
//! Patients are spread over the machine's available parallelism, one
//! environment per thread; the scores do not depend on the thread count.

mod file;
pub mod results;
mod score;
pub mod scorecard;
mod suite;
mod yardstick;

pub use scorecard::{ControllerScore, Scorecard, Stat, Wins};

pub use file::*;
pub use score::*;
pub use suite::*;
pub use yardstick::*;

/// The first held-out patient's episode seed: every suite scores on seeds
/// `HELD_OUT_FIRST_SEED..HELD_OUT_FIRST_SEED + n`, apart from the training
/// seeds and from the seeds training runs draw.
pub const HELD_OUT_FIRST_SEED: u64 = 1_000_000;

/// The training patients, episode seeds `0..TRAINING_PATIENTS`, on which the
/// yardsticks are tuned (every suite but `surgery-v2`).
pub const TRAINING_PATIENTS: u64 = 100;

/// `surgery-v2`'s training patients: its hidden tolerance (a sensitivity
/// spread 7.5) makes an infarct a rare event of the few most sensitive
/// patients, which 100 training patients may not hold at all. Tuned on
/// 100, the population rule had no infarct there and 3.4% on the held-out
/// patients; tuned by the same search on 400, 0.2%, as the hold
/// (`cargo run --release -p experiments -- surgery_v2_tuning --retune 400`).
pub const SURGERY_V2_TRAINING_PATIENTS: u64 = 400;

/// The held-out patients the oracle is solved for by `bench tune` (a
/// per-patient search of [`ORACLE_SEARCH`]: minutes per hundred patients).
pub const ORACLE_PATIENTS: usize = 50;

/// The oracle's search: (restarts, generations, population) of its
/// cross-entropy method, as the surgery study ran it.
pub const ORACLE_SEARCH: (usize, usize, usize) = (4, 30, 30);

/// The most patients one bench run scores.
pub const MAX_PATIENTS: usize = 100_000;

/// The commit of the working tree (`git rev-parse --short HEAD`, with
/// `-dirty` when a tracked file outside `bench/` differs: the yardsticks
/// files being rewritten do not count), or "unknown" outside a checkout.
pub fn commit() -> String {
    let git = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    let Some(hash) = git(&["rev-parse", "--short", "HEAD"]) else {
        return "unknown".into();
    };
    let dirty = git(&[
        "status",
        "--porcelain",
        "--untracked-files=no",
        "--",
        ".",
        ":(exclude)bench",
    ])
    .is_some_and(|s| !s.is_empty());
    if dirty {
        format!("{hash}-dirty")
    } else {
        hash
    }
}
