//! Agent checkpoints in safetensors (`agent.safetensors`), loadable from
//! Python's `safetensors.numpy.load_file`.
//!
//! Tensors: `actor.*`, `actor_target.*`, `critic.*`, `critic_target.*` and,
//! with twin critics, `critic2.*`, `critic2_target.*`; each layer as
//! `<net>.<layer>.weight` (`[out, in]`, row major, F64) and `<net>.<layer>.bias`
//! (`[out]`). The header's `__metadata__` records the architecture, so a
//! checkpoint of another shape is refused by name instead of misread; an
//! agent with memory also records its window (`history_steps`,
//! `history_stride`), and one that also sets the blade's tilt its action
//! width (`act_dim`, 2; absent means 1).

use std::collections::HashMap;
use std::fs;
use std::path::Path;

use safetensors::tensor::{Dtype, SafeTensors, TensorView};

use super::ddpg::Ddpg;
use super::history::HistoryConfig;
use super::mlp::{Actor, ActorArch, ActorOutput, CriticArch, TensorSpec};

/// Value of the `format` metadata key.
pub const FORMAT: &str = "neuroretract-agent-v1";

pub use crate::error::CheckpointError;

fn hidden_str(h: &[usize]) -> String {
    h.iter()
        .map(|w| w.to_string())
        .collect::<Vec<_>>()
        .join(",")
}

/// Architecture metadata of an agent, as stored in the header.
pub(crate) fn metadata(agent: &Ddpg) -> HashMap<String, String> {
    let mut m = HashMap::new();
    m.insert("format".into(), FORMAT.into());
    m.insert("obs_dim".into(), agent.actor.obs_dim().to_string());
    m.insert(
        "actor_hidden".into(),
        hidden_str(&agent.actor.arch().hidden),
    );
    m.insert(
        "actor_output".into(),
        agent.actor.arch().output.as_str().into(),
    );
    m.insert(
        "critic_hidden".into(),
        agent.critic.net.arch().hidden.to_string(),
    );
    m.insert("twin_critics".into(), agent.critic2.is_some().to_string());
    // One-action agents' headers stay as they were before the tilt existed.
    if agent.act_dim() != 1 {
        m.insert("act_dim".into(), agent.act_dim().to_string());
    }
    // Memoryless agents' headers stay as they were before memory existed.
    let h = agent.config.history;
    if h.steps > 0 {
        m.insert("history_steps".into(), h.steps.to_string());
        m.insert("history_stride".into(), h.stride.to_string());
    }
    m
}

/// Every network of an agent as `(prefix, tensors, params)`.
pub(crate) fn networks(agent: &Ddpg) -> Vec<(&'static str, &[TensorSpec], &[f64])> {
    let mut v: Vec<(&'static str, &[TensorSpec], &[f64])> = vec![
        ("actor", agent.actor.tensors(), &agent.actor.params),
        (
            "actor_target",
            agent.actor_target.tensors(),
            &agent.actor_target.params,
        ),
        (
            "critic",
            agent.critic.net.tensors(),
            &agent.critic.net.params,
        ),
        (
            "critic_target",
            agent.critic.target.tensors(),
            &agent.critic.target.params,
        ),
    ];
    if let Some(c2) = &agent.critic2 {
        v.push(("critic2", c2.net.tensors(), &c2.net.params));
        v.push(("critic2_target", c2.target.tensors(), &c2.target.params));
    }
    v
}

/// Copies the tensors `<prefix><net>.*` of every network of `agent` (the
/// names of [`networks`]) into it, checking names, dtype and shapes.
pub(crate) fn fill_networks(
    path: &Path,
    st: &SafeTensors<'_>,
    prefix: &str,
    agent: &mut Ddpg,
) -> Result<(), CheckpointError> {
    let t_actor = agent.actor.tensors().to_vec();
    let t_critic = agent.critic.net.tensors().to_vec();
    let mut nets: Vec<(&str, &[TensorSpec], &mut [f64])> = vec![
        ("actor", &t_actor, &mut agent.actor.params),
        ("actor_target", &t_actor, &mut agent.actor_target.params),
        ("critic", &t_critic, &mut agent.critic.net.params),
        ("critic_target", &t_critic, &mut agent.critic.target.params),
    ];
    if let Some(c2) = agent.critic2.as_mut() {
        nets.push(("critic2", &t_critic, &mut c2.net.params));
        nets.push(("critic2_target", &t_critic, &mut c2.target.params));
    }
    for (net, tensors, params) in nets {
        fill(path, st, &format!("{prefix}{net}"), tensors, params)?;
    }
    Ok(())
}

/// Saves every network of `agent` to `path` (atomically).
pub fn save(agent: &Ddpg, path: &Path) -> Result<(), CheckpointError> {
    save_with_config(agent, None, path)
}

/// [`save`], with the run's resolved configuration (its `config.toml`
/// text) under the metadata key `config`, so the file alone says which task
/// and settings it was trained with ([`read_config`]).
pub(crate) fn save_with_config(
    agent: &Ddpg,
    config_toml: Option<&str>,
    path: &Path,
) -> Result<(), CheckpointError> {
    let mut blobs: Vec<(String, Vec<usize>, Vec<u8>)> = Vec::new();
    for (prefix, tensors, params) in networks(agent) {
        for t in tensors {
            let bytes = params[t.offset..t.offset + t.len()]
                .iter()
                .flat_map(|v| v.to_le_bytes())
                .collect();
            blobs.push((format!("{prefix}.{}", t.name), t.shape.clone(), bytes));
        }
    }
    let views = blobs.iter().map(|(n, s, b)| {
        (
            n.clone(),
            TensorView::new(Dtype::F64, s.clone(), b).expect("shape matches byte length"),
        )
    });
    let mut meta = metadata(agent);
    if let Some(c) = config_toml {
        meta.insert("config".into(), c.to_string());
    }
    record_digest(&mut meta, &blobs);
    let bytes = safetensors::serialize(views, Some(meta))
        .map_err(|e| e.to_string())
        .and_then(|b| deterministic_header(&b))
        .map_err(|reason| CheckpointError::Format {
            path: path.into(),
            reason,
        })?;
    crate::atomic::write_atomic_io(path, &bytes).map_err(|source| CheckpointError::Io {
        path: path.into(),
        source,
    })
}

/// The same safetensors file with its `__metadata__` keys in sorted order:
/// safetensors writes them in a hash map's order, which changes from run to
/// run, so the same agent would give different bytes. The header is
/// re-padded with spaces to a multiple of 8 bytes, as the format asks; the
/// tensor data and its offsets are untouched.
pub(crate) fn deterministic_header(bytes: &[u8]) -> Result<Vec<u8>, String> {
    let n = bytes
        .get(..8)
        .and_then(|b| b.try_into().ok())
        .map(u64::from_le_bytes)
        .ok_or("no header length")? as usize;
    let header = bytes.get(8..8 + n).ok_or("header past the end")?;
    let mut value: serde_json::Value =
        serde_json::from_slice(header).map_err(|e| format!("header: {e}"))?;
    let obj = value.as_object_mut().ok_or("header is not an object")?;
    if let Some(serde_json::Value::Object(meta)) = obj.remove("__metadata__") {
        let sorted: std::collections::BTreeMap<String, serde_json::Value> =
            meta.into_iter().collect();
        let mut rebuilt = serde_json::Map::new();
        rebuilt.insert(
            "__metadata__".into(),
            serde_json::Value::Object(sorted.into_iter().collect()),
        );
        // Tensors in name order, whatever the map type keeps.
        let tensors: std::collections::BTreeMap<String, serde_json::Value> =
            std::mem::take(obj).into_iter().collect();
        rebuilt.extend(tensors);
        value = serde_json::Value::Object(rebuilt);
    }
    let mut json = serde_json::to_vec(&value).map_err(|e| e.to_string())?;
    while json.len() % 8 != 0 {
        json.push(b' ');
    }
    let mut out = Vec::with_capacity(8 + json.len() + bytes.len() - 8 - n);
    out.extend_from_slice(&(json.len() as u64).to_le_bytes());
    out.extend_from_slice(&json);
    out.extend_from_slice(&bytes[8 + n..]);
    Ok(out)
}

pub(crate) fn read(path: &Path) -> Result<Vec<u8>, CheckpointError> {
    fs::read(path).map_err(|source| CheckpointError::Io {
        path: path.into(),
        source,
    })
}

pub(crate) fn parse<'a>(
    path: &Path,
    bytes: &'a [u8],
) -> Result<(SafeTensors<'a>, HashMap<String, String>), CheckpointError> {
    let st = SafeTensors::deserialize(bytes).map_err(|e| CheckpointError::Format {
        path: path.into(),
        reason: e.to_string(),
    })?;
    let (_, meta) = SafeTensors::read_metadata(bytes).map_err(|e| CheckpointError::Format {
        path: path.into(),
        reason: e.to_string(),
    })?;
    let meta = meta.metadata().clone().unwrap_or_default();
    check_digest(path, &st, &meta)?;
    Ok((st, meta))
}

pub(crate) fn check_meta(
    path: &Path,
    meta: &HashMap<String, String>,
    key: &str,
    expected: &str,
) -> Result<(), CheckpointError> {
    match meta.get(key) {
        Some(v) if v == expected => Ok(()),
        found => Err(CheckpointError::Architecture {
            path: path.into(),
            key: key.into(),
            found: found.cloned(),
            expected: expected.into(),
        }),
    }
}

/// Copies the tensors `prefix.*` into `params`, checking names, dtype and shapes.
pub(crate) fn fill(
    path: &Path,
    st: &SafeTensors<'_>,
    prefix: &str,
    tensors: &[TensorSpec],
    params: &mut [f64],
) -> Result<(), CheckpointError> {
    for t in tensors {
        let name = format!("{prefix}.{}", t.name);
        let view = st
            .tensor(&name)
            .map_err(|_| CheckpointError::MissingTensor {
                path: path.into(),
                tensor: name.clone(),
            })?;
        if view.dtype() != Dtype::F64 || view.shape() != t.shape.as_slice() {
            return Err(CheckpointError::Tensor {
                path: path.into(),
                tensor: name,
                found: format!("{:?} {:?}", view.dtype(), view.shape()),
                expected: format!("F64 {:?}", t.shape),
            });
        }
        for (p, chunk) in params[t.offset..t.offset + t.len()]
            .iter_mut()
            .zip(view.data().chunks_exact(8))
        {
            *p = f64::from_le_bytes(chunk.try_into().expect("8-byte chunk"));
        }
        check_finite(path, &name, &params[t.offset..t.offset + t.len()])?;
    }
    Ok(())
}

/// Refuses a tensor holding a NaN, an infinity or a number beyond
/// [`MAX_ABS_VALUE`] (a well-formed file whose numbers are damaged), naming
/// the tensor, the value and its element.
pub(crate) fn check_finite(
    path: &Path,
    tensor: &str,
    values: &[f64],
) -> Result<(), CheckpointError> {
    match values
        .iter()
        .position(|v| !v.is_finite() || v.abs() > MAX_ABS_VALUE)
    {
        None => Ok(()),
        Some(k) => Err(CheckpointError::Tensor {
            path: path.into(),
            tensor: tensor.into(),
            found: format!("{} at element {k}", values[k]),
            expected: format!(
                "finite values of magnitude at most {MAX_ABS_VALUE:e} (no training stores more)"
            ),
        }),
    }
}

/// The largest magnitude a checkpoint's number may have. Weights, Adam's
/// moments, observations and rewards of any run stay many orders below it;
/// a value beyond it is damage (and its square would overflow a network's
/// arithmetic sooner or later).
pub const MAX_ABS_VALUE: f64 = 1e30;

/// The metadata key of a file's content digest.
pub(crate) const DIGEST_KEY: &str = "content_digest";

/// A digest of a file's tensors (FNV-1a, 64 bits, over each tensor's name,
/// shape and bytes in name order), written into the header at save and
/// checked at load: bytes changed after the file was written are refused.
/// It detects damage, not tampering (anyone can recompute it).
pub(crate) fn content_digest<'a>(
    tensors: impl IntoIterator<Item = (&'a str, &'a [usize], &'a [u8])>,
) -> String {
    const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
    const PRIME: u64 = 0x0000_0100_0000_01b3;
    let mut sorted: Vec<_> = tensors.into_iter().collect();
    sorted.sort_by(|a, b| a.0.cmp(b.0));
    let mut h = OFFSET;
    let mut eat = |bytes: &[u8]| {
        for &b in bytes {
            h ^= u64::from(b);
            h = h.wrapping_mul(PRIME);
        }
    };
    for (name, shape, data) in sorted {
        eat(&(name.len() as u64).to_le_bytes());
        eat(name.as_bytes());
        eat(&(shape.len() as u64).to_le_bytes());
        for d in shape {
            eat(&(*d as u64).to_le_bytes());
        }
        eat(&(data.len() as u64).to_le_bytes());
        eat(data);
    }
    format!("fnv1a64:{h:016x}")
}

/// Writes the content digest of `blobs` (name, shape, bytes) into `meta`.
pub(crate) fn record_digest(
    meta: &mut HashMap<String, String>,
    blobs: &[(String, Vec<usize>, Vec<u8>)],
) {
    let digest = content_digest(
        blobs
            .iter()
            .map(|(n, s, b)| (n.as_str(), s.as_slice(), b.as_slice())),
    );
    meta.insert(DIGEST_KEY.into(), digest);
}

/// Checks a parsed file's content digest, when its header has one (files of
/// earlier builds have none).
fn check_digest(
    path: &Path,
    st: &SafeTensors<'_>,
    meta: &HashMap<String, String>,
) -> Result<(), CheckpointError> {
    let Some(recorded) = meta.get(DIGEST_KEY) else {
        return Ok(());
    };
    let views = st.tensors();
    let found = content_digest(views.iter().map(|(n, v)| (n.as_str(), v.shape(), v.data())));
    if &found == recorded {
        Ok(())
    } else {
        Err(CheckpointError::Architecture {
            path: path.into(),
            key: DIGEST_KEY.into(),
            found: Some(recorded.clone()),
            expected: format!("{found}, the digest of the tensors in the file: they were changed after it was written"),
        })
    }
}

/// The resolved configuration a checkpoint was saved with (the metadata key
/// `config`), if any.
pub fn read_config(path: &Path) -> Result<Option<String>, CheckpointError> {
    let bytes = fs::read(path).map_err(|source| CheckpointError::Io {
        path: path.into(),
        source,
    })?;
    let (_, meta) = SafeTensors::read_metadata(&bytes).map_err(|e| CheckpointError::Format {
        path: path.into(),
        reason: e.to_string(),
    })?;
    Ok(meta
        .metadata()
        .as_ref()
        .and_then(|m| m.get("config").cloned()))
}

/// Loads every network of a checkpoint into `agent`, which must have the
/// same architecture (the optimiser moments are not stored and restart at 0).
pub fn load_into(agent: &mut Ddpg, path: &Path) -> Result<(), CheckpointError> {
    let bytes = read(path)?;
    let (st, meta) = parse(path, &bytes)?;
    check_metadata(path, &meta, agent)?;
    fill_networks(path, &st, "", agent)
}

/// Checks that a header's architecture is `agent`'s, including an action
/// width it leaves out (1).
pub(crate) fn check_metadata(
    path: &Path,
    meta: &HashMap<String, String>,
    agent: &Ddpg,
) -> Result<(), CheckpointError> {
    // In a fixed order, so the same file always gives the same message.
    let mut expected: Vec<(String, String)> = metadata(agent).into_iter().collect();
    expected.sort();
    for (k, v) in expected {
        check_meta(path, meta, &k, &v)?;
    }
    // A header without the key is one action, which `metadata` leaves out.
    if act_dim_of(path, meta)? != agent.act_dim() {
        return Err(CheckpointError::Architecture {
            path: path.into(),
            key: "act_dim".into(),
            found: meta.get("act_dim").cloned(),
            expected: agent.act_dim().to_string(),
        });
    }
    Ok(())
}

/// The action width a header records (1 when it names none).
pub(crate) fn act_dim_of(
    path: &Path,
    meta: &HashMap<String, String>,
) -> Result<usize, CheckpointError> {
    match meta.get("act_dim") {
        None => Ok(1),
        Some(v) => v
            .parse::<usize>()
            .ok()
            .filter(|n| (1..=MAX_ACT_DIM).contains(n))
            .ok_or_else(|| CheckpointError::Architecture {
                path: path.into(),
                key: "act_dim".into(),
                found: Some(v.clone()),
                expected: format!("1 to {MAX_ACT_DIM}"),
            }),
    }
}

/// Most actions an agent outputs: the blade's speed and its tilt.
pub const MAX_ACT_DIM: usize = 2;

/// Loads only the policy (`actor.*`) of a checkpoint, building its
/// architecture from the header metadata.
pub fn load_actor(path: &Path) -> Result<Actor, CheckpointError> {
    let bytes = read(path)?;
    let (st, meta) = parse(path, &bytes)?;
    check_meta(path, &meta, "format", FORMAT)?;
    let bad = |key: &str| CheckpointError::Architecture {
        path: path.into(),
        key: key.into(),
        found: meta.get(key).cloned(),
        expected: "a valid value".into(),
    };
    let obs_dim: usize = meta
        .get("obs_dim")
        .and_then(|v| v.parse().ok())
        .ok_or_else(|| bad("obs_dim"))?;
    let hidden: Vec<usize> = meta
        .get("actor_hidden")
        .and_then(|v| {
            v.split(',')
                .map(|w| w.parse().ok())
                .collect::<Option<Vec<_>>>()
        })
        .ok_or_else(|| bad("actor_hidden"))?;
    let output = match meta.get("actor_output").map(String::as_str) {
        Some("relu_clamp") => ActorOutput::ReluClamp,
        Some("tanh_scaled") => ActorOutput::TanhScaled,
        _ => return Err(bad("actor_output")),
    };
    let arch = ActorArch { hidden, output };
    let act_dim = act_dim_of(path, &meta)?;
    // Initialisation is overwritten by the file; any seed will do.
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
    let mut actor = Actor::with_actions(obs_dim, act_dim, &arch, &mut rng);
    let tensors = actor.tensors().to_vec();
    fill(path, &st, "actor", &tensors, &mut actor.params)?;
    Ok(actor)
}

/// The memory window recorded in a checkpoint's header (none when the
/// header names none, as every memoryless agent's does).
pub fn load_history(path: &Path) -> Result<HistoryConfig, CheckpointError> {
    let bytes = read(path)?;
    let (_, meta) = parse(path, &bytes)?;
    let field = |key: &str, default: usize, max: usize| match meta.get(key) {
        None => Ok(default),
        Some(v) => v
            .parse::<usize>()
            .ok()
            .filter(|&n| n <= max)
            .ok_or_else(|| CheckpointError::Architecture {
                path: path.into(),
                key: key.into(),
                found: Some(v.clone()),
                expected: format!("a whole number up to {max}"),
            }),
    };
    Ok(HistoryConfig {
        steps: field("history_steps", 0, super::MAX_HISTORY_STEPS)?,
        stride: field("history_stride", 1, super::MAX_HISTORY_STRIDE)?.max(1),
    })
}

/// The critic architecture recorded in a checkpoint's header, if readable.
pub fn critic_arch(path: &Path) -> Result<CriticArch, CheckpointError> {
    let bytes = read(path)?;
    let (_, meta) = parse(path, &bytes)?;
    meta.get("critic_hidden")
        .and_then(|v| v.parse().ok())
        .map(|hidden| CriticArch { hidden })
        .ok_or_else(|| CheckpointError::Architecture {
            path: path.into(),
            key: "critic_hidden".into(),
            found: meta.get("critic_hidden").cloned(),
            expected: "a width".into(),
        })
}
