//! Fuzz test of the URDF loader: thousands of single edits of the shipped arm
//! (each number replaced with NaN, +-inf, a negative, 0, 1e30 or 1e-30; each
//! line dropped or duplicated) go through what `urdf-info` and an arm
//! episode do: parse and validate, build the rapier world and solve the start
//! pose, evaluate the chain, step the blade. None may panic or hang: each
//! fails with an error or runs, within a few seconds. A sample goes through
//! the real binary, which must exit 0 or 2, never 101.

use crate::common;

use std::path::Path;
use std::time::Duration;

use neuroretract::arm::{ArmError, ArmModel, ArmParams, ArmWorld, NoTissue, DEFAULT_URDF};

/// A case must return within this (the slowest clean one takes well under 1 s).
const CASE_TIMEOUT: Duration = Duration::from_secs(10);

const REPLACEMENTS: [&str; 8] = ["NaN", "inf", "-inf", "-1", "0", "1e30", "-1e30", "1e-30"];

/// Byte ranges of every number inside an attribute value.
fn number_spans(text: &str) -> Vec<(usize, usize)> {
    let b = text.as_bytes();
    let mut spans = Vec::new();
    let mut i = 0;
    while i + 1 < b.len() {
        if b[i] == b'=' && b[i + 1] == b'"' {
            let start = i + 2;
            let Some(len) = text[start..].find('"') else {
                break;
            };
            let end = start + len;
            let mut k = start;
            while k < end {
                while k < end && b[k] == b' ' {
                    k += 1;
                }
                let t0 = k;
                while k < end && b[k] != b' ' {
                    k += 1;
                }
                if t0 < k && text[t0..k].parse::<f64>().is_ok() {
                    spans.push((t0, k));
                }
            }
            i = end + 1;
        } else {
            i += 1;
        }
    }
    spans
}

/// Every single-edit mutation of `text`, with a label.
fn mutations(text: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    for (a, b) in number_spans(text) {
        for r in REPLACEMENTS {
            let mutated = format!("{}{}{}", &text[..a], r, &text[b..]);
            out.push((format!("byte {a}: `{}` -> `{r}`", &text[a..b]), mutated));
        }
    }
    let lines: Vec<&str> = text.lines().collect();
    for k in 0..lines.len() {
        if lines[k].trim().is_empty() {
            continue;
        }
        let mut dropped = lines.clone();
        dropped.remove(k);
        out.push((format!("line {} dropped", k + 1), dropped.join("\n")));
        let mut doubled = lines.clone();
        doubled.insert(k, lines[k]);
        out.push((format!("line {} duplicated", k + 1), doubled.join("\n")));
    }
    out
}

#[derive(Debug)]
enum Outcome {
    /// Rejected at load.
    Rejected,
    /// The world failed to build (start pose, loader) with this error.
    WorldError(String),
    /// Loaded, built and stepped; every sensed number finite.
    Ran,
    /// Stepped, but a sensed number is not finite.
    NonFinite(String),
}

/// What `urdf-info` does (load, start pose, chain), then 5 control steps.
fn run_case(text: &str) -> Outcome {
    let model = match ArmModel::from_urdf_str(text, Path::new("mutated.urdf")) {
        Ok(m) => m,
        Err(_) => return Outcome::Rejected,
    };
    let mut world = match ArmWorld::new(model.clone(), ArmParams::default()) {
        Ok(w) => w,
        Err(e) => return Outcome::WorldError(e.to_string()),
    };
    let q = world.start_joints_rad().to_vec();
    let st = model.chain.evaluate(&q);
    if !st
        .tool_link_pose
        .translation
        .vector
        .iter()
        .all(|v| v.is_finite())
    {
        return Outcome::NonFinite(format!("tool pose {:?}", st.tool_link_pose));
    }
    for _ in 0..5 {
        let s = world.step_blade_velocity(0.002, &mut NoTissue);
        if !(s.x_true_m.is_finite() && s.force_n.is_finite()) {
            return Outcome::NonFinite(format!("{s:?}"));
        }
    }
    Outcome::Ran
}

#[test]
fn sampled_mutations_of_the_shipped_urdf_never_panic_or_hang() {
    // 150 of the acceptance tier's mutations, drawn by a fixed seed.
    fuzz_the_shipped_urdf(Some(150));
}

#[test]
#[ignore = "acceptance tier: every mutation (over 1000, about 40 s)"]
fn every_mutation_of_the_shipped_urdf_never_panics_or_hangs() {
    fuzz_the_shipped_urdf(None);
}

/// Loads and steps mutations of the shipped URDF (`sample` of them, or
/// all): none panics, hangs or runs to a non-finite state, and the fuzzer
/// both breaks the file and leaves it usable (over a tenth of each).
fn fuzz_the_shipped_urdf(sample: Option<usize>) {
    let all = mutations(DEFAULT_URDF);
    assert!(all.len() >= 1000, "only {} mutations", all.len());
    let cases = common::sample(all, sample, 11);
    let (mut rejected, mut world_err, mut ran) = (0, 0, 0);
    let mut failures = Vec::new();
    let mut world_examples = Vec::new();
    for (label, text) in &cases {
        match common::guarded(CASE_TIMEOUT, {
            let text = text.clone();
            move || run_case(&text)
        }) {
            Ok((o, _)) => match o {
                Outcome::Rejected => rejected += 1,
                Outcome::WorldError(e) => {
                    world_err += 1;
                    if world_examples.len() < 3 {
                        world_examples.push(format!("{label}: {e}"));
                    }
                }
                Outcome::Ran => ran += 1,
                Outcome::NonFinite(what) => failures.push(format!("{label}: ran to {what}")),
            },
            Err(why) => failures.push(format!("{label}: {why}")),
        }
    }
    assert!(
        failures.is_empty(),
        "{} failures:\n{}",
        failures.len(),
        failures.join("\n")
    );
    // The fuzzer is not vacuous: it both breaks the file and leaves it usable.
    let tenth = cases.len() / 10;
    assert!(
        rejected > tenth && ran > tenth,
        "of {}: rejected {rejected}, refused by the world {world_err} ({world_examples:?}), ran {ran}",
        cases.len()
    );
}

#[test]
fn non_finite_numbers_are_errors_naming_link_element_and_attribute() {
    let nan_origin = DEFAULT_URDF.replacen(
        r#"<origin xyz="0 0 0.05" rpy="0 0 0"/>"#,
        r#"<origin xyz="0 NaN 0.05" rpy="0 0 0"/>"#,
        1,
    );
    let e = ArmModel::from_urdf_str(&nan_origin, Path::new("bad.urdf")).expect_err("NaN origin");
    let msg = e.to_string();
    assert!(matches!(e, ArmError::BadNumber { .. }), "{msg}");
    for part in [
        "bad.urdf",
        "link `base_link`",
        "<inertial><origin>",
        "xyz[1]",
        "NaN",
    ] {
        assert!(msg.contains(part), "`{part}` missing from: {msg}");
    }
    // A non-finite joint axis (it used to make the inverse kinematics spin).
    let first_axis = DEFAULT_URDF
        .find("<axis xyz=\"")
        .expect("the arm has an axis");
    let value_at = first_axis + "<axis xyz=\"".len();
    let end = value_at + DEFAULT_URDF[value_at..].find('"').unwrap();
    let inf_axis = format!(
        "{}0 0 inf{}",
        &DEFAULT_URDF[..value_at],
        &DEFAULT_URDF[end..]
    );
    let msg = ArmModel::from_urdf_str(&inf_axis, Path::new("bad.urdf"))
        .expect_err("inf axis")
        .to_string();
    for part in ["joint `", "<axis>", "xyz[2]", "inf", "finite"] {
        assert!(msg.contains(part), "`{part}` missing from: {msg}");
    }
    // An absurd mass.
    let heavy = DEFAULT_URDF.replacen(r#"<mass value="5.0"/>"#, r#"<mass value="1e30"/>"#, 1);
    let msg = ArmModel::from_urdf_str(&heavy, Path::new("bad.urdf"))
        .expect_err("1e30 kg")
        .to_string();
    assert!(
        msg.contains("<mass>") && msg.contains("value") && msg.contains("1e30"),
        "{msg}"
    );
}

#[test]
fn the_binary_exits_2_on_mutated_urdfs_never_101() {
    let dir = tempfile::tempdir().unwrap();
    let cases = mutations(DEFAULT_URDF);
    // Every 40th case: numbers and line edits alike.
    let mut clean_runs = 0;
    for (k, (label, text)) in cases.iter().enumerate().step_by(40) {
        let path = dir.path().join(format!("case{k}.urdf"));
        std::fs::write(&path, text).unwrap();
        let p = path.to_str().unwrap();
        let (code, _, err) = common::neuroretract(&["urdf-info", p, "--json"]);
        assert!(
            code == 0 || code == 2,
            "{label}: urdf-info exit {code}: {err}"
        );
        if code == 2 {
            assert!(err.contains(p), "{label}: the error names the file: {err}");
        } else {
            clean_runs += 1;
        }
    }
    assert!(clean_runs > 0);
}
