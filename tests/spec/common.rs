//! Helpers shared by the integration tests: the command line, rerun's
//! decoder, hostile policies. Each test binary uses a part of it.
#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use neuroretract::control::{Controller, Rollout};
use neuroretract::env::Obs;
use neuroretract::task::Task;
use rerun::external::re_log_encoding::DecoderApp;
use rerun::log::{Chunk, LogMsg};

/// The `neuroretract` binary, to be run from the crate root.
pub fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_neuroretract"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

/// Wait until `path` exists, polling every 5 ms; false after `timeout`.
pub fn wait_for(path: &Path, timeout: std::time::Duration) -> bool {
    let start = std::time::Instant::now();
    while start.elapsed() < timeout {
        if path.exists() {
            return true;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    false
}

/// The packaged arm's world with the default parameters.
pub fn default_arm_world() -> neuroretract::arm::ArmWorld {
    neuroretract::arm::ArmWorld::new(
        neuroretract::arm::ArmModel::default_arm(),
        neuroretract::arm::ArmParams::default(),
    )
    .expect("the packaged arm builds")
}

/// Run the `neuroretract` binary from the crate root: exit code, stdout, stderr.
pub fn neuroretract(args: &[&str]) -> (i32, String, String) {
    let out = bin().args(args).output().expect("the binary runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Where the suite keeps recordings for CI's `rerun rrd verify`.
/// Writes `text` to `dir/name`; its path as a string (a command argument).
pub fn write_file(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.display().to_string()
}

/// A preset's kinematic environment, with the preset's randomisation.
pub fn kinematic_env(preset: neuroretract::task::Preset) -> neuroretract::env::KinematicEnv {
    let c = neuroretract::config::Config::preset(preset);
    neuroretract::env::KinematicEnv::new(c.task.clone(), c.tissue.build().unwrap())
        .with_randomization(c.randomization.clone())
}

/// The folder the tests keep their recordings and figures in (CI verifies
/// the recordings with the official rerun tool).
pub fn kept_recordings_dir() -> PathBuf {
    let tmp = Path::new(env!("CARGO_TARGET_TMPDIR"));
    tmp.parent().unwrap_or(tmp).join("test-recordings")
}

/// Every data chunk of a recording (not the blueprint), decoded by rerun.
pub fn recording_chunks(path: &Path) -> Vec<Chunk> {
    store_chunks(path, true)
}

/// Every chunk of a recording's blueprint store (the viewer layout).
pub fn blueprint_chunks(path: &Path) -> Vec<Chunk> {
    store_chunks(path, false)
}

/// The chunks of the recording store (`recording`) or of the blueprint.
fn store_chunks(path: &Path, recording: bool) -> Vec<Chunk> {
    let file = std::fs::File::open(path).unwrap();
    let decoder = DecoderApp::decode_eager(std::io::BufReader::new(file)).unwrap();
    let mut chunks = Vec::new();
    for msg in decoder {
        if let LogMsg::ArrowMsg(store, arrow) = msg.unwrap() {
            if store.is_recording() == recording {
                chunks.push(Chunk::from_arrow_msg(&arrow).unwrap());
            }
        }
    }
    chunks
}

/// Chunks by entity path (without the leading `/`).
pub fn by_entity(chunks: &[Chunk]) -> BTreeMap<String, Vec<&Chunk>> {
    let mut map: BTreeMap<String, Vec<&Chunk>> = BTreeMap::new();
    for c in chunks {
        let name = c.entity_path().to_string();
        map.entry(name.trim_start_matches('/').to_string())
            .or_default()
            .push(c);
    }
    map
}

/// Rows on a timeline (static rows excluded).
pub fn temporal_rows(chunks: &[&Chunk]) -> usize {
    chunks
        .iter()
        .filter(|c| !c.is_static())
        .map(|c| c.num_rows())
        .sum()
}

/// Every logged `Transform3D` translation, in order.
pub fn translations(chunks: &[&Chunk]) -> Vec<[f32; 3]> {
    let component = rerun::Transform3D::descriptor_translation().component;
    chunks
        .iter()
        .filter(|c| !c.is_static())
        .flat_map(|c| {
            c.iter_component::<rerun::components::Translation3D>(component)
                .flat_map(|batch| batch.iter().map(|t| t.0 .0).collect::<Vec<_>>())
                .collect::<Vec<_>>()
        })
        .collect()
}

/// Every logged scalar value (`Scalars`), in order.
pub fn scalars(chunks: &[&Chunk]) -> Vec<f64> {
    let component = rerun::Scalars::descriptor_scalars().component;
    chunks
        .iter()
        .flat_map(|c| {
            c.iter_component::<rerun::components::Scalar>(component)
                .flat_map(|batch| batch.iter().map(|v| v.0 .0).collect::<Vec<_>>())
                .collect::<Vec<_>>()
        })
        .collect()
}

/// A policy that always commands one value, m/s.
pub struct Hostile(pub f64);

impl Controller for Hostile {
    fn act(&mut self, _obs: &Obs) -> f64 {
        self.0
    }
}

/// Cycles through every hostile command: NaN, negative, huge, infinite.
pub struct Chaos(pub usize);

impl Controller for Chaos {
    fn act(&mut self, _obs: &Obs) -> f64 {
        self.0 += 1;
        [f64::NAN, -1.0, 1e9, f64::INFINITY, 0.05, f64::NEG_INFINITY][self.0 % 6]
    }
}

/// The safety limits held over a rollout of policy `name`: every step
/// finite, the commanded speed in `[-v_max, v_max]`, the displacement at most
/// `x_slack_m` past the deformation limit, and the peak pressure at most
/// `pressure_tolerance` (relative) above the task's limit.
pub fn assert_within_limits(
    name: &str,
    r: &Rollout,
    task: &Task,
    x_slack_m: f64,
    pressure_tolerance: f64,
) {
    for s in &r.steps {
        assert!(
            s.x_m.is_finite() && s.force_n.is_finite() && s.reward.is_finite(),
            "{name}"
        );
        assert!(
            s.x_m <= task.deformation_limit_m + x_slack_m,
            "{name}: x {}",
            s.x_m
        );
        // Negative only when the shield backs off (or the task allows releases).
        assert!(
            s.v_cmd_m_s >= -task.v_max_m_s && s.v_cmd_m_s <= task.v_max_m_s,
            "{name}"
        );
    }
    let limit = task.pressure_limit_pa;
    assert!(
        r.peak_pressure_pa <= limit * (1.0 + pressure_tolerance),
        "{name}: {} Pa against the {limit} Pa limit",
        r.peak_pressure_pa
    );
}

#[allow(unused_imports)]
pub use neuroretract::control::Sequence;

/// Each case's command exits 2, without a panic, and its error names every
/// needle (the file, field and value of the bad input).
pub fn assert_bad_input<A: AsRef<str>, N: AsRef<str>>(cases: &[(Vec<A>, Vec<N>)]) {
    for (args, needles) in cases {
        let args: Vec<&str> = args.iter().map(AsRef::as_ref).collect();
        let (code, _, err) = neuroretract(&args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        for n in needles {
            let n = n.as_ref();
            assert!(err.contains(n), "{args:?}: `{n}` not in: {err}");
        }
    }
}

/// Run `f` on its own thread: its value and wall time, or `Err` naming a
/// panic or a hang (no answer within `timeout`). For the fuzz tests.
pub fn guarded<T: Send + 'static>(
    timeout: std::time::Duration,
    f: impl FnOnce() -> T + Send + 'static,
) -> Result<(T, std::time::Duration), String> {
    let (tx, rx) = std::sync::mpsc::channel();
    let t0 = std::time::Instant::now();
    std::thread::spawn(move || {
        let _ = tx.send(std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)));
    });
    match rx.recv_timeout(timeout) {
        Ok(Ok(v)) => Ok((v, t0.elapsed())),
        Ok(Err(p)) => Err(format!(
            "panicked: {}",
            p.downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default()
        )),
        Err(_) => Err(format!("no answer within {timeout:?} (a hang)")),
    }
}

/// Rewrites the header's metadata of a safetensors file with `edit`.
pub fn edit_metadata(
    bytes: &[u8],
    edit: impl Fn(&mut serde_json::Map<String, serde_json::Value>),
) -> Vec<u8> {
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let mut header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    edit(header["__metadata__"].as_object_mut().unwrap());
    let mut json = serde_json::to_vec(&header).unwrap();
    while !json.len().is_multiple_of(8) {
        json.push(b' ');
    }
    let mut out = (json.len() as u64).to_le_bytes().to_vec();
    out.extend(json);
    out.extend(&bytes[8 + n..]);
    out
}

/// The quick tier's sample of a search: `n` of `cases` (all of them when
/// `n` is `None`, the acceptance tier's `cargo test --release -- --ignored`,
/// or there are no more), drawn without replacement by `seed`, kept in
/// their order (the library's `control::shield_search::sample`).
pub fn sample<T>(cases: Vec<T>, n: Option<usize>, seed: u64) -> Vec<T> {
    neuroretract::control::shield_search::sample(cases, n, seed)
}

/// A safetensors file's bytes with each of `keys`' metadata values replaced
/// by each of `values`, and with each key removed: the cases of a metadata
/// mutation fuzz, labelled.
pub fn metadata_mutations(
    bytes: &[u8],
    keys: &[String],
    values: &[&str],
) -> Vec<(String, Vec<u8>)> {
    let mut cases = Vec::new();
    for key in keys {
        for &value in values {
            let k = key.clone();
            let mutated = edit_metadata(bytes, move |m| {
                m.insert(k.clone(), value.into());
            });
            cases.push((format!("{key} = {value:?}"), mutated));
        }
        let k = key.clone();
        cases.push((
            format!("{key} removed"),
            edit_metadata(bytes, move |m| {
                m.remove(&k);
            }),
        ));
    }
    cases
}

/// The part of `doc` (a path in the repository) between `<!-- NAME -->` and
/// `<!-- /NAME -->` is `generated`. With `NEURORETRACT_WRITE_DOCS` set the
/// part is written instead and this returns true (the caller stops there);
/// otherwise a difference fails, naming the test (`test`, a filter of the
/// spec binary) that regenerates it.
pub fn generated_section(doc: &str, name: &str, generated: &str, test: &str) -> bool {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(doc);
    let page = std::fs::read_to_string(&path).unwrap();
    let (start, end) = (format!("<!-- {name} -->\n"), format!("<!-- /{name} -->"));
    let i = page
        .find(&start)
        .unwrap_or_else(|| panic!("{doc}: no {start:?} marker"))
        + start.len();
    let j = page
        .find(&end)
        .unwrap_or_else(|| panic!("{doc}: no {end:?} marker"));
    if std::env::var_os("NEURORETRACT_WRITE_DOCS").is_some() {
        let page = format!("{}{generated}{}", &page[..i], &page[j..]);
        neuroretract::atomic::write_atomic_io(&path, page.as_bytes()).unwrap();
        return true;
    }
    assert!(
        page[i..j] == *generated,
        "{doc}'s {name} differs from the code's: regenerate it with \
         NEURORETRACT_WRITE_DOCS=1 cargo test --release --test spec -- {test}"
    );
    false
}
