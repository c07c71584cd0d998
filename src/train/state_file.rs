//! The training loop's whole state ([`TrainState`]) in one safetensors file,
//! for an exact resume: a run killed after a checkpoint and resumed from it
//! ends bit-identical to the uninterrupted run.
//!
//! The file is an agent checkpoint (`crate::agent::checkpoint`: the same
//! tensor names and architecture metadata, so `eval`, `load_actor` and
//! Python read it as one) with more tensors and metadata:
//! - `adam.<net>.m`, `adam.<net>.v`: Adam's moments of `actor`, `critic`
//!   (and `critic2`), their step counts in the metadata `adam.<net>.t`;
//! - `best.*` and `saved.*`: the same for the best agent by evaluation and
//!   the one kept by the save criterion, when there are;
//! - `replay.obs`, `replay.next_obs` (`[len, obs_dim]`), `replay.act`
//!   (`[len]`, or `[len, act_dim]` for more than one action),
//!   `replay.reward`, `replay.not_terminated` (`[len]`): the stored
//!   transitions, with `state.replay_next` the ring position;
//! - `state.window`: the rewards in the score window;
//! - `state.*` metadata: the random stream (ChaCha8 seed, stream, word
//!   position), the noise state, the counters and the best scores. Every
//!   float is its IEEE bit pattern in hexadecimal: decimal text would not
//!   give the same bits back.
//!
//! `state.settings` is the caller's description of what the run's future
//! also depends on (configuration, seed, environment): a resume compares it
//! with its own before continuing exactly.

use std::collections::{HashMap, VecDeque};
use std::path::{Path, PathBuf};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use safetensors::tensor::{Dtype, SafeTensors, TensorView};

use crate::agent::checkpoint::{self, CheckpointError};
use crate::agent::{Adam, Ddpg, Noise, ReplayBuffer};
use crate::train::{EvalLog, TrainConfig, TrainState};

/// Value of the `train_state` metadata key.
pub const FORMAT: &str = "neuroretract-train-state-v1";

type Blob = (String, Vec<usize>, Vec<u8>);

fn bytes(values: &[f64]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

fn hex(v: f64) -> String {
    format!("{:016x}", v.to_bits())
}

/// The Adam state of each trained network of an agent.
fn adams(agent: &Ddpg) -> Vec<(&'static str, &Adam)> {
    let mut v = vec![("actor", &agent.actor_adam), ("critic", &agent.critic.adam)];
    if let Some(c2) = &agent.critic2 {
        v.push(("critic2", &c2.adam));
    }
    v
}

fn adams_mut(agent: &mut Ddpg) -> Vec<(&'static str, &mut Adam)> {
    let mut v = vec![
        ("actor", &mut agent.actor_adam),
        ("critic", &mut agent.critic.adam),
    ];
    if let Some(c2) = agent.critic2.as_mut() {
        v.push(("critic2", &mut c2.adam));
    }
    v
}

/// An agent's networks and optimiser state under `prefix`.
fn push_agent(blobs: &mut Vec<Blob>, meta: &mut HashMap<String, String>, prefix: &str, a: &Ddpg) {
    for (net, tensors, params) in checkpoint::networks(a) {
        for t in tensors {
            blobs.push((
                format!("{prefix}{net}.{}", t.name),
                t.shape.clone(),
                bytes(&params[t.offset..t.offset + t.len()]),
            ));
        }
    }
    for (net, adam) in adams(a) {
        for (k, values) in [("m", &adam.m), ("v", &adam.v)] {
            blobs.push((
                format!("{prefix}adam.{net}.{k}"),
                vec![values.len()],
                bytes(values),
            ));
        }
        meta.insert(format!("{prefix}adam.{net}.t"), adam.t.to_string());
    }
    meta.insert(
        format!("{prefix}gradient_steps"),
        a.gradient_steps.to_string(),
    );
}

/// Writes `state` to `path` atomically, with the run's `config` text (the
/// agent checkpoint's `config` key) and the resume identity `settings`.
pub fn save(
    state: &TrainState,
    config: Option<&str>,
    settings: &str,
    path: &Path,
) -> Result<(), CheckpointError> {
    let mut blobs = Vec::new();
    let mut meta = checkpoint::metadata(&state.agent);
    meta.insert("train_state".into(), FORMAT.into());
    meta.insert("state.settings".into(), settings.into());
    if let Some(c) = config {
        meta.insert("config".into(), c.into());
    }
    push_agent(&mut blobs, &mut meta, "", &state.agent);
    for (prefix, agent) in [("best.", &state.best), ("saved.", &state.saved)] {
        if let Some(a) = agent {
            push_agent(&mut blobs, &mut meta, prefix, a);
        }
    }
    let r = &state.replay;
    let (n, d, m) = (r.len(), r.obs_dim(), r.act_dim());
    let [obs, act, reward, next_obs, not_terminated] = r.parts();
    for (name, shape, values) in [
        ("replay.obs", vec![n, d], obs),
        ("replay.next_obs", vec![n, d], next_obs),
        ("replay.act", replay_act_shape(n, m), act),
        ("replay.reward", vec![n], reward),
        ("replay.not_terminated", vec![n], not_terminated),
    ] {
        blobs.push((name.into(), shape, bytes(values)));
    }
    let window: Vec<f64> = state.window.iter().copied().collect();
    blobs.push(("state.window".into(), vec![window.len()], bytes(&window)));

    let rng = &state.rng;
    let (x, sigma) = state.noise.state();
    let mut put = |k: &str, v: String| {
        meta.insert(format!("state.{k}"), v);
    };
    put(
        "rng_seed",
        rng.get_seed().iter().map(|b| format!("{b:02x}")).collect(),
    );
    put("rng_stream", rng.get_stream().to_string());
    put("rng_word_pos", rng.get_word_pos().to_string());
    put("noise_x", hex(x));
    put("noise_sigma", hex(sigma));
    if let Some(noise) = &state.tilt_noise {
        let (x, sigma) = noise.state();
        put("tilt_noise_x", hex(x));
        put("tilt_noise_sigma", hex(sigma));
    }
    put("replay_next", r.next_index().to_string());
    put("replay_capacity", r.capacity().to_string());
    put("episodes", state.episodes.to_string());
    put("env_steps", state.env_steps.to_string());
    put("best_reward", hex(state.best_reward));
    put("best_episode", state.best_episode.to_string());
    put("best_ratio", hex(state.best_ratio));
    put("average", hex(state.average));
    put("faulted_episodes", state.faulted_episodes.to_string());
    put("stale_evals", state.stale_evals.to_string());
    put("wall_s", hex(state.wall_s));
    if let Some(v) = state.saved_reward {
        put("saved_reward", hex(v));
    }
    if let Some(v) = state.wall_s_to_target {
        put("wall_s_to_target", hex(v));
    }
    if let Some(e) = &state.best_eval {
        put("best_eval.episode", e.episode.to_string());
        put("best_eval.env_steps", e.env_steps.to_string());
        put("best_eval.success", e.success.to_string());
        put("best_eval.best", e.best.to_string());
        for (k, v) in [
            ("j", e.j),
            ("j_eq1", e.j_eq1),
            ("j_ratio", e.j_ratio),
            ("x_end", e.x_end),
            ("wall_s", e.wall_s),
        ] {
            put(&format!("best_eval.{k}"), hex(v));
        }
    }

    checkpoint::record_digest(&mut meta, &blobs);
    let views = blobs.iter().map(|(name, shape, b)| {
        (
            name.clone(),
            TensorView::new(Dtype::F64, shape.clone(), b).expect("shape matches byte length"),
        )
    });
    let out = safetensors::serialize(views, Some(meta))
        .map_err(|e| e.to_string())
        .and_then(|b| checkpoint::deterministic_header(&b))
        .map_err(|reason| CheckpointError::Format {
            path: path.into(),
            reason,
        })?;
    crate::atomic::write_atomic_io(path, &out).map_err(|source| CheckpointError::Io {
        path: path.into(),
        source,
    })
}

/// The shape of `replay.act` for `n` transitions of `m` actions: `[n]`
/// for one action (the shape it had before the tilt), else `[n, m]`.
fn replay_act_shape(n: usize, m: usize) -> Vec<usize> {
    if m == 1 {
        vec![n]
    } else {
        vec![n, m]
    }
}

/// Whether `path` holds a training state (not only an agent), and the
/// `settings` it was saved with.
pub fn settings(path: &Path) -> Result<Option<String>, CheckpointError> {
    let bytes = checkpoint::read(path)?;
    let (_, meta) = checkpoint::parse(path, &bytes)?;
    Ok(match meta.get("train_state") {
        Some(f) if f == FORMAT => meta.get("state.settings").cloned(),
        _ => None,
    })
}

/// Reads the state [`save`] wrote, for training `obs_dim` features and
/// `act_dim` actions with `cfg` (the architecture, the buffer capacity and
/// the noise settings come from it and must match the file's).
pub fn load(
    path: &Path,
    obs_dim: usize,
    act_dim: usize,
    cfg: &TrainConfig,
) -> Result<TrainState, CheckpointError> {
    let bytes = checkpoint::read(path)?;
    let (st, meta) = checkpoint::parse(path, &bytes)?;
    let r = Reader {
        path,
        st: &st,
        meta: &meta,
    };
    checkpoint::check_meta(path, &meta, "train_state", FORMAT)?;
    // The template's initial weights are all overwritten.
    let template = Ddpg::with_actions(
        obs_dim,
        act_dim,
        cfg.agent.clone(),
        &mut ChaCha8Rng::seed_from_u64(0),
    );
    checkpoint::check_metadata(path, &meta, &template)?;
    let agent = r.agent("", &template)?;
    let best = r.optional_agent("best.", &template)?;
    let saved = r.optional_agent("saved.", &template)?;

    let capacity: usize = r.int("state.replay_capacity")?;
    if capacity != cfg.replay_capacity {
        return Err(r.bad(
            "state.replay_capacity",
            &format!("train.replay_capacity = {}", cfg.replay_capacity),
        ));
    }
    let d = obs_dim;
    let n = r.floats("replay.reward", None)?.len();
    let act = r.floats("replay.act", Some(&replay_act_shape(n, act_dim)))?;
    let obs = r.floats("replay.obs", Some(&[n, d]))?;
    let next_obs = r.floats("replay.next_obs", Some(&[n, d]))?;
    let reward = r.floats("replay.reward", Some(&[n]))?;
    let not_terminated = r.floats("replay.not_terminated", Some(&[n]))?;
    // The ranges a run stores: actions (the agent's outputs with their
    // exploration noise, clipped) and bootstrap factors (discounts) in [0, 1].
    for (name, values) in [
        ("replay.act", &act),
        ("replay.not_terminated", &not_terminated),
    ] {
        if let Some((k, v)) = crate::agent::first_outside_unit(values) {
            return Err(CheckpointError::Tensor {
                path: path.into(),
                tensor: name.into(),
                found: format!("{v} at element {k}"),
                expected: "values in [0, 1], the range a run stores".into(),
            });
        }
    }
    let replay = ReplayBuffer::from_parts(
        capacity,
        d,
        act_dim,
        r.int("state.replay_next")?,
        [&obs, &act, &reward, &next_obs, &not_terminated],
    )
    .map_err(|reason| CheckpointError::Format {
        path: path.into(),
        reason: format!("replay buffer: {reason}"),
    })?;
    let window: VecDeque<f64> = r.floats("state.window", None)?.into();
    if window.len() > cfg.score_window.max(1) {
        return Err(r.bad(
            "state.window",
            &format!("at most train.score_window = {}", cfg.score_window),
        ));
    }

    let seed_hex = r.text("state.rng_seed")?;
    let seed: [u8; 32] = (0..32)
        .map(|i| {
            seed_hex
                .get(2 * i..2 * i + 2)
                .and_then(|h| u8::from_str_radix(h, 16).ok())
        })
        .collect::<Option<Vec<u8>>>()
        .filter(|_| seed_hex.len() == 64)
        .and_then(|v| v.try_into().ok())
        .ok_or_else(|| r.bad("state.rng_seed", "64 hexadecimal digits"))?;
    let mut rng = ChaCha8Rng::from_seed(seed);
    rng.set_stream(r.int("state.rng_stream")?);
    rng.set_word_pos(r.int("state.rng_word_pos")?);

    let best_eval = match meta.get("state.best_eval.episode") {
        None => None,
        Some(_) => Some(EvalLog {
            episode: r.int("state.best_eval.episode")?,
            env_steps: r.int("state.best_eval.env_steps")?,
            j: r.float("state.best_eval.j")?,
            j_eq1: r.float("state.best_eval.j_eq1")?,
            j_ratio: r.float("state.best_eval.j_ratio")?,
            success: r.int("state.best_eval.success")?,
            x_end: r.float("state.best_eval.x_end")?,
            wall_s: r.float("state.best_eval.wall_s")?,
            best: r.int("state.best_eval.best")?,
        }),
    };
    let state = TrainState {
        agent,
        replay,
        noise: Noise::with_state(
            cfg.noise.clone(),
            (r.float("state.noise_x")?, r.float("state.noise_sigma")?),
        ),
        tilt_noise: if act_dim > 1 {
            Some(Noise::with_state(
                cfg.noise.clone(),
                (
                    r.float("state.tilt_noise_x")?,
                    r.float("state.tilt_noise_sigma")?,
                ),
            ))
        } else {
            None
        },
        rng,
        window,
        episodes: r.int("state.episodes")?,
        env_steps: r.int("state.env_steps")?,
        best_reward: r.float("state.best_reward")?,
        best_episode: r.int("state.best_episode")?,
        best,
        best_ratio: r.float("state.best_ratio")?,
        best_eval,
        saved,
        saved_reward: r.optional_float("state.saved_reward")?,
        wall_s_to_target: r.optional_float("state.wall_s_to_target")?,
        average: r.float("state.average")?,
        faulted_episodes: r.int("state.faulted_episodes")?,
        stale_evals: r.int("state.stale_evals")?,
        wall_s: r.float("state.wall_s")?,
    };
    plausible(&r, &state)?;
    Ok(state)
}

/// The counters and scalars of a state within what a run can produce: each
/// episode takes at least one step, the best, faulted and stale counts are
/// at most the episodes run, times and noise scales are not negative. A
/// file that breaks one is refused naming the key.
fn plausible(r: &Reader, s: &TrainState) -> Result<(), CheckpointError> {
    let episodes = s.episodes as u64;
    for (key, v, max, what) in [
        ("state.episodes", episodes, s.env_steps, "state.env_steps"),
        (
            "state.best_episode",
            s.best_episode as u64,
            episodes,
            "state.episodes",
        ),
        (
            "state.faulted_episodes",
            s.faulted_episodes as u64,
            episodes,
            "state.episodes",
        ),
        (
            "state.stale_evals",
            s.stale_evals as u64,
            episodes,
            "state.episodes",
        ),
    ] {
        if v > max {
            return Err(r.bad(key, &format!("at most {what} = {max}")));
        }
    }
    let mut scalars = vec![
        ("state.wall_s", s.wall_s),
        ("state.noise_sigma", s.noise.state().1),
    ];
    if let Some(n) = &s.tilt_noise {
        scalars.push(("state.tilt_noise_sigma", n.state().1));
    }
    if let Some(w) = s.wall_s_to_target {
        scalars.push(("state.wall_s_to_target", w));
    }
    for (key, v) in scalars {
        if !(v >= 0.0 && v.is_finite()) {
            return Err(r.bad(key, "a finite number >= 0"));
        }
    }
    Ok(())
}

/// Typed reads of one parsed state file; errors name the key.
struct Reader<'a> {
    path: &'a Path,
    st: &'a SafeTensors<'a>,
    meta: &'a HashMap<String, String>,
}

impl Reader<'_> {
    fn bad(&self, key: &str, expected: &str) -> CheckpointError {
        CheckpointError::Architecture {
            path: PathBuf::from(self.path),
            key: key.into(),
            found: self.meta.get(key).cloned(),
            expected: expected.into(),
        }
    }

    fn text(&self, key: &str) -> Result<&str, CheckpointError> {
        self.meta
            .get(key)
            .map(String::as_str)
            .ok_or_else(|| self.bad(key, "a value"))
    }

    fn int<T: std::str::FromStr>(&self, key: &str) -> Result<T, CheckpointError> {
        self.text(key)?
            .parse()
            .map_err(|_| self.bad(key, std::any::type_name::<T>()))
    }

    fn float(&self, key: &str) -> Result<f64, CheckpointError> {
        let t = self.text(key)?;
        u64::from_str_radix(t, 16)
            .ok()
            .filter(|_| t.len() == 16)
            .map(f64::from_bits)
            // No counter, score or time a run keeps is NaN (a best not yet
            // set is infinite).
            .filter(|v| !v.is_nan())
            .ok_or_else(|| self.bad(key, "an f64 bit pattern (not NaN) in 16 hexadecimal digits"))
    }

    fn optional_float(&self, key: &str) -> Result<Option<f64>, CheckpointError> {
        self.meta
            .contains_key(key)
            .then(|| self.float(key))
            .transpose()
    }

    /// Tensor `name` as f64 values, of `shape` (or rank 1).
    fn floats(&self, name: &str, shape: Option<&[usize]>) -> Result<Vec<f64>, CheckpointError> {
        let view = self
            .st
            .tensor(name)
            .map_err(|_| CheckpointError::MissingTensor {
                path: self.path.into(),
                tensor: name.into(),
            })?;
        // No shape given: any length of rank 1.
        let rank_ok = view.shape().len() == shape.map_or(1, <[usize]>::len);
        if view.dtype() != Dtype::F64 || !rank_ok || shape.is_some_and(|s| s != view.shape()) {
            return Err(CheckpointError::Tensor {
                path: self.path.into(),
                tensor: name.into(),
                found: format!("{:?} {:?}", view.dtype(), view.shape()),
                expected: format!("F64 {:?}", shape.unwrap_or(&[])),
            });
        }
        let values: Vec<f64> = view
            .data()
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().expect("8-byte chunk")))
            .collect();
        checkpoint::check_finite(self.path, name, &values)?;
        Ok(values)
    }

    fn agent(&self, prefix: &str, template: &Ddpg) -> Result<Ddpg, CheckpointError> {
        let mut a = template.clone();
        checkpoint::fill_networks(self.path, self.st, prefix, &mut a)?;
        for (net, adam) in adams_mut(&mut a) {
            let n = adam.m.len();
            adam.m = self.floats(&format!("{prefix}adam.{net}.m"), Some(&[n]))?;
            adam.v = self.floats(&format!("{prefix}adam.{net}.v"), Some(&[n]))?;
            adam.t = self.int(&format!("{prefix}adam.{net}.t"))?;
        }
        a.gradient_steps = self.int(&format!("{prefix}gradient_steps"))?;
        Ok(a)
    }

    fn optional_agent(
        &self,
        prefix: &str,
        template: &Ddpg,
    ) -> Result<Option<Ddpg>, CheckpointError> {
        self.meta
            .contains_key(&format!("{prefix}gradient_steps"))
            .then(|| self.agent(prefix, template))
            .transpose()
    }
}
