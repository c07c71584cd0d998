//! The configuration reference (`neuroretract::config::reference`) against
//! the code: its keys are exactly the keys of every preset's resolved
//! configuration and of the example configurations that set the optional
//! tables; every range it states is probed through the loader
//! (`Config::parse`, what `--config` runs), a value just outside each end
//! (and NaN and infinities) refused with an error naming the key, a value
//! at a closed end or just inside an open one accepted; and the table in
//! `docs/configuration.md` is the generated one.

use std::collections::BTreeSet;

use neuroretract::config::reference::{self, End, Interval, Key, Range, KEYS};
use neuroretract::config::Config;
use neuroretract::task::Preset;
use neuroretract::train::reference as train_reference;
use neuroretract::train::TrainConfig;

/// Every preset's resolved configuration, then the examples.
fn configs() -> Vec<(String, Config)> {
    let order = [
        Preset::Variational,
        Preset::Paper,
        Preset::Goal,
        Preset::Robust,
        Preset::Clinical,
        Preset::ClinicalRobust,
        Preset::Surgery,
    ];
    let mut out: Vec<(String, Config)> = order
        .iter()
        .map(|&p| (p.name().to_string(), Config::preset(p)))
        .collect();
    out.extend(
        reference::example_configs()
            .into_iter()
            .map(|(n, c)| (n.to_string(), c)),
    );
    out
}

#[test]
fn the_reference_has_every_key_of_every_configuration_and_no_other() {
    let mut union = BTreeSet::new();
    for (name, c) in configs() {
        c.validate()
            .unwrap_or_else(|e| panic!("the configuration `{name}` is valid: {e}"));
        // It reads back through the loader as itself (an optional table
        // such as `literature` is accepted on its preset).
        let back = Config::parse(&c.to_toml(), &name, Preset::Variational)
            .unwrap_or_else(|e| panic!("`{name}` reads back: {e}"));
        assert_eq!(back, c, "`{name}` reads back as itself");
        for (k, _) in reference::leaves(&reference::tree(&c)) {
            union.insert(k);
        }
    }
    let listed: BTreeSet<String> = KEYS.iter().map(|k| k.key.to_string()).collect();
    assert_eq!(listed.len(), KEYS.len(), "a key listed twice");
    let missing: Vec<&String> = union.difference(&listed).collect();
    let stale: Vec<&String> = listed.difference(&union).collect();
    assert!(
        missing.is_empty(),
        "keys without a reference entry (src/config/reference.rs): {missing:?}"
    );
    assert!(
        stale.is_empty(),
        "reference entries no configuration has: {stale:?}"
    );
    // The examples' surgery-v2 is the bench suite's.
    let v2 = reference::example_configs()
        .into_iter()
        .find(|(n, _)| *n == "surgery-v2")
        .unwrap()
        .1;
    assert_eq!(v2, neuroretract::bench::Suite::SurgeryV2.config());
    // Every unit is written.
    for k in KEYS {
        assert!(!k.unit.is_empty() && !k.description.is_empty(), "{}", k.key);
    }
}

#[test]
fn the_configuration_reference_in_the_docs_is_generated_from_the_code() {
    let generated = reference::markdown();
    if crate::common::generated_section(
        "docs/configuration.md",
        "config-reference",
        &generated,
        "config_reference::",
    ) {
        return;
    }
    // One row per key, each preset a column.
    for k in KEYS {
        assert!(generated.contains(&format!("| `{}` |", k.key)), "{}", k.key);
    }
    for p in Preset::ALL {
        assert!(generated.lines().next().unwrap().contains(p.name()));
    }
}

/// Whether `message` names `key` (not as part of a longer key).
fn names(message: &str, key: &str) -> bool {
    message.match_indices(key).any(|(i, _)| {
        let before = message[..i].chars().next_back();
        let after = message[i + key.len()..].chars().next();
        let ident = |c: Option<char>| c.is_some_and(|c| c.is_alphanumeric() || c == '_');
        !ident(before) && !ident(after) && before != Some('.') && after != Some('.')
    })
}

/// Set the dotted `key` of `table` to `value`, making tables on the way.
fn set(table: &mut toml::Table, key: &str, value: toml::Value) {
    let mut parts: Vec<&str> = key.split('.').collect();
    let last = parts.pop().unwrap();
    let mut t = table;
    for p in parts {
        t = t
            .entry(p)
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            .as_table_mut()
            .unwrap_or_else(|| panic!("{key}: {p} is not a table"));
    }
    t.insert(last.to_string(), value);
}

fn toml_value(text: &str) -> toml::Value {
    let t: toml::Table = format!("v = {text}").parse().unwrap();
    t["v"].clone()
}

/// The first configuration holding `key`, as a TOML tree.
fn base_for(key: &Key, configs: &[(String, Config)]) -> (String, toml::Table, toml::Value) {
    let trees: Vec<(String, toml::Table)> = configs
        .iter()
        .map(|(n, c)| (n.clone(), reference::tree(c)))
        .collect();
    base_in(key, &trees)
}

/// The first of `trees` holding `key`: its name, the tree and the value.
fn base_in(key: &Key, trees: &[(String, toml::Table)]) -> (String, toml::Table, toml::Value) {
    for (name, tree) in trees {
        if let Some((_, v)) = reference::leaves(tree)
            .into_iter()
            .find(|(k, _)| k == key.key)
        {
            return (name.clone(), tree.clone(), v);
        }
    }
    panic!("no configuration has {}", key.key)
}

/// Values of a number in `i` just outside it (each finite end, NaN and the
/// infinities), and values at or just inside its ends (or far out on an
/// unbounded side).
fn probes(i: Interval) -> (Vec<f64>, Vec<f64>) {
    let mut refused = vec![f64::NAN, f64::INFINITY, f64::NEG_INFINITY];
    let mut accepted = Vec::new();
    match i.lo {
        None => accepted.push(-1e9),
        Some(End::Closed(a)) => {
            refused.push(a.next_down());
            accepted.push(a);
        }
        Some(End::Open(a)) => {
            refused.push(a);
            accepted.push(a.next_up());
        }
    }
    match i.hi {
        None => accepted.push(1e9),
        Some(End::Closed(b)) => {
            refused.push(b.next_up());
            accepted.push(b);
        }
        Some(End::Open(b)) => {
            refused.push(b);
            accepted.push(b.next_down());
        }
    }
    for v in &accepted {
        assert!(i.contains(*v), "probe {v} inside {i:?}");
    }
    for v in &refused {
        assert!(!i.contains(*v), "probe {v} outside {i:?}");
    }
    (refused, accepted)
}

fn float(v: f64) -> toml::Value {
    toml::Value::Float(v)
}

fn floats(v: &[f64]) -> toml::Value {
    toml::Value::Array(v.iter().map(|&x| float(x)).collect())
}

fn numbers(v: &toml::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_float().or(x.as_integer().map(|i| i as f64)).unwrap())
        .collect()
}

/// The values a key is probed with: (refused, accepted).
fn cases(key: &Key, default: &toml::Value) -> (Vec<toml::Value>, Vec<toml::Value>) {
    match key.range {
        Range::Number(i) => {
            let (r, a) = probes(i);
            (
                r.into_iter().map(float).collect(),
                a.into_iter().map(float).collect(),
            )
        }
        Range::NonZero => (
            vec![
                float(0.0),
                float(f64::NAN),
                float(f64::INFINITY),
                float(f64::NEG_INFINITY),
            ],
            vec![float(0.0f64.next_up()), float(0.0f64.next_down())],
        ),
        Range::Integer { min, max } => (
            [min.checked_sub(1), max.checked_add(1)]
                .into_iter()
                .flatten()
                .map(toml::Value::Integer)
                .collect(),
            vec![toml::Value::Integer(min), toml::Value::Integer(max)],
        ),
        Range::IntegerList { min, max } => {
            let list = |v: i64| toml::Value::Array(vec![toml::Value::Integer(v)]);
            (
                [min.checked_sub(1), max.checked_add(1)]
                    .into_iter()
                    .flatten()
                    .map(list)
                    .collect(),
                vec![list(min), list(max), toml::Value::Array(Vec::new())],
            )
        }
        Range::ListOrEmpty(i) => {
            let (r, a) = probes(i);
            let list = |v: f64| floats(&[v]);
            let mut accepted: Vec<toml::Value> = a.into_iter().map(list).collect();
            accepted.push(toml::Value::Array(Vec::new()));
            (r.into_iter().map(list).collect(), accepted)
        }
        Range::Pair {
            first,
            second,
            ordered,
        } => {
            let d = numbers(default);
            let (mut refused, mut accepted) = (Vec::new(), Vec::new());
            for (idx, i) in [(0, first), (1, second)] {
                let (r, a) = probes(i);
                let pair = |v: f64| {
                    let mut p = d.clone();
                    p[idx] = v;
                    if ordered && !v.is_nan() {
                        // Keep the order unless `v` itself breaks it.
                        if idx == 0 {
                            p[1] = p[1].max(v);
                        } else {
                            p[0] = p[0].min(v);
                        }
                    }
                    floats(&p)
                };
                refused.extend(r.into_iter().map(pair));
                accepted.extend(a.into_iter().map(pair));
            }
            if ordered {
                let [a, b] = [d[0], d[1]];
                let swapped = if a < b {
                    [b, a]
                } else {
                    [a, a - (0.1 * a.abs()).max(1e-9)]
                };
                refused.push(floats(&swapped));
            }
            (refused, accepted)
        }
        Range::List(i) => {
            let d = numbers(default);
            let (r, a) = probes(i);
            let list = |v: f64| {
                let mut l = d.clone();
                l[0] = v;
                floats(&l)
            };
            let mut refused: Vec<toml::Value> = r.into_iter().map(list).collect();
            refused.push(toml::Value::Array(Vec::new()));
            (refused, a.into_iter().map(list).collect())
        }
        Range::OneOf(_) => (vec![toml::Value::String("no_such_value".into())], vec![]),
        Range::ListOf(_) => (
            vec![toml::Value::Array(vec![toml::Value::String(
                "no_such_value".into(),
            )])],
            vec![toml::Value::Array(Vec::new())],
        ),
        Range::StepOf { period_s, steps } => {
            let (lo, hi) = (f64::from(steps.0), f64::from(steps.1));
            let refused = [
                period_s / (lo - 1.0),
                period_s / (hi + 1.0),
                period_s / (lo + 0.5),
                0.0,
                -period_s / lo,
                f64::NAN,
                f64::INFINITY,
            ];
            let accepted: Vec<f64> = (steps.0..=steps.1)
                .map(|n| period_s / f64::from(n))
                .collect();
            (
                refused.into_iter().map(float).collect(),
                accepted.into_iter().map(float).collect(),
            )
        }
        Range::CsvFile => (
            vec![toml::Value::String("/nonexistent/force_table.csv".into())],
            vec![],
        ),
        Range::Bool | Range::Unchecked => (vec![], vec![]),
    }
}

/// The names an enum's refusal lists after "expected".
fn listed_names(message: &str) -> BTreeSet<String> {
    let tail = &message[message.find("expected").expect("a list of names") + 8..];
    tail.split(|c: char| !(c.is_alphanumeric() || c == '_' || c == '-'))
        .filter(|s| !s.is_empty() && !["one", "of", "or"].contains(s))
        .map(str::to_string)
        .collect()
}

/// Every key of `keys` probed through `load` (a whole TOML tree to a
/// result) on the first of `trees` that holds it: (disagreements, ends
/// refused by a rule tying the key to another, probes).
fn probe_keys(
    keys: &[Key],
    trees: &[(String, toml::Table)],
    load: &dyn Fn(&toml::Table) -> Result<(), String>,
) -> (Vec<String>, Vec<String>, usize) {
    let mut wrong = Vec::new();
    let mut cross = Vec::new();
    let mut probed = 0;
    for key in keys {
        let (name, mut base, default) = base_in(key, trees);
        for (k, v) in key.when {
            set(&mut base, k, toml_value(v));
        }
        let load = |value: &toml::Value| {
            let mut t = base.clone();
            set(&mut t, key.key, value.clone());
            load(&t)
        };
        // The base (with the `when` keys) is itself accepted.
        if let Err(e) = load(&default) {
            wrong.push(format!(
                "{} on {name}: the default is refused: {e}",
                key.key
            ));
            continue;
        }
        let (refused, accepted) = cases(key, &default);
        for v in &refused {
            probed += 1;
            match load(v) {
                Ok(_) => wrong.push(format!("{} = {v} on {name}: accepted", key.key)),
                Err(m) => {
                    if !names(&m, key.key) {
                        wrong.push(format!(
                            "{} = {v} on {name}: refused without naming the key: {m}",
                            key.key
                        ));
                    }
                    if let Range::OneOf(values) | Range::ListOf(values) = key.range {
                        let listed = listed_names(&m);
                        let ours: BTreeSet<String> = values.iter().map(|s| s.to_string()).collect();
                        // `task.reward`'s other values are tables.
                        let agree = if key.key == "task.reward" {
                            ours.is_subset(&listed)
                        } else {
                            ours == listed
                        };
                        if !agree {
                            wrong.push(format!(
                                "{}: the reference lists {ours:?}, the loader {listed:?}",
                                key.key
                            ));
                        }
                    }
                }
            }
        }
        for v in &accepted {
            probed += 1;
            if let Err(e) = load(v) {
                let line = format!("{} = {v} on {name}: refused: {e}", key.key);
                if key.also.is_empty() {
                    wrong.push(line);
                } else {
                    // Another key's rule (`also`) may refuse an end.
                    cross.push(line);
                }
            }
        }
    }
    (wrong, cross, probed)
}

#[test]
fn every_range_in_the_reference_is_the_loaders() {
    let trees: Vec<(String, toml::Table)> = configs()
        .iter()
        .map(|(n, c)| (n.clone(), reference::tree(c)))
        .collect();
    let load = |t: &toml::Table| {
        Config::parse(
            &toml::to_string(t).unwrap(),
            "probe.toml",
            Preset::Variational,
        )
        .map(|_| ())
        .map_err(|e| e.to_string())
    };
    let (wrong, cross, probed) = probe_keys(KEYS, &trees, &load);
    eprintln!(
        "{probed} probes; ends refused by a rule tying the key to another:\n{}",
        cross.join("\n")
    );
    assert!(
        wrong.is_empty(),
        "the reference and the loader disagree:\n{}",
        wrong.join("\n")
    );
    assert!(probed > 300, "{probed} probes");
}

/// Every preset's training settings, then the examples, as trees under
/// `train`.
fn train_trees() -> Vec<(String, toml::Table)> {
    let mut out: Vec<(String, toml::Table)> = Preset::ALL
        .iter()
        .map(|&p| {
            (
                p.name().to_string(),
                train_reference::tree(&TrainConfig::preset(p)),
            )
        })
        .collect();
    out.extend(
        train_reference::example_configs()
            .into_iter()
            .map(|(n, c)| (n.to_string(), train_reference::tree(&c))),
    );
    out
}

#[test]
fn the_train_reference_has_every_key_of_every_training_configuration_and_no_other() {
    for (name, c) in train_reference::example_configs() {
        c.validate()
            .unwrap_or_else(|e| panic!("the example `{name}` is valid: {e}"));
    }
    let mut union = BTreeSet::new();
    for (_, t) in train_trees() {
        for (k, _) in reference::leaves(&t) {
            union.insert(k);
        }
    }
    let keys = train_reference::keys();
    let listed: BTreeSet<String> = keys.iter().map(|k| k.key.to_string()).collect();
    assert_eq!(listed.len(), keys.len(), "a key listed twice");
    let missing: Vec<&String> = union.difference(&listed).collect();
    let stale: Vec<&String> = listed.difference(&union).collect();
    assert!(
        missing.is_empty(),
        "[train] keys without a reference entry (src/train/reference.rs): {missing:?}"
    );
    assert!(
        stale.is_empty(),
        "[train] reference entries no configuration has: {stale:?}"
    );
    for k in &keys {
        assert!(!k.unit.is_empty() && !k.description.is_empty(), "{}", k.key);
    }
}

#[test]
fn every_train_range_in_the_reference_is_the_loaders() {
    // The loader `train` runs: the file's `[train]` patched onto the
    // preset's settings, then validated.
    let load = |t: &toml::Table| {
        let user = t["train"].as_table().expect("a [train] table");
        neuroretract::run::resolve::train_config_with(Preset::Variational, user, "probe.toml")
            .and_then(|c| c.validate())
            .map_err(|e| e.to_string())
    };
    let (wrong, cross, probed) = probe_keys(&train_reference::keys(), &train_trees(), &load);
    eprintln!(
        "{probed} probes; ends refused by a rule tying the key to another:\n{}",
        cross.join("\n")
    );
    assert!(
        wrong.is_empty(),
        "the [train] reference and the loader disagree:\n{}",
        wrong.join("\n")
    );
    assert!(probed > 150, "{probed} probes");
}

#[test]
fn the_train_reference_in_the_docs_is_generated_from_the_code() {
    let generated = train_reference::markdown();
    if crate::common::generated_section(
        "docs/configuration.md",
        "train-reference",
        &generated,
        "config_reference::",
    ) {
        return;
    }
    for k in train_reference::keys() {
        assert!(generated.contains(&format!("| `{}` |", k.key)), "{}", k.key);
    }
}

#[test]
fn a_when_condition_is_what_turns_the_check_on() {
    // Without its condition a conditional key is not checked: the
    // reference's `when` is the truth, not a precaution.
    let configs = configs();
    for key in KEYS.iter().filter(|k| !k.when.is_empty()) {
        let (name, base, default) = base_for(key, &configs);
        let off: Vec<(&str, toml::Value)> = key
            .when
            .iter()
            .filter_map(|(k, v)| {
                let other = match *v {
                    "true" => "false",
                    "\"custom\"" => "\"miller_chinzei2002\"",
                    "\"ogden\"" => "\"table\"",
                    "\"table\"" => "\"ogden\"",
                    _ => return None,
                };
                Some((*k, toml_value(other)))
            })
            .collect();
        let (refused, _) = cases(key, &default);
        let Some(bad) = refused.first() else { continue };
        let mut t = base.clone();
        for (k, v) in &off {
            set(&mut t, k, v.clone());
        }
        set(&mut t, key.key, bad.clone());
        // Any of the conditions off: at least the first one.
        let r = Config::parse(
            &toml::to_string(&t).unwrap(),
            "probe.toml",
            Preset::Variational,
        );
        if let Err(e) = r {
            assert!(
                !names(&e.to_string(), key.key),
                "{} = {bad} on {name} is checked without its condition: {e}",
                key.key
            );
        }
    }
}

#[test]
fn a_written_configuration_names_no_path_of_this_machine_for_the_packaged_table() {
    // The paper preset reads the project's own force table. Its written
    // form (a run's `config.toml`, a checkpoint's header) leaves the
    // packaged path out, and reads back through this build's copy.
    let c = Config::preset(Preset::Paper);
    assert_eq!(c.tissue.law, neuroretract::config::LawKind::Table);
    let text = c.to_toml();
    assert!(!text.contains("table_csv"), "{text}");
    assert!(!text.contains(env!("CARGO_MANIFEST_DIR")), "{text}");
    let back = Config::parse(&text, "paper.toml", Preset::Variational).unwrap();
    assert_eq!(back, c);
    // A table of one's own keeps its path: the run's record of what it read.
    let mut own = c.clone();
    own.tissue.table_csv = "/data/own_table.csv".into();
    assert!(own
        .to_toml()
        .contains("table_csv = \"/data/own_table.csv\""));
}
