//! `agent.safetensors`: the round trip is exact, the header is plain
//! safetensors JSON (readable without the safetensors crate, as Python
//! reads it), and a damaged or mismatched file is a named error, not a panic.

use std::path::Path;

use crate::common;

use neuroretract::agent::checkpoint::{load_actor, load_into, save};
use neuroretract::agent::{ActorArch, ActorOutput, CheckpointError, CriticArch, Ddpg, DdpgConfig};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn agent(cfg: DdpgConfig, seed: u64) -> Ddpg {
    Ddpg::new(2, cfg, &mut ChaCha8Rng::seed_from_u64(seed))
}

fn header(path: &Path) -> serde_json::Value {
    let bytes = std::fs::read(path).unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    serde_json::from_slice(&bytes[8..8 + n]).unwrap()
}

#[test]
fn round_trip_restores_every_network_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("agent.safetensors");
    let cfg = DdpgConfig::default().td3();
    let a = agent(cfg.clone(), 1);
    save(&a, &path).unwrap();
    let mut b = agent(cfg, 2);
    assert_ne!(a.actor.params, b.actor.params);
    load_into(&mut b, &path).unwrap();
    assert_eq!(a.actor.params, b.actor.params);
    assert_eq!(a.actor_target.params, b.actor_target.params);
    assert_eq!(a.critic.net.params, b.critic.net.params);
    assert_eq!(a.critic.target.params, b.critic.target.params);
    assert_eq!(
        a.critic2.as_ref().unwrap().net.params,
        b.critic2.as_ref().unwrap().net.params
    );
    let actor = load_actor(&path).unwrap();
    assert_eq!(actor.params, a.actor.params);
    assert_eq!(actor.arch(), a.actor.arch());
    // No temporary file is left beside it.
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, vec![std::ffi::OsString::from("agent.safetensors")]);
}

#[test]
fn header_is_plain_json_with_pytorch_shaped_named_tensors() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("agent.safetensors");
    let a = agent(DdpgConfig::default(), 3);
    save(&a, &path).unwrap();
    let h = header(&path);
    assert_eq!(h["__metadata__"]["actor_hidden"], "10,10,10");
    assert_eq!(h["__metadata__"]["actor_output"], "relu_clamp");
    for (name, shape) in [
        ("actor.fc1.weight", vec![10, 2]),
        ("actor.fc1.bias", vec![10]),
        ("actor.fc3.weight", vec![10, 10]),
        ("actor.act1.weight", vec![1, 10]),
        ("actor_target.act1.bias", vec![1]),
        ("critic.fc1.weight", vec![10, 2]),
        ("critic.fc2.weight", vec![10, 10]),
        ("critic.fact.weight", vec![10, 1]),
        ("critic.fc3.weight", vec![10, 10]),
        ("critic.value.weight", vec![1, 10]),
        ("critic_target.value.bias", vec![1]),
    ] {
        assert_eq!(h[name]["dtype"], "F64", "{name}");
        assert_eq!(h[name]["shape"], serde_json::json!(shape), "{name}");
    }
    assert!(h.get("critic2.fc1.weight").is_none());
    // Row-major [out, in]: element (o, i) of fc1 is Wt(i, o) of the actor.
    let bytes = std::fs::read(&path).unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let start = h["actor.fc1.weight"]["data_offsets"][0].as_u64().unwrap() as usize + 8 + n;
    let row0_col1 = f64::from_le_bytes(bytes[start + 8..start + 16].try_into().unwrap());
    let spec = &a.actor.tensors()[0];
    assert_eq!(spec.name, "fc1.weight");
    // Wt is (in=2) x (out=10) column major: Wt(1, 0) is params[1] = W[0][1].
    assert_eq!(row0_col1, a.actor.params[spec.offset + 1]);
}

#[test]
fn truncated_file_is_a_format_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("agent.safetensors");
    save(&agent(DdpgConfig::default(), 4), &path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    for len in [0, 5, bytes.len() / 2, bytes.len() - 1] {
        std::fs::write(&path, &bytes[..len]).unwrap();
        let err = load_actor(&path).unwrap_err();
        assert!(
            matches!(err, CheckpointError::Format { .. }),
            "len {len}: {err}"
        );
        assert!(err.to_string().contains("agent.safetensors"));
    }
}

#[test]
fn other_architecture_is_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("agent.safetensors");
    let wide = DdpgConfig {
        actor: ActorArch {
            hidden: vec![64, 64],
            output: ActorOutput::TanhScaled,
        },
        critic: CriticArch { hidden: 64 },
        ..DdpgConfig::default()
    };
    save(&agent(wide, 5), &path).unwrap();
    let mut paper = agent(DdpgConfig::default(), 6);
    let err = load_into(&mut paper, &path).unwrap_err();
    match &err {
        CheckpointError::Architecture { key, .. } => {
            assert!(key == "actor_hidden" || key == "actor_output" || key == "critic_hidden")
        }
        other => panic!("unexpected {other}"),
    }
    // The policy alone still loads: its shape comes from the header.
    assert_eq!(load_actor(&path).unwrap().arch().hidden, vec![64, 64]);
}

#[test]
fn wrong_shape_tensor_is_named() {
    // A file whose metadata claims the paper architecture but whose critic
    // is wider: the first mismatching tensor is named.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("agent.safetensors");
    save(
        &agent(
            DdpgConfig {
                critic: CriticArch { hidden: 12 },
                ..DdpgConfig::default()
            },
            7,
        ),
        &path,
    )
    .unwrap();
    let mut bytes = std::fs::read(&path).unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let text = String::from_utf8(bytes[8..8 + n].to_vec()).unwrap();
    let patched = text.replace("\"critic_hidden\":\"12\"", "\"critic_hidden\":\"10\"");
    assert_eq!(patched.len(), text.len());
    bytes[8..8 + n].copy_from_slice(patched.as_bytes());
    std::fs::write(&path, &bytes).unwrap();
    let mut paper = agent(DdpgConfig::default(), 8);
    let err = load_into(&mut paper, &path).unwrap_err();
    match &err {
        CheckpointError::Tensor { tensor, .. } => {
            assert!(tensor.starts_with("critic.fc1"), "{tensor}")
        }
        other => panic!("unexpected {other}"),
    }
}

#[test]
fn missing_file_is_an_io_error() {
    let err = load_actor(Path::new("/nonexistent/agent.safetensors")).unwrap_err();
    assert!(matches!(err, CheckpointError::Io { .. }));
}

#[test]
fn the_same_agent_always_gives_the_same_bytes() {
    // safetensors writes its metadata in a hash map's order; the checkpoint
    // sorts it, so a run's files are reproducible byte for byte.
    let dir = tempfile::tempdir().unwrap();
    let a = agent(DdpgConfig::default().td3(), 3);
    let first = dir.path().join("a.safetensors");
    save(&a, &first).unwrap();
    let bytes = std::fs::read(&first).unwrap();
    for k in 0..8 {
        let p = dir.path().join(format!("b{k}.safetensors"));
        save(&a, &p).unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), bytes, "save {k}");
    }
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    assert_eq!(n % 8, 0, "the header is padded to 8 bytes");
    let h = header(&first);
    let keys: Vec<&String> = h["__metadata__"].as_object().unwrap().keys().collect();
    let mut sorted = keys.clone();
    sorted.sort();
    assert_eq!(keys, sorted);
    let mut b = agent(DdpgConfig::default().td3(), 4);
    load_into(&mut b, &first).unwrap();
    assert_eq!(a.actor.params, b.actor.params);
}

#[test]
fn a_well_formed_checkpoint_with_a_nan_weight_is_refused_naming_the_tensor() {
    // Written by the library itself (its digest matches): the damage is in
    // the numbers, which every loader checks.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("agent.safetensors");
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let mut a = agent(DdpgConfig::default(), 1);
        a.actor.params[3] = bad;
        save(&a, &path).unwrap();
        for err in [
            load_actor(&path).unwrap_err(),
            load_into(&mut agent(DdpgConfig::default(), 2), &path).unwrap_err(),
        ] {
            assert!(
                matches!(err, CheckpointError::Tensor { .. }),
                "{bad}: {err}"
            );
            let text = err.to_string();
            assert!(
                text.contains("agent.safetensors")
                    && text.contains("actor.")
                    && text.contains(&bad.to_string())
                    && text.contains("finite"),
                "{text}"
            );
        }
    }
}

#[test]
fn every_byte_of_a_checkpoints_tensors_changed_is_refused_by_its_digest() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("agent.safetensors");
    save(&agent(DdpgConfig::default(), 1), &path).unwrap();
    let good = std::fs::read(&path).unwrap();
    let n = u64::from_le_bytes(good[..8].try_into().unwrap()) as usize;
    let data = 8 + n..good.len();
    assert!(
        header(&path)["__metadata__"]["content_digest"]
            .as_str()
            .unwrap()
            .starts_with("fnv1a64:"),
        "the header records the digest"
    );
    let case = dir.path().join("case.safetensors");
    for at in data.clone() {
        let mut bytes = good.clone();
        // A change that keeps every number finite: the low mantissa bit.
        bytes[at] ^= if (at - data.start) % 8 == 0 {
            0x01
        } else {
            0x10
        };
        std::fs::write(&case, &bytes).unwrap();
        let err = load_actor(&case).expect_err("a changed byte is refused");
        let text = err.to_string();
        assert!(
            text.contains("case.safetensors") && text.contains("content_digest"),
            "byte {at}: {text}"
        );
    }
    // A file of an earlier build (no digest) still loads.
    let old = common::edit_metadata(&good, |m| {
        m.remove("content_digest");
    });
    std::fs::write(&case, &old).unwrap();
    load_actor(&case).expect("a file without a digest loads");
}

/// Mutation fuzz of an agent checkpoint: every metadata key set to hostile
/// values (empty, negative, huge, not a number, the wrong type) or removed,
/// and every tensor's first, middle and last element set to NaN, an
/// infinity or 1e300 (digest removed, as a file of an earlier build). No
/// case panics or hangs; a case that loads gives an actor whose actions are
/// finite; a refused one names the file.
fn agent_checkpoint_mutations(sample: Option<usize>) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("agent.safetensors");
    save(&agent(DdpgConfig::default().td3(), 5), &path).unwrap();
    let good = std::fs::read(&path).unwrap();
    let h = header(&path);
    let keys: Vec<String> = h["__metadata__"]
        .as_object()
        .unwrap()
        .keys()
        .cloned()
        .collect();
    let hostile = [
        "",
        "-1",
        "0",
        "18446744073709551616",
        "NaN",
        "1e308",
        "zz",
        "{\"a\": 1}",
    ];
    let mut cases = common::metadata_mutations(&good, &keys, &hostile);
    let unsigned = common::edit_metadata(&good, |m| {
        m.remove("content_digest");
    });
    let base = u64::from_le_bytes(unsigned[..8].try_into().unwrap()) as usize + 8;
    for (name, t) in h.as_object().unwrap() {
        if name == "__metadata__" {
            continue;
        }
        let [start, end] = [0, 1].map(|k| t["data_offsets"][k].as_u64().unwrap() as usize);
        let len = (end - start) / 8;
        for element in [0, len / 2, len.saturating_sub(1)] {
            for v in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e300] {
                let mut bytes = unsigned.clone();
                let at = base + start + 8 * element;
                bytes[at..at + 8].copy_from_slice(&v.to_le_bytes());
                cases.push((format!("{name}[{element}] = {v}"), bytes));
            }
        }
    }
    assert!(cases.len() > 100, "{} cases", cases.len());
    let case = dir.path().join("case.safetensors");
    let (mut loaded, mut refused) = (0, 0);
    for (what, bytes) in common::sample(cases, sample, 35) {
        std::fs::write(&case, &bytes).unwrap();
        let c = case.clone();
        let result = common::guarded(std::time::Duration::from_secs(20), move || {
            load_actor(&c).map(|actor| {
                let x = nalgebra::DMatrix::from_element(1, actor.obs_dim(), 0.5);
                let mut cache = neuroretract::agent::ActorCache::default();
                actor.forward(&x, &mut cache);
                cache.action().iter().copied().collect::<Vec<f64>>()
            })
        });
        match result {
            Ok((Ok(action), _)) => {
                assert!(action.iter().all(|a| a.is_finite()), "{what}: {action:?}");
                loaded += 1;
            }
            Ok((Err(e), _)) => {
                assert!(e.to_string().contains("case.safetensors"), "{what}: {e}");
                refused += 1;
            }
            Err(e) => panic!("{what}: {e}"),
        }
    }
    assert!(refused > 0, "{loaded} loaded, none refused");
}

#[test]
fn agent_checkpoint_mutations_sampled() {
    agent_checkpoint_mutations(Some(80));
}

#[test]
#[ignore = "acceptance tier: every metadata key and tensor element mutated"]
fn agent_checkpoint_mutations_all() {
    agent_checkpoint_mutations(None);
}
