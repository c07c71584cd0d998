//! Memory: the window of past observations and actions that the actor and
//! critic see (`train.agent.history`). Its layout against a brute-force
//! history, the policy forgetting it between episodes, and a memory agent
//! through the command line (train, its checkpoint, `eval --agent`) with
//! its bad input refused by name.

use crate::common;
use common::{neuroretract, write_file};

use neuroretract::agent::{Ddpg, DdpgConfig, History, HistoryConfig, Policy};
use neuroretract::control::rollout;
use neuroretract::env::Env;
use neuroretract::task::Preset;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[test]
fn the_window_holds_exactly_the_samples_stride_steps_apart() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for case in 0..300 {
        let cfg = HistoryConfig {
            steps: rng.random_range(0..6),
            stride: rng.random_range(1..8),
        };
        let d = rng.random_range(1..6);
        let len = rng.random_range(1..60);
        let obs: Vec<Vec<f64>> = (0..len)
            .map(|_| (0..d).map(|_| rng.random_range(-2.0..2.0)).collect())
            .collect();
        let act: Vec<f64> = (0..len).map(|_| rng.random()).collect();
        let mut h = History::new(cfg, d);
        assert_eq!(h.input_dim(), cfg.input_dim(d));
        assert_eq!(cfg.obs_dim_of(cfg.input_dim(d)), Some(d));
        h.reset(&obs[0]);
        for t in 0..len {
            let got = h.input(&obs[t]).to_vec();
            // Brute force: o_t, then (o, a) at t - j * stride, the reset
            // observation with action 0 before the episode.
            let mut want = obs[t].clone();
            for j in 1..=cfg.steps {
                match t.checked_sub(j * cfg.stride) {
                    Some(k) => {
                        want.extend_from_slice(&obs[k]);
                        want.push(act[k]);
                    }
                    None => {
                        want.extend_from_slice(&obs[0]);
                        want.push(0.0);
                    }
                }
            }
            assert_eq!(got, want, "case {case} ({cfg:?}, d {d}) at step {t}");
            h.push(&obs[t], act[t]);
        }
    }
}

#[test]
fn a_policy_with_memory_forgets_between_episodes() {
    let mut env = common::kinematic_env(Preset::Surgery);
    let cfg = DdpgConfig {
        history: HistoryConfig {
            steps: 4,
            stride: 3,
        },
        ..DdpgConfig::default()
    };
    let d = cfg.history.input_dim(env.obs_dim());
    let agent = Ddpg::new(d, cfg, &mut ChaCha8Rng::seed_from_u64(5));
    let mut p = Policy::of(&agent, env.task());
    assert_eq!(p.obs_dim(), env.obs_dim());
    let a = rollout(&mut env, &mut p, 1_000_003);
    let _ = rollout(&mut env, &mut p, 1_000_004);
    let b = rollout(&mut env, &mut p, 1_000_003);
    assert_eq!(a.j, b.j, "the same patient, the same procedure");
    let xa: Vec<f64> = a.steps.iter().map(|s| s.x_m).collect();
    let xb: Vec<f64> = b.steps.iter().map(|s| s.x_m).collect();
    assert_eq!(xa, xb);
    // The window is read: the same actor seeing only the current sample
    // (its past inputs zeroed by a wrong window shape) acts otherwise.
    let mut wrong = Policy::with_history(
        agent.actor.clone(),
        env.task(),
        HistoryConfig {
            steps: 4,
            stride: 1,
        },
    )
    .unwrap();
    let c = rollout(&mut env, &mut wrong, 1_000_003);
    let xc: Vec<f64> = c.steps.iter().map(|s| s.x_m).collect();
    assert_ne!(xa, xc, "a stride of 1 instead of 3 changes the inputs");
    // A window that does not fit the actor's input is refused.
    let err = Policy::with_history(
        agent.actor.clone(),
        env.task(),
        HistoryConfig {
            steps: 5,
            stride: 3,
        },
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("agent.history"), "{err}");
}

#[test]
fn a_memory_agent_trains_saves_and_is_evaluated_with_its_window() {
    let dir = tempfile::tempdir().unwrap();
    let config = write_file(
        dir.path(),
        "memory.toml",
        "[train]\nmax_episodes = 30\n[train.agent.history]\nsteps = 3\nstride = 2\n",
    );
    let run = dir.path().join("run");
    let (code, _, err) = neuroretract(&[
        "train",
        "--preset",
        "variational",
        "--config",
        &config,
        "--seed",
        "0",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    let trained_j = summary["eval"]["J"].as_f64().expect("an evaluation");
    let agent = run.join("agent.safetensors");
    let h = neuroretract::agent::checkpoint::load_history(&agent).unwrap();
    assert_eq!(
        h,
        HistoryConfig {
            steps: 3,
            stride: 2
        }
    );
    // 2 features, 3 past samples of 2 features and an action.
    let actor = neuroretract::agent::checkpoint::load_actor(&agent).unwrap();
    assert_eq!(actor.obs_dim(), 2 + 3 * 3);
    let (code, out, err) = neuroretract(&["eval", "--agent", run.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(
        v["J"].as_f64().unwrap(),
        trained_j,
        "eval reads the window the agent was trained with"
    );
    // `--resume` continues it: the networks' input is the window's width,
    // not the observation's.
    let more = dir.path().join("more");
    let (code, _, err) = neuroretract(&[
        "train",
        "--preset",
        "variational",
        "--config",
        &config,
        "--seed",
        "0",
        "--max-episodes",
        "35",
        "--resume",
        run.to_str().unwrap(),
        "--out",
        more.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "resume with memory: {err}");
    assert!(more.join("agent.safetensors").is_file());

    // A header whose window is not a number, or too long, is refused by key.
    let bytes = std::fs::read(&agent).unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header = std::str::from_utf8(&bytes[8..8 + n]).unwrap();
    let from = "\"history_steps\":\"3\"";
    assert!(
        header.contains(from),
        "the header names the window: {header}"
    );
    for to in ["\"history_steps\":\"x\"", "\"history_steps\":\"99\""] {
        let edited = header.replacen(from, to, 1);
        let mut file = (edited.len() as u64).to_le_bytes().to_vec();
        file.extend_from_slice(edited.as_bytes());
        file.extend_from_slice(&bytes[8 + n..]);
        let bad = dir.path().join("bad.safetensors");
        std::fs::write(&bad, &file).unwrap();
        let (code, _, err) = neuroretract(&[
            "eval",
            "--agent",
            bad.to_str().unwrap(),
            "--preset",
            "variational",
        ]);
        assert_ne!(code, 0, "{to}");
        assert!(err.contains("history_steps"), "{to}: {err}");
    }

    // Bad windows in a configuration are refused, naming the key.
    for (text, key) in [
        (
            "[train.agent.history]\nsteps = 65\n",
            "train.agent.history.steps",
        ),
        (
            "[train.agent.history]\nstride = 0\n",
            "train.agent.history.stride",
        ),
        (
            "[train.agent.history]\nstride = 3601\n",
            "train.agent.history.stride",
        ),
    ] {
        let path = write_file(dir.path(), "bad.toml", text);
        let out = dir.path().join("never");
        let (code, _, err) =
            neuroretract(&["train", "--config", &path, "--out", out.to_str().unwrap()]);
        assert_eq!(code, 2, "{text}: {err}");
        assert!(err.contains(key), "{text}: {err}");
        assert!(!out.exists(), "nothing written");
    }
}
