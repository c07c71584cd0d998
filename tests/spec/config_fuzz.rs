//! Fuzz test of the configuration loader: every value of a run's resolved
//! `config.toml` (task, tissue, randomisation and `[train]`, for four
//! presets), one at a time, replaced with NaN, +-inf, a negative, 0, a huge
//! or tiny number, a huge integer, a string or a boolean. Each file goes
//! through `Config::parse` (and the `[train]` table through `TrainConfig`'s
//! validation); whatever is accepted then runs: an Eq. 1 episode on the
//! kinematic environment, and a two-episode training run. Nothing may panic
//! or hang, and an accepted configuration must give finite costs.

use crate::common;

use std::time::Duration;

use neuroretract::config::Config;
use neuroretract::control::{rollout, Eq1};
use neuroretract::env::{Env, KinematicEnv};
use neuroretract::task::Preset;
use neuroretract::train::{train, Quiet, TrainConfig};

const CASE_TIMEOUT: Duration = Duration::from_secs(20);

fn replacements() -> Vec<toml::Value> {
    use toml::Value::*;
    vec![
        Float(f64::NAN),
        Float(f64::INFINITY),
        Float(f64::NEG_INFINITY),
        Integer(-1),
        Integer(0),
        Float(0.0),
        Float(1e30),
        Float(-1e30),
        Float(1e-30),
        Integer(i64::MAX),
        String("x".into()),
        Boolean(true),
    ]
}

/// Dotted paths of every leaf (array elements as `key[i]`).
fn leaves(v: &toml::Value, prefix: &str, out: &mut Vec<String>) {
    match v {
        toml::Value::Table(t) => {
            for (k, v) in t {
                let p = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                leaves(v, &p, out);
            }
        }
        toml::Value::Array(a) if !a.is_empty() => {
            for (i, v) in a.iter().enumerate() {
                leaves(v, &format!("{prefix}[{i}]"), out);
            }
        }
        _ => out.push(prefix.to_string()),
    }
}

fn set(v: &mut toml::Value, path: &str, new: toml::Value) {
    let (head, rest) = match path.find('.') {
        Some(i) => (&path[..i], Some(&path[i + 1..])),
        None => (path, None),
    };
    let (key, index) = match head.find('[') {
        Some(i) => (
            &head[..i],
            head[i + 1..head.len() - 1].parse::<usize>().ok(),
        ),
        None => (head, None),
    };
    let mut slot = &mut v.as_table_mut().expect("a table")[key];
    if let Some(i) = index {
        slot = &mut slot.as_array_mut().expect("an array")[i];
    }
    match rest {
        Some(r) => set(slot, r, new),
        None => *slot = new,
    }
}

#[derive(Debug)]
enum Outcome {
    Rejected,
    Ran,
    Bad(String),
}

fn run_task_case(text: String, preset: Preset) -> Outcome {
    let config = match Config::parse(&text, "fuzz.toml", preset) {
        Ok(c) => c,
        Err(_) => return Outcome::Rejected,
    };
    let tissue = match config.tissue.build() {
        Ok(t) => t,
        Err(e) => return Outcome::Bad(format!("accepted, then the tissue failed: {e}")),
    };
    let mut env = KinematicEnv::new(config.task.clone(), tissue)
        .with_randomization(config.randomization.clone());
    let r = rollout(&mut env, &mut Eq1::for_task(&config.task), 0);
    if !r.j.is_finite() {
        return Outcome::Bad(format!("accepted, then J = {}", r.j));
    }
    Outcome::Ran
}

fn run_train_case(train_table: toml::Value, preset: Preset) -> Outcome {
    let cfg: TrainConfig = match train_table.try_into() {
        Ok(c) => c,
        Err(_) => return Outcome::Rejected,
    };
    if cfg.validate().is_err() {
        return Outcome::Rejected;
    }
    let config = Config::preset(preset);
    let tissue = config.tissue.build().expect("a preset's tissue builds");
    let mut env = KinematicEnv::new(config.task.clone(), tissue)
        .with_randomization(config.randomization.clone());
    let cfg = TrainConfig {
        max_episodes: 2,
        max_env_steps: Some(400),
        ..cfg
    };
    let out = train(&mut env, &cfg, 0, None, &mut Quiet);
    let _ = env.obs_dim();
    if out.summary.episodes == 0 {
        return Outcome::Bad("accepted, then trained no episode".into());
    }
    Outcome::Ran
}

#[test]
fn sampled_mutated_configs_never_panic_or_hang() {
    // 250 of the acceptance tier's mutations, drawn by a fixed seed.
    fuzz_the_presets(Some(250));
}

#[test]
#[ignore = "acceptance tier: every mutation (over 1000, about 20 s)"]
fn every_mutated_config_never_panics_or_hangs() {
    fuzz_the_presets(None);
}

/// A mutated preset: the task side (a config file) or the training side.
enum Case {
    Task(String, Preset),
    Train(toml::Value, Preset),
}

/// Every leaf of every preset's task and training configuration replaced
/// by each hostile value (`sample` of the mutations, or all): none panics
/// or hangs, and the fuzzer both breaks configs and leaves them usable.
fn fuzz_the_presets(sample: Option<usize>) {
    let presets = [
        Preset::Variational,
        Preset::Robust,
        Preset::Clinical,
        Preset::ClinicalRobust,
        Preset::Surgery,
    ];
    let mut all = Vec::new();
    for preset in presets {
        let base = toml::Value::try_from(Config::preset(preset)).expect("serialises");
        let mut paths = Vec::new();
        leaves(&base, "", &mut paths);
        paths.retain(|p| p != "preset");
        for path in &paths {
            for r in replacements() {
                let mut v = base.clone();
                set(&mut v, path, r.clone());
                let text = toml::to_string(&v).expect("serialises");
                all.push((format!("{preset:?} {path} = {r}"), Case::Task(text, preset)));
            }
        }
        let train_base = toml::Value::try_from(TrainConfig::preset(preset)).expect("serialises");
        let mut paths = Vec::new();
        leaves(&train_base, "", &mut paths);
        for path in &paths {
            for r in replacements() {
                let mut v = train_base.clone();
                set(&mut v, path, r.clone());
                all.push((
                    format!("{preset:?} train.{path} = {r}"),
                    Case::Train(v, preset),
                ));
            }
        }
    }
    assert!(all.len() >= 1000, "only {} mutations", all.len());
    let cases = common::sample(all, sample, 13);
    let n = cases.len();
    let (mut rejected, mut ran) = (0, 0);
    let mut failures = Vec::new();
    for (label, case) in cases {
        let outcome = match case {
            Case::Task(text, preset) => {
                common::guarded(CASE_TIMEOUT, move || run_task_case(text, preset))
            }
            Case::Train(v, preset) => {
                common::guarded(CASE_TIMEOUT, move || run_train_case(v, preset))
            }
        };
        match outcome.map(|(o, _)| o) {
            Ok(Outcome::Rejected) => rejected += 1,
            Ok(Outcome::Ran) => ran += 1,
            Ok(Outcome::Bad(why)) | Err(why) => failures.push(format!("{label}: {why}")),
        }
    }
    assert!(
        failures.is_empty(),
        "{} failures:\n{}",
        failures.len(),
        failures.join("\n")
    );
    let tenth = n / 10;
    assert!(
        rejected > tenth && ran > tenth,
        "of {n}: rejected {rejected}, ran {ran}"
    );
}

/// Dotted paths of every array (of numbers or tables) in `v`: the leaves'
/// walk, stopping at arrays.
fn arrays(v: &toml::Value, prefix: &str, out: &mut Vec<String>) {
    let mut all = Vec::new();
    leaves(v, prefix, &mut all);
    for p in all {
        if let Some(i) = p.find('[') {
            let key = p[..i].to_string();
            if !out.contains(&key) {
                out.push(key);
            }
        } else if matches!(lookup(v, &p), Some(toml::Value::Array(_))) {
            out.push(p);
        }
    }
}

/// The value at a dotted path without indices.
fn lookup<'a>(v: &'a toml::Value, path: &str) -> Option<&'a toml::Value> {
    path.split('.').try_fold(v, |v, k| v.get(k))
}

/// Every array of every preset's configuration, written to a file with the
/// wrong length (empty, one, three elements), nested, or of strings: a
/// refused file's error names the file and the array's key; an accepted
/// one runs an episode with a finite cost.
fn fuzz_the_arrays(sample: Option<usize>) {
    use toml::Value::{Array, Float, String as Str};
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("arrays.toml");
    let mut cases = Vec::new();
    for preset in [
        Preset::Variational,
        Preset::Robust,
        Preset::ClinicalRobust,
        Preset::Surgery,
    ] {
        let base = toml::Value::try_from(Config::preset(preset)).expect("serialises");
        let mut paths = Vec::new();
        arrays(&base, "", &mut paths);
        for p in paths {
            for new in [
                Array(vec![]),
                Array(vec![Float(0.01)]),
                Array(vec![Float(0.01), Float(0.02), Float(0.03)]),
                Array(vec![Array(vec![Float(1.0)]), Array(vec![Float(2.0)])]),
                Array(vec![Str("a".into()), Str("b".into())]),
            ] {
                let mut v = base.clone();
                set(&mut v, &p, new.clone());
                cases.push((preset, p.clone(), new, toml::to_string(&v).unwrap()));
            }
        }
    }
    assert!(cases.len() >= 60, "{} cases", cases.len());
    let mut failures = Vec::new();
    let mut refused = 0;
    for (preset, key, new, text) in common::sample(cases, sample, 17) {
        std::fs::write(&path, text).unwrap();
        let request = neuroretract::run::Request {
            preset: Some(preset),
            file: Some(path.clone()),
            ..Default::default()
        };
        let label = format!("{preset:?} {key} = {new}");
        match request.resolve() {
            Err(e) => {
                refused += 1;
                let text = e.to_string();
                let field = key.rsplit('.').next().unwrap();
                if !(text.contains("arrays.toml") && text.contains(field)) {
                    failures.push(format!("{label}: {text}"));
                }
            }
            Ok(r) => {
                let c = r.config;
                let outcome = common::guarded(CASE_TIMEOUT, move || {
                    let tissue = c.tissue.build().map_err(|e| e.to_string())?;
                    let mut env = KinematicEnv::new(c.task.clone(), tissue)
                        .with_randomization(c.randomization.clone());
                    let j = rollout(&mut env, &mut Eq1::for_task(&c.task), 0).j;
                    if j.is_finite() {
                        Ok(())
                    } else {
                        Err(format!("J = {j}"))
                    }
                });
                match outcome {
                    Ok((Ok(()), _)) => {}
                    Ok((Err(why), _)) | Err(why) => failures.push(format!("{label}: {why}")),
                }
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    assert!(refused > 0);
}

#[test]
fn sampled_config_arrays_of_the_wrong_shape_are_named() {
    fuzz_the_arrays(Some(40));
}

#[test]
#[ignore = "acceptance tier: every array of every preset, five shapes"]
fn every_config_array_of_the_wrong_shape_is_named() {
    fuzz_the_arrays(None);
}
