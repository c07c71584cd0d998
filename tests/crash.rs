//! Crash safety: a training killed with SIGKILL at a random moment leaves
//! its checkpoints loadable, and `--resume` continues from them.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use neuroretract::agent::checkpoint::load_actor;
use rand::{Rng, SeedableRng};

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_neuroretract"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

fn wait_for(path: &Path, timeout: Duration) -> bool {
    let start = Instant::now();
    while start.elapsed() < timeout {
        if path.exists() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    false
}

#[test]
fn sigkill_leaves_loadable_checkpoints_and_resume_continues() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    // Checkpoint every episode and evaluate often, so the kill lands among
    // checkpoint writes; never stop on the evaluation criterion.
    let config = dir.path().join("train.toml");
    std::fs::write(
        &config,
        "[train]\ncheckpoint_every_episodes = 1\neval_every_episodes = 2\nmax_episodes = 100000\nwarmup_steps = 200\nstop_eval_j_ratio = 0.5\n",
    )
    .unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as u64),
    );
    for round in 0..3 {
        let _ = std::fs::remove_dir_all(&out);
        let mut child = bin()
            .args(["train", "--preset", "variational", "--config"])
            .arg(&config)
            .arg("--out")
            .arg(&out)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("train starts");
        let last = out.join("last.safetensors");
        assert!(
            wait_for(&last, Duration::from_secs(120)),
            "round {round}: no checkpoint appeared"
        );
        std::thread::sleep(Duration::from_millis(rng.random_range(0..400)));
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
        let resumed = bin()
            .args(["train", "--preset", "variational", "--config"])
            .arg(&config)
            .args(["--max-episodes", "3", "--resume"])
            .arg(&out)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(
            resumed.status.success(),
            "round {round}: resume failed: {}",
            String::from_utf8_lossy(&resumed.stderr)
        );
        let summary: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
        assert_eq!(summary["episodes"], 3, "round {round}: {summary}");
        load_actor(&out.join("agent.safetensors")).unwrap();
    }
}
