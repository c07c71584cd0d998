//! `neuroretract train` as a user runs it: the training log grows while
//! training goes, `--env arm` trains through the rapier arm, and a result
//! that cannot be written once training has run is a runtime failure
//! (exit 1), not bad input (exit 2).

use crate::common;

use std::process::Stdio;
use std::time::{Duration, Instant};

use common::neuroretract;

fn lines(path: &std::path::Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("`{l}`: {e}")))
        .collect()
}

#[test]
fn the_training_log_grows_during_training_one_line_per_episode_and_evaluation() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let log = out.join("progress.jsonl");
    // Never stop on the evaluation criterion: all 120 episodes run.
    let config = dir.path().join("no_stop.toml");
    std::fs::write(&config, "[train]\nstop_eval_j_ratio = 0.5\n").unwrap();
    let mut child = common::bin()
        .args(["train", "--preset", "variational", "--max-episodes", "120"])
        .arg("--config")
        .arg(&config)
        .arg("--out")
        .arg(&out)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Sizes of the log seen while the process still runs.
    let mut seen = Vec::new();
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if let Ok(m) = std::fs::metadata(&log) {
            seen.push(m.len());
        }
        assert!(start.elapsed() < Duration::from_secs(300), "training hangs");
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(child.wait().unwrap().success());
    let final_len = std::fs::metadata(&log).unwrap().len();
    let mut distinct: Vec<u64> = seen.iter().copied().filter(|&n| n > 0).collect();
    distinct.dedup();
    assert!(
        distinct.len() >= 3 && distinct[0] < final_len,
        "the log grew while training ran: sizes seen {distinct:?}, final {final_len}"
    );

    let rows = lines(&log);
    let episodes: Vec<&serde_json::Value> =
        rows.iter().filter(|r| r["event"] == "episode").collect();
    let evals: Vec<&serde_json::Value> = rows.iter().filter(|r| r["event"] == "eval").collect();
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(episodes.len() as u64, summary["episodes"].as_u64().unwrap());
    assert_eq!(episodes.len(), 120);
    for (k, e) in episodes.iter().enumerate() {
        assert_eq!(e["episode"].as_u64(), Some(k as u64));
        for key in [
            "env_steps",
            "steps",
            "reward",
            "average_reward",
            "gradient_steps",
            "wall_s",
        ] {
            assert!(e[key].is_number(), "episode {k}: `{key}` in {e}");
        }
    }
    // Once gradient steps run, both losses and the mean Q are logged.
    let last = episodes.last().unwrap();
    for key in ["critic_loss", "actor_loss", "mean_q"] {
        assert!(last[key].is_number(), "`{key}` in {last}");
    }
    assert_eq!(
        last["mean_q"].as_f64().unwrap(),
        -last["actor_loss"].as_f64().unwrap()
    );
    let wall: Vec<f64> = episodes
        .iter()
        .map(|e| e["wall_s"].as_f64().unwrap())
        .collect();
    assert!(
        wall.windows(2).all(|w| w[0] <= w[1]),
        "wall time runs forward"
    );
    // Greedy evaluations, on the true cost, after the episodes they follow.
    assert!(!evals.is_empty());
    for e in &evals {
        assert!(e["J_ratio"].as_f64().unwrap() > 0.0, "{e}");
        assert!(e["success"].is_boolean(), "{e}");
    }
}

#[test]
fn train_env_arm_trains_through_the_arm_and_eval_reads_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("arm");
    let out_s = out.to_str().unwrap();
    let (code, stdout, err) = neuroretract(&[
        "train",
        "--env",
        "arm",
        "--preset",
        "variational",
        "--max-episodes",
        "3",
        "--out",
        out_s,
    ]);
    assert_eq!(code, 0, "{err}");
    let summary: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(summary["episodes"], 3);
    for f in [
        "agent.safetensors",
        "config.toml",
        "summary.json",
        "progress.jsonl",
        "recording.rrd",
    ] {
        assert!(out.join(f).is_file(), "{f} written");
    }
    // The recording films the arm: its links are in the scene.
    let chunks = common::recording_chunks(&out.join("recording.rrd"));
    let entities = common::by_entity(&chunks);
    assert!(
        entities.keys().any(|e| e.starts_with("world/arm/")),
        "arm links recorded: {:?}",
        entities.keys().collect::<Vec<_>>()
    );
    // The arm agent evaluates in the arm on its own task.
    let (code, stdout, err) = neuroretract(&["eval", "--agent", out_s, "--env", "arm", "--json"]);
    assert_eq!(code, 0, "{err}");
    let report: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    assert!(report["J"].as_f64().unwrap().is_finite());
    assert!(
        report["track_rms_mm_s"].is_number(),
        "arm statistics: {report}"
    );
    // `--urdf` needs `--env arm`.
    let (code, _, err) = neuroretract(&[
        "train",
        "--urdf",
        "urdf/retractor_arm.urdf",
        "--out",
        dir.path().join("x").to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--urdf") && err.contains("--env arm"), "{err}");
}

#[test]
fn a_result_that_cannot_be_written_after_training_exits_1_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    // `summary.json` is a folder: training runs, then its write fails.
    std::fs::create_dir_all(out.join("summary.json")).unwrap();
    let out_s = out.to_str().unwrap();
    let args = [
        "train",
        "--preset",
        "variational",
        "--max-episodes",
        "2",
        "--out",
        out_s,
    ];
    // Without --force the folder is refused up front: bad input.
    let (code, _, err) = neuroretract(&args);
    assert_eq!(code, 2, "{err}");
    let mut forced = args.to_vec();
    forced.push("--force");
    let (code, _, err) = neuroretract(&forced);
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("summary.json") && err.contains("cannot write"),
        "{err}"
    );
    // Everything written before the failure is whole.
    assert!(out.join("agent.safetensors").is_file());
    assert!(out.join("config.toml").is_file());
}

#[test]
fn resume_never_replaces_an_agent_by_a_worse_one() {
    let dir = tempfile::tempdir().unwrap();
    let first = dir.path().join("first");
    let first_s = first.to_str().unwrap();
    let (code, _, err) = neuroretract(&["train", "--preset", "variational", "--out", first_s]);
    assert_eq!(code, 0, "{err}");
    // `J` of the run's agent, and whether it reaches the target (a blade
    // that never moves costs little and fails).
    let j_of = |run: &std::path::Path| -> (f64, bool) {
        let (code, out, err) = neuroretract(&["eval", "--agent", run.to_str().unwrap(), "--json"]);
        assert_eq!(code, 0, "{err}");
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        (v["J"].as_f64().unwrap(), v["success"].as_bool().unwrap())
    };
    let (j_first, ok_first) = j_of(&first);
    assert!(ok_first);
    // Resume with a learning rate that wrecks the actor within a few
    // updates: every evaluation of the continued run is worse.
    let wreck = dir.path().join("wreck.toml");
    std::fs::write(
        &wreck,
        "preset = \"variational\"\n[train]\nstop_eval_j_ratio = 0.5\n\
         [train.agent.actor_adam]\nlr = 0.5\n",
    )
    .unwrap();
    let second = dir.path().join("second");
    let (code, _, err) = neuroretract(&[
        "train",
        "--config",
        wreck.to_str().unwrap(),
        "--resume",
        first_s,
        "--max-episodes",
        "15",
        "--out",
        second.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let (j_second, ok_second) = j_of(&second);
    assert!(ok_second, "the resumed run kept an agent that fails");
    assert!(
        j_second <= j_first,
        "the resumed run kept a worse agent: J {j_second:e} > {j_first:e}"
    );
}

#[test]
fn the_checkpoint_records_the_runs_resolved_configuration() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let (code, _, err) = neuroretract(&[
        "train",
        "--preset",
        "goal",
        "--max-episodes",
        "5",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let stored = neuroretract::agent::checkpoint::read_config(&out.join("agent.safetensors"))
        .unwrap()
        .expect("a config in the metadata");
    assert_eq!(
        stored,
        std::fs::read_to_string(out.join("config.toml")).unwrap()
    );
    // It is a configuration the loader reads back as the same task.
    let back = neuroretract::config::Config::parse(
        &stored,
        "metadata",
        neuroretract::task::Preset::Variational,
    )
    .unwrap();
    assert_eq!(back.preset, neuroretract::task::Preset::Goal);
}
