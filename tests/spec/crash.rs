//! Crash safety: a training killed with SIGKILL at a random moment leaves
//! its checkpoints loadable, and `--resume` continues from the last one to
//! the very end the uninterrupted run reaches.

use crate::common;

use std::path::Path;
use std::process::Stdio;
use std::time::{Duration, Instant};

use common::{bin, wait_for};

use neuroretract::agent::checkpoint::load_actor;
use rand::{Rng, SeedableRng};

/// A run folder's results without wall times: the kept agent's bytes,
/// `summary.json` and every line of `progress.jsonl`.
fn results(dir: &Path) -> (Vec<u8>, serde_json::Value, Vec<serde_json::Value>) {
    let strip = |mut v: serde_json::Value| {
        if let Some(m) = v.as_object_mut() {
            for k in ["wall_s", "env_steps_per_s", "wall_s_to_target"] {
                m.remove(k);
            }
            if let Some(e) = m.get_mut("eval").and_then(|e| e.as_object_mut()) {
                e.remove("wall_s");
            }
        }
        v
    };
    let summary =
        serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
    let log = std::fs::read_to_string(dir.join("progress.jsonl")).unwrap();
    (
        std::fs::read(dir.join("agent.safetensors")).unwrap(),
        strip(summary),
        log.lines()
            .map(|l| strip(serde_json::from_str(l).unwrap()))
            .collect(),
    )
}

#[test]
fn sigkill_at_a_random_moment_then_resume_ends_bit_identical() {
    // Two kills of a 60-episode run.
    kill_and_resume(60, 2);
}

#[test]
#[ignore = "acceptance tier: ten kills of a 150-episode run"]
fn sigkill_at_ten_random_moments_then_resume_ends_bit_identical() {
    kill_and_resume(150, 10);
}

/// A training of `episodes` episodes killed with SIGKILL in each of
/// `rounds` runs, after a random episode of its first 80% and a few
/// milliseconds into the next, then resumed: every checkpoint left loads,
/// and the resumed run ends bit-identical to the uninterrupted one.
fn kill_and_resume(episodes: usize, rounds: usize) {
    let dir = tempfile::tempdir().unwrap();
    // Checkpoint every episode and evaluate often, so the kill lands among
    // checkpoint writes; a fixed budget, no early stop.
    let config = dir.path().join("train.toml");
    std::fs::write(
        &config,
        format!(
            "[train]\ncheckpoint_every_episodes = 1\neval_every_episodes = 2\n\
             max_episodes = {episodes}\nwarmup_steps = 200\nstop_eval_j_ratio = 0.5\n\
             stop_after_stale_evals = 1000\n"
        ),
    )
    .unwrap();
    let train = |out: &Path| {
        let mut c = bin();
        c.args([
            "train",
            "--preset",
            "variational",
            "--seed",
            "5",
            "--config",
        ])
        .arg(&config)
        .arg("--out")
        .arg(out);
        c
    };
    let reference_dir = dir.path().join("reference");
    let status = train(&reference_dir)
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert!(status.success());
    let reference = results(&reference_dir);

    // The kill moments come from a seed, printed so that a failure can be
    // replayed: NEURORETRACT_CRASH_SEED=N reruns those moments (a fresh
    // seed from the clock otherwise).
    let seed = std::env::var("NEURORETRACT_CRASH_SEED")
        .ok()
        .and_then(|s| s.parse::<u64>().ok())
        .unwrap_or_else(|| {
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_nanos() as u64)
        });
    eprintln!("kill moments from NEURORETRACT_CRASH_SEED={seed}");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let out = dir.path().join("run");
    let mut resumed_rounds = 0;
    for round in 0..rounds {
        let _ = std::fs::remove_dir_all(&out);
        let mut child = train(&out)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("train starts");
        let last = out.join("last.safetensors");
        assert!(
            wait_for(&last, Duration::from_secs(120)),
            "round {round}: no checkpoint appeared"
        );
        // After a random episode of the first 80% of the run (by its log,
        // not the clock: the machine's load does not move it), a few
        // milliseconds into the next one.
        let after = rng.random_range(1..episodes * 4 / 5);
        let log = out.join("progress.jsonl");
        let deadline = Instant::now() + Duration::from_secs(120);
        while std::fs::read_to_string(&log).map_or(0, |t| t.matches("\"episode\",").count()) < after
            && Instant::now() < deadline
            && child.try_wait().unwrap().is_none()
        {
            std::thread::sleep(Duration::from_millis(1));
        }
        let ms = rng.random_range(0..20);
        std::thread::sleep(Duration::from_millis(ms));
        if child.try_wait().unwrap().is_some() {
            // Finished before the kill: nothing to resume this round.
            continue;
        }
        child.kill().expect("SIGKILL");
        let status = child.wait().unwrap();
        assert!(!status.success(), "killed, not finished");

        // Every checkpoint file present loads; no temporary file is taken
        // for one.
        for name in ["last.safetensors", "agent.safetensors"] {
            let p = out.join(name);
            if p.exists() {
                load_actor(&p).unwrap_or_else(|e| panic!("round {round}: {name}: {e}"));
            }
        }
        let resumed = train(&out).arg("--resume").arg(&out).output().unwrap();
        let stderr = String::from_utf8_lossy(&resumed.stderr);
        assert!(
            resumed.status.success(),
            "round {round}: resume failed: {stderr}"
        );
        assert!(
            stderr.contains("exactly after episode"),
            "round {round} (killed {ms} ms after episode {after}): not an exact resume: {stderr}"
        );
        let got = results(&out);
        assert!(
            got.0 == reference.0,
            "round {round} (killed {ms} ms after episode {after}): the kept agent differs"
        );
        assert_eq!(got.1, reference.1, "round {round}: summary");
        assert_eq!(got.2.len(), reference.2.len(), "round {round}: log lines");
        assert_eq!(got.2, reference.2, "round {round}: progress.jsonl");
        resumed_rounds += 1;
    }
    assert!(resumed_rounds > 0, "every round finished before its kill");
}

#[test]
fn resume_with_other_settings_fine_tunes_the_weights() {
    // A killed run's checkpoint resumed with another seed is not continued
    // exactly: its weights are trained on from scratch counters.
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("train.toml");
    std::fs::write(
        &config,
        "[train]\ncheckpoint_every_episodes = 1\nmax_episodes = 100000\nwarmup_steps = 200\n\
         stop_eval_j_ratio = 0.5\n",
    )
    .unwrap();
    let out = dir.path().join("run");
    let mut child = bin()
        .args(["train", "--preset", "variational", "--config"])
        .arg(&config)
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    assert!(wait_for(
        &out.join("last.safetensors"),
        Duration::from_secs(120)
    ));
    std::thread::sleep(Duration::from_millis(200));
    child.kill().unwrap();
    child.wait().unwrap();
    let mut resumed = bin();
    resumed
        .args([
            "train",
            "--preset",
            "variational",
            "--seed",
            "9",
            "--config",
        ])
        .arg(&config)
        .args(["--max-episodes", "3", "--resume"])
        .arg(&out)
        .arg("--out")
        .arg(&out);
    // Fine-tuning in the killed run's own folder replaces its files: only
    // with --force.
    let refused = resumed.output().unwrap();
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert_eq!(refused.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("--force"), "{stderr}");
    let resumed = resumed.arg("--force").output().unwrap();
    let stderr = String::from_utf8_lossy(&resumed.stderr);
    assert!(resumed.status.success(), "{stderr}");
    assert!(stderr.contains("weights of"), "{stderr}");
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["episodes"], 3, "{summary}");
    load_actor(&out.join("agent.safetensors")).unwrap();
}
