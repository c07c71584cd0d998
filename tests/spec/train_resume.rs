//! Exact resume: a run continued from any of its checkpoints ends
//! bit-identical to the uninterrupted run (agents with their optimiser
//! moments, the counters, the episode and evaluation logs; wall times
//! aside), and the state file's loader survives corrupted files.

use crate::common;

use std::path::{Path, PathBuf};
use std::time::Duration;

use neuroretract::agent::{Ddpg, NoiseKind};
use neuroretract::env::KinematicEnv;
use neuroretract::task::Preset;
use neuroretract::train::state_file as train_state;
use neuroretract::train::{
    train, train_resumed, EpisodeLog, EvalLog, Observer, Outcome, TrainConfig, TrainState,
};

fn env(preset: Preset) -> KinematicEnv {
    common::kinematic_env(preset)
}

/// Keeps every log and writes every checkpoint's state to a file.
struct Capture {
    dir: PathBuf,
    states: Vec<(usize, PathBuf)>,
    episodes: Vec<EpisodeLog>,
    evals: Vec<EvalLog>,
}

impl Capture {
    fn new(dir: &Path) -> Self {
        Self {
            dir: dir.into(),
            states: Vec::new(),
            episodes: Vec::new(),
            evals: Vec::new(),
        }
    }
}

impl Observer for Capture {
    fn on_episode(&mut self, log: &EpisodeLog) {
        self.episodes.push(EpisodeLog {
            wall_s: 0.0,
            ..log.clone()
        });
    }
    fn on_eval(&mut self, log: &EvalLog) {
        self.evals.push(EvalLog {
            wall_s: 0.0,
            ..log.clone()
        });
    }
    fn on_checkpoint(&mut self, state: &TrainState) {
        let path = self
            .dir
            .join(format!("state-{}.safetensors", state.episodes));
        train_state::save(state, None, "test", &path).unwrap();
        self.states.push((state.episodes, path));
    }
}

/// Every number an agent's future depends on, as bits.
fn agent_bits(a: &Ddpg) -> Vec<u64> {
    let mut v: Vec<f64> = Vec::new();
    v.extend(&a.actor.params);
    v.extend(&a.actor_target.params);
    for c in std::iter::once(&a.critic).chain(a.critic2.as_ref()) {
        v.extend(&c.net.params);
        v.extend(&c.target.params);
        v.extend(&c.adam.m);
        v.extend(&c.adam.v);
        v.push(c.adam.t as f64);
    }
    v.extend(&a.actor_adam.m);
    v.extend(&a.actor_adam.v);
    v.push(a.actor_adam.t as f64);
    v.push(a.gradient_steps as f64);
    v.iter().map(|x| x.to_bits()).collect()
}

/// The summary without its wall times.
fn summary_value(o: &Outcome) -> serde_json::Value {
    let mut v = serde_json::to_value(&o.summary).unwrap();
    let m = v.as_object_mut().unwrap();
    for k in ["wall_s", "env_steps_per_s", "wall_s_to_target"] {
        m.remove(k);
    }
    if let Some(e) = m.get_mut("eval").and_then(|e| e.as_object_mut()) {
        e.remove("wall_s");
    }
    v
}

fn assert_same(reference: &Outcome, resumed: &Outcome, what: &str) {
    assert_eq!(
        summary_value(reference),
        summary_value(resumed),
        "{what}: summary"
    );
    assert!(
        agent_bits(&reference.last) == agent_bits(&resumed.last),
        "{what}: the last agent differs"
    );
    for (name, a, b) in [
        ("best", &reference.best, &resumed.best),
        ("saved", &reference.saved, &resumed.saved),
    ] {
        assert_eq!(a.is_some(), b.is_some(), "{what}: {name} agent presence");
        if let (Some(a), Some(b)) = (a, b) {
            assert!(
                agent_bits(a) == agent_bits(b),
                "{what}: the {name} agent differs"
            );
        }
    }
}

/// Train uninterrupted, then resume from each of `picks` (indices into the
/// checkpoints) and compare.
fn check_resume(preset: Preset, cfg: &TrainConfig, seed: u64, picks: &[usize]) -> usize {
    check_resume_on(&|| env(preset), &format!("{preset:?}"), cfg, seed, picks)
}

/// [`check_resume`] on the environments `env` builds.
fn check_resume_on(
    env: &dyn Fn() -> KinematicEnv,
    name: &str,
    cfg: &TrainConfig,
    seed: u64,
    picks: &[usize],
) -> usize {
    let dir = tempfile::tempdir().unwrap();
    let mut full = Capture::new(dir.path());
    let reference = train(&mut env(), cfg, seed, None, &mut full);
    assert!(
        full.states.len() > *picks.iter().max().unwrap(),
        "only {} checkpoints",
        full.states.len()
    );
    let e = env();
    let act_dim = neuroretract::env::Env::task(&e).action_dim();
    let obs_dim = cfg
        .agent
        .history
        .input_dim_with(neuroretract::env::Env::obs_dim(&e), act_dim);
    for &i in picks {
        let (episodes, path) = &full.states[i];
        let state = train_state::load(path, obs_dim, act_dim, cfg).unwrap();
        assert_eq!(state.episodes, *episodes);
        let later = tempfile::tempdir().unwrap();
        let mut part = Capture::new(later.path());
        let resumed = train_resumed(&mut env(), cfg, state, &mut part);
        let what = format!("{name} resumed after episode {episodes}");
        assert_same(&reference, &resumed, &what);
        // The resumed run logs exactly the uninterrupted run's later episodes.
        let tail: Vec<_> = full
            .episodes
            .iter()
            .filter(|l| l.episode >= *episodes)
            .cloned()
            .collect();
        assert_eq!(tail, part.episodes, "{what}: episode logs");
        let tail: Vec<_> = full
            .evals
            .iter()
            .filter(|l| l.episode >= *episodes)
            .cloned()
            .collect();
        assert_eq!(tail, part.evals, "{what}: evaluation logs");
        // Its own checkpoints are the uninterrupted run's, byte for byte
        // but for the wall times.
        for (e, p) in &part.states {
            let (_, q) = full.states.iter().find(|(f, _)| f == e).unwrap();
            assert!(
                without_wall_times(p) == without_wall_times(q),
                "{what}: checkpoint after episode {e} differs"
            );
        }
    }
    full.states.len()
}

#[test]
fn ddpg_resumed_from_any_checkpoint_ends_bit_identical() {
    // The tuned settings, with checkpoints inside the warm-up (1000 steps)
    // and after it; no early stop, so the run is long enough to diverge.
    let cfg = TrainConfig {
        max_episodes: 24,
        checkpoint_every_episodes: 3,
        eval_every_episodes: 2,
        stop_eval_j_ratio: None,
        stop_after_stale_evals: None,
        ..TrainConfig::preset(Preset::Variational)
    };
    let n = check_resume(Preset::Variational, &cfg, 7, &[0, 1, 3, 6]);
    assert_eq!(n, 7, "checkpoints after episodes 3..21");
}

#[test]
fn td3_with_ou_noise_a_wrapped_buffer_and_a_saved_agent_resumes_bit_identical() {
    // Twin critics, target smoothing and delay draw from the stream inside
    // updates; OU noise with decay carries state across steps; a buffer of
    // 300 transitions wraps; the save criterion keeps an agent; the
    // robust preset draws a tissue per episode.
    let mut cfg = TrainConfig {
        max_episodes: 16,
        checkpoint_every_episodes: 4,
        eval_every_episodes: 3,
        replay_capacity: 300,
        warmup_steps: 100,
        save_episode_reward: Some(f64::MIN),
        stop_eval_j_ratio: None,
        stop_after_stale_evals: None,
        ..TrainConfig::preset(Preset::Robust)
    };
    cfg.agent = cfg.agent.clone().td3();
    cfg.noise.kind = NoiseKind::OrnsteinUhlenbeck;
    cfg.noise.sigma = 0.3;
    cfg.noise.sigma_decay_per_step = 1e-3;
    cfg.noise.sigma_min = 0.05;
    check_resume(Preset::Robust, &cfg, 3, &[0, 1, 2]);
}

#[test]
fn an_agent_with_memory_resumes_bit_identical() {
    // The window is rebuilt at every reset and checkpoints fall between
    // episodes, so the stored transitions (windows) carry everything.
    let mut cfg = TrainConfig {
        max_episodes: 12,
        checkpoint_every_episodes: 4,
        eval_every_episodes: 3,
        warmup_steps: 200,
        stop_eval_j_ratio: None,
        stop_after_stale_evals: None,
        ..TrainConfig::preset(Preset::Variational)
    };
    cfg.agent.history = neuroretract::agent::HistoryConfig {
        steps: 3,
        stride: 2,
    };
    check_resume(Preset::Variational, &cfg, 5, &[0, 1]);
}

#[test]
fn an_agent_that_also_sets_the_tilt_resumes_bit_identical() {
    // Two actions: the speed and the blade's tilt, each with its own OU
    // process; a memory window of both; TD3's target smoothing on both;
    // the fold's incline drawn per episode.
    let make = || {
        let mut c = neuroretract::config::Config::preset(Preset::Variational);
        c.task.tilt = Some(neuroretract::task::TiltSpec {
            surface_incline_range_rad: Some([-4f64.to_radians(), 4f64.to_radians()]),
            ..neuroretract::task::TiltSpec::new(5f64.to_radians())
        });
        c.validate().unwrap();
        KinematicEnv::new(c.task.clone(), c.tissue.build().unwrap())
    };
    let mut cfg = TrainConfig {
        max_episodes: 12,
        checkpoint_every_episodes: 4,
        eval_every_episodes: 3,
        warmup_steps: 200,
        stop_eval_j_ratio: None,
        stop_after_stale_evals: None,
        ..TrainConfig::preset(Preset::Variational)
    };
    cfg.agent = cfg.agent.clone().td3();
    cfg.agent.history = neuroretract::agent::HistoryConfig {
        steps: 2,
        stride: 3,
    };
    cfg.noise.kind = NoiseKind::OrnsteinUhlenbeck;
    cfg.noise.sigma = 0.3;
    let dir = tempfile::tempdir().unwrap();
    let mut full = Capture::new(dir.path());
    let out = train(&mut make(), &cfg, 4, None, &mut full);
    assert_eq!(out.last.act_dim(), 2);
    // The tilt was explored: the stored tilt actions are not all one value.
    let state = train_state::load(
        &full.states[0].1,
        cfg.agent
            .history
            .input_dim_with(neuroretract::env::Env::obs_dim(&make()), 2),
        2,
        &cfg,
    );
    let state = state.unwrap_or_else(|e| panic!("the state loads: {e}"));
    let [_, act, ..] = state.replay.parts();
    let tilts: Vec<f64> = act.chunks_exact(2).map(|a| a[1]).collect();
    let spread = tilts.iter().fold(f64::NEG_INFINITY, |m, &t| m.max(t))
        - tilts.iter().fold(f64::INFINITY, |m, &t| m.min(t));
    assert!(spread > 0.1, "tilt actions span only {spread}");
    check_resume_on(&make, "variational with the tilt", &cfg, 4, &[0, 1]);
}

/// An 8-episode `variational` run from `seed` with a checkpoint after
/// episode 4: its folder, settings and that state file.
fn short_run(
    seed: u64,
    save_episode_reward: Option<f64>,
) -> (tempfile::TempDir, TrainConfig, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let cfg = TrainConfig {
        max_episodes: 8,
        checkpoint_every_episodes: 4,
        eval_every_episodes: 2,
        warmup_steps: 100,
        save_episode_reward,
        stop_eval_j_ratio: None,
        ..TrainConfig::preset(Preset::Variational)
    };
    let mut cap = Capture::new(dir.path());
    train(&mut env(Preset::Variational), &cfg, seed, None, &mut cap);
    let path = cap.states[0].1.clone();
    (dir, cfg, path)
}

#[test]
fn a_state_file_round_trips_exactly_and_is_also_an_agent_checkpoint() {
    let (dir, cfg, path) = short_run(1, None);
    let path = &path;
    let obs_dim = neuroretract::env::Env::obs_dim(&env(Preset::Variational));
    let state = train_state::load(path, obs_dim, 1, &cfg).unwrap();
    let again = dir.path().join("again.safetensors");
    train_state::save(&state, None, "test", &again).unwrap();
    assert!(
        std::fs::read(path).unwrap() == std::fs::read(&again).unwrap(),
        "save(load(file)) is the same bytes"
    );
    // `eval`, Python and `load_actor` read the state file as an agent.
    let actor = neuroretract::agent::checkpoint::load_actor(path).unwrap();
    assert!(actor.params == state.agent.actor.params);
    // Another architecture or buffer is refused by name.
    for (key, other) in [
        (
            "critic_hidden",
            TrainConfig {
                agent: neuroretract::agent::DdpgConfig {
                    critic: neuroretract::agent::CriticArch { hidden: 16 },
                    ..cfg.agent.clone()
                },
                ..cfg.clone()
            },
        ),
        (
            "replay_capacity",
            TrainConfig {
                replay_capacity: 1234,
                ..cfg.clone()
            },
        ),
    ] {
        let err = train_state::load(path, obs_dim, 1, &other)
            .unwrap_err()
            .to_string();
        assert!(err.contains(key), "{key}: {err}");
    }
}

/// A state file's bytes with its wall-time metadata removed.
fn without_wall_times(path: &Path) -> Vec<u8> {
    common::edit_metadata(&std::fs::read(path).unwrap(), |m| {
        m.retain(|k, _| !k.contains("wall_s"));
    })
}

#[test]
fn corrupted_state_files_are_refused_never_a_panic() {
    let (dir, cfg, path) = short_run(2, Some(f64::MIN));
    let good = std::fs::read(&path).unwrap();
    let obs_dim = neuroretract::env::Env::obs_dim(&env(Preset::Variational));

    let mut cases: Vec<(String, Vec<u8>)> = Vec::new();
    // Truncations and single-byte flips over the whole file.
    for k in 0..64 {
        let cut = good.len() * k / 64;
        cases.push((format!("cut at {cut}"), good[..cut].to_vec()));
        let mut flipped = good.clone();
        let at = (k * 7919 * 131) % good.len();
        flipped[at] ^= 0xff;
        cases.push((format!("byte {at} flipped"), flipped));
    }
    // Every `state.*` / `adam.*` metadata value replaced by hostile ones.
    let n = u64::from_le_bytes(good[..8].try_into().unwrap()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&good[8..8 + n]).unwrap();
    let keys: Vec<String> = header["__metadata__"]
        .as_object()
        .unwrap()
        .keys()
        .filter(|k| k.contains("state.") || k.contains("adam.") || k.contains("gradient_steps"))
        .cloned()
        .collect();
    cases.extend(common::metadata_mutations(
        &good,
        &keys,
        &[
            "",
            "-1",
            "18446744073709551616",
            "340282366920938463463374607431768211455",
            "zz",
            "7ff8000000000000",
            "true",
            "0",
            "99999999999",
        ],
    ));
    let (mut refused, mut loaded) = (0, 0);
    for (what, bytes) in cases {
        let path = dir.path().join("case.safetensors");
        std::fs::write(&path, &bytes).unwrap();
        let cfg = cfg.clone();
        let result = common::guarded(Duration::from_secs(20), move || {
            train_state::load(&path, obs_dim, 1, &cfg).map(|s| {
                // A state that loads must also train on without a panic.
                let mut e = env(Preset::Variational);
                let more = TrainConfig {
                    max_episodes: s.episodes + 1,
                    ..cfg.clone()
                };
                train_resumed(&mut e, &more, s, &mut neuroretract::train::Quiet);
            })
        });
        match result {
            Ok((Ok(()), _)) => loaded += 1,
            Ok((Err(e), _)) => {
                assert!(
                    e.to_string().contains("case.safetensors"),
                    "{what}: the error names the file: {e}"
                );
                refused += 1;
            }
            Err(e) => panic!("{what}: {e}"),
        }
    }
    assert!(refused > 0 && loaded > 0);
}

#[test]
fn a_state_file_whose_replay_rewards_were_changed_is_refused_not_resumed() {
    // The rewards rewritten to 1.8e8 (finite, well-formed, wrong): the
    // file's digest no longer matches its tensors.
    let (_dir, cfg, path) = short_run(3, None);
    let good = std::fs::read(&path).unwrap();
    let obs_dim = neuroretract::env::Env::obs_dim(&env(Preset::Variational));
    train_state::load(&path, obs_dim, 1, &cfg).expect("the written file loads");
    let n = u64::from_le_bytes(good[..8].try_into().unwrap()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&good[8..8 + n]).unwrap();
    let [start, end] = [0, 1]
        .map(|k| header["replay.reward"]["data_offsets"][k].as_u64().unwrap() as usize + 8 + n);
    assert!(end > start, "the replay holds rewards");
    let mut bytes = good.clone();
    for chunk in bytes[start..end].chunks_exact_mut(8) {
        chunk.copy_from_slice(&1.8e8_f64.to_le_bytes());
    }
    std::fs::write(&path, &bytes).unwrap();
    let Err(err) = train_state::load(&path, obs_dim, 1, &cfg) else {
        panic!("a changed replay is refused");
    };
    let text = err.to_string();
    assert!(
        text.contains(&path.display().to_string()) && text.contains("content_digest"),
        "{text}"
    );
}

/// Every tensor of a state file, one element at a time set to a value no
/// run stores (NaN, infinities, 1e300, and for the replay's actions and
/// bootstrap factors a number outside [0, 1]), with the digest removed (a
/// file of an earlier build, or one a buggy writer produced): each is
/// refused naming the file and the tensor. The quick tier samples the
/// cases; the acceptance tier runs them all.
fn damaged_tensor_values_are_refused(sample: Option<usize>) {
    let (dir, cfg, path) = short_run(4, Some(f64::MIN));
    let good = std::fs::read(&path).unwrap();
    let obs_dim = neuroretract::env::Env::obs_dim(&env(Preset::Variational));
    let n = u64::from_le_bytes(good[..8].try_into().unwrap()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&good[8..8 + n]).unwrap();
    let mut cases = Vec::new();
    for (name, t) in header.as_object().unwrap() {
        if name == "__metadata__" {
            continue;
        }
        let [start, end] = [0, 1].map(|k| t["data_offsets"][k].as_u64().unwrap() as usize);
        let len = (end - start) / 8;
        if len == 0 {
            continue;
        }
        let mut values = vec![f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e300, -1e300];
        if name == "replay.act" || name == "replay.not_terminated" {
            values.extend([-0.5, 1.5]);
        }
        for element in [0, len / 2, len - 1] {
            for &v in &values {
                cases.push((name.clone(), start + 8 * element, v));
            }
        }
    }
    assert!(cases.len() > 100, "{} cases", cases.len());
    let cases = common::sample(cases, sample, 35);
    let unsigned = common::edit_metadata(&good, |m| {
        m.remove("content_digest");
    });
    let base = u64::from_le_bytes(unsigned[..8].try_into().unwrap()) as usize + 8;
    let case = dir.path().join("case.safetensors");
    for (name, at, v) in cases {
        let mut bytes = unsigned.clone();
        bytes[base + at..base + at + 8].copy_from_slice(&v.to_le_bytes());
        std::fs::write(&case, &bytes).unwrap();
        let (c, cfg) = (case.clone(), cfg.clone());
        let result = common::guarded(Duration::from_secs(20), move || {
            train_state::load(&c, obs_dim, 1, &cfg).map(|_| ())
        });
        match result {
            Ok((Err(e), _)) => {
                let text = e.to_string();
                assert!(
                    text.contains("case.safetensors") && text.contains(&name),
                    "{name} = {v}: the error names the file and tensor: {text}"
                );
            }
            Ok((Ok(()), _)) => panic!("{name} = {v} at byte {at}: loaded"),
            Err(e) => panic!("{name} = {v}: {e}"),
        }
    }
}

#[test]
fn damaged_tensor_values_of_a_state_file_are_refused_sampled() {
    damaged_tensor_values_are_refused(Some(60));
}

#[test]
#[ignore = "acceptance tier: every tensor, three elements, every hostile value"]
fn damaged_tensor_values_of_a_state_file_are_refused_all() {
    damaged_tensor_values_are_refused(None);
}
