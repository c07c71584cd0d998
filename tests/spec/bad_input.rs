//! Bad input at the command line, table-driven: a URDF, a checkpoint, an
//! output folder. Each case exits with code 2, names the file, field and
//! value, never panics, and leaves what was there untouched.

use crate::common;
use common::{assert_bad_input, neuroretract, write_file};
use std::path::Path;

use neuroretract::arm::DEFAULT_URDF;

fn s(v: &[&str]) -> Vec<String> {
    v.iter().map(|x| x.to_string()).collect()
}

#[test]
fn bad_urdf_files_are_named_with_the_link_or_joint() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let missing = d.join("missing.urdf").display().to_string();
    let malformed = write_file(
        d,
        "malformed.urdf",
        "<robot name=\"x\"><link name=\"a\"></robot>",
    );
    let no_blade = write_file(
        d,
        "no_blade.urdf",
        &DEFAULT_URDF.replace("\"blade\"", "\"spatula\""),
    );
    // The first moving link's mass set to zero.
    let i = DEFAULT_URDF.find("<link name=\"shoulder_link\">").unwrap();
    let j = i + DEFAULT_URDF[i..].find("<mass value=\"").unwrap() + "<mass value=\"".len();
    let k = j + DEFAULT_URDF[j..].find('"').unwrap();
    let massless = write_file(
        d,
        "massless.urdf",
        &format!("{}0{}", &DEFAULT_URDF[..j], &DEFAULT_URDF[k..]),
    );
    // The first joint's limits swapped.
    let i = DEFAULT_URDF.find("<limit ").unwrap();
    let end = i + DEFAULT_URDF[i..].find("/>").unwrap();
    let limit = &DEFAULT_URDF[i..end];
    let lower = attr(limit, "lower");
    let upper = attr(limit, "upper");
    let swapped = limit
        .replace(&format!("lower=\"{lower}\""), "lower=\"@U@\"")
        .replace(&format!("upper=\"{upper}\""), &format!("upper=\"{lower}\""))
        .replace("@U@", &upper);
    let inverted = write_file(
        d,
        "inverted.urdf",
        &format!("{}{}{}", &DEFAULT_URDF[..i], swapped, &DEFAULT_URDF[end..]),
    );
    let mut cases = Vec::new();
    for (file, needles) in [
        (missing.clone(), vec![missing.clone()]),
        (
            malformed.clone(),
            vec![malformed.clone(), "malformed".into()],
        ),
        (no_blade.clone(), vec![no_blade.clone(), "blade".into()]),
        (
            massless.clone(),
            vec![massless.clone(), "shoulder_link".into(), "mass".into()],
        ),
        (
            inverted.clone(),
            vec![inverted.clone(), "inverted limits".into(), upper.clone()],
        ),
    ] {
        cases.push((s(&["urdf-info", &file]), needles.clone()));
        cases.push((s(&["eval", "--env", "arm", "--urdf", &file]), needles));
    }
    assert_bad_input(&cases);
}

fn attr(tag: &str, name: &str) -> String {
    let key = format!("{name}=\"");
    let i = tag.find(&key).unwrap() + key.len();
    let j = i + tag[i..].find('"').unwrap();
    tag[i..j].to_string()
}

/// A one-episode run of `preset` into `out` (a valid checkpoint to spoil).
fn train_one_episode(preset: &str, out: &str) {
    let (code, _, err) = neuroretract(&[
        "train",
        "--preset",
        preset,
        "--max-episodes",
        "1",
        "--out",
        out,
    ]);
    assert_eq!(code, 0, "{err}");
}

#[test]
fn bad_checkpoints_and_output_folders_exit_2_and_change_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let run = d.join("run");
    let run_s = run.display().to_string();
    train_one_episode("variational", &run_s);
    let agent = run.join("agent.safetensors");
    let before = std::fs::read(&agent).unwrap();
    let summary_before = std::fs::read(run.join("summary.json")).unwrap();

    // A truncated copy, a file that is not safetensors at all, and a
    // checkpoint of another preset's architecture.
    let truncated = d.join("truncated.safetensors");
    std::fs::write(&truncated, &before[..before.len() / 2]).unwrap();
    let garbage = write_file(d, "garbage.safetensors", "not a checkpoint");
    let paper = d.join("paper");
    let paper_s = paper.display().to_string();
    train_one_episode("paper", &paper_s);
    let goal_cfg = write_file(d, "goal.toml", "preset = \"goal\"\n");
    // A file where the output folder should be.
    let a_file = write_file(d, "a_file", "");
    let truncated_s = truncated.display().to_string();
    let resumed_out = d.join("resumed").display().to_string();
    assert_bad_input(&[
        (
            s(&["eval", "--controller", "agent", "--agent", &truncated_s]),
            vec![truncated_s.clone()],
        ),
        (
            s(&["eval", "--controller", "agent", "--agent", &garbage]),
            vec![garbage.clone()],
        ),
        (s(&["eval", "--controller", "agent"]), s(&["--agent"])),
        (
            // A paper agent asked for another preset: refused, naming both.
            s(&[
                "eval",
                "--preset",
                "goal",
                "--controller",
                "agent",
                "--agent",
                &paper_s,
            ]),
            s(&["--preset", "goal", "paper"]),
        ),
        (
            // The paper actor sees 2 features; the goal task gives 3.
            s(&[
                "eval",
                "--config",
                &goal_cfg,
                "--controller",
                "agent",
                "--agent",
                &paper_s,
            ]),
            s(&["actor input", "2", "3"]),
        ),
        (
            // Resuming a variational run from the paper's networks.
            s(&[
                "train",
                "--preset",
                "variational",
                "--resume",
                &paper_s,
                "--out",
                &resumed_out,
            ]),
            s(&["paper", "agent.safetensors"]),
        ),
        (
            // An existing run is never overwritten without --force.
            s(&[
                "train",
                "--preset",
                "variational",
                "--max-episodes",
                "1",
                "--out",
                &run_s,
            ]),
            vec![run_s.clone(), "--force".into()],
        ),
        (
            s(&[
                "train",
                "--max-episodes",
                "1",
                "--out",
                &format!("{a_file}/run"),
            ]),
            vec![a_file.clone()],
        ),
    ]);
    assert_eq!(std::fs::read(&agent).unwrap(), before, "agent untouched");
    assert_eq!(
        std::fs::read(run.join("summary.json")).unwrap(),
        summary_before,
        "summary untouched"
    );
    assert!(
        !Path::new(&resumed_out).exists(),
        "a failed resume creates nothing"
    );
}

/// Every numeric option, given a value out of its range (zero, negative,
/// NaN, infinite, huge), exits 2 naming the option; none panics or starts
/// work it cannot bound.
#[test]
fn every_numeric_option_out_of_range_is_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let tilt = write_file(
        d,
        "tilt.toml",
        "preset = \"variational\"\n[task.tilt]\nmax_rad = 0.1\n",
    );
    let sweep_file = write_file(d, "sweep.toml", "preset = \"variational\"\nseeds = [0]\n");
    let sweep = d.join("sweep").display().to_string();
    let (code, _, err) = common::neuroretract(&["sweep", "plan", &sweep_file, "--out", &sweep]);
    assert_eq!(code, 0, "{err}");
    let out = d.join("out").display().to_string();
    let bad_reals = ["NaN", "inf", "-inf", "0", "-0.5", "1e308"];
    let mut cases: Vec<(Vec<String>, Vec<String>)> = Vec::new();
    for v in bad_reals {
        let flag = |f: &str| format!("{f}={v}");
        cases.push((s(&["eval", &flag("--x-desired")]), s(&["--x-desired"])));
        cases.push((
            s(&["train", &flag("--x-desired"), "--out", &out]),
            s(&["--x-desired"]),
        ));
        cases.push((
            s(&["eval", "--controller", "constant", &flag("--speed")]),
            s(&["--speed"]),
        ));
        cases.push((s(&["tissue", "relax", &flag("--x")]), s(&["--x"])));
        if v != "0" && v != "1e308" {
            // A gain of 0 (no evening) and a large one are in range.
            cases.push((
                s(&["eval", "--config", &tilt, &flag("--tilt-gain")]),
                s(&["--tilt-gain"]),
            ));
        }
    }
    for v in ["0", "10001", "100000000000"] {
        cases.push((s(&["eval", "--episodes", v]), s(&["--episodes", v])));
    }
    for v in ["0", "9", "20001"] {
        cases.push((s(&["optimum", "--cells", v]), s(&["--cells", v])));
    }
    cases.push((
        s(&["train", "--max-episodes", "0", "--out", &out]),
        s(&["max_episodes", "0"]),
    ));
    cases.push((
        s(&["sweep", "run", &sweep, "--workers", "0"]),
        s(&["--workers"]),
    ));
    cases.push((
        s(&["sweep", "run", &sweep, "--index", "7"]),
        s(&["--index", "7"]),
    ));
    for (flag, values) in [
        ("--cpus", ["0", "1025"].as_slice()),
        ("--mem-mb", ["0", "63", "16777217"].as_slice()),
        ("--time-min", ["0", "525601"].as_slice()),
    ] {
        for v in values {
            cases.push((
                s(&["sweep", "slurm", &sweep, "--no-submit", flag, v]),
                s(&[flag, v]),
            ));
        }
    }
    cases.push((
        s(&["urdf-info", "--joints", "NaN,0,0,0,0,0"]),
        s(&["--joints"]),
    ));
    assert_bad_input(&cases);
    assert!(
        !Path::new(&sweep).join("slurm.sh").exists(),
        "no script is written for refused resources"
    );
    assert!(
        !Path::new(&out).exists(),
        "no run folder for a refused train"
    );
}

/// An option that does not apply to the chosen controller, environment or
/// task is refused by name instead of being ignored.
#[test]
fn an_option_that_does_not_apply_is_refused_by_name() {
    let urdf = "urdf/retractor_arm.urdf";
    assert_bad_input(&[
        (
            s(&["eval", "--preset", "surgery", "--dp-gap"]),
            s(&["--dp-gap", "surgery"]),
        ),
        (
            s(&["eval", "--preset", "clinical", "--dp-gap"]),
            s(&["--dp-gap", "clinical"]),
        ),
        (s(&["eval", "--urdf", urdf]), s(&["--urdf", "--env arm"])),
        (
            s(&["eval", "--speed", "0.01"]),
            s(&["--speed", "--controller constant"]),
        ),
        (
            s(&["eval", "--tilt-gain", "1"]),
            s(&["--tilt-gain", "task.tilt"]),
        ),
        (
            s(&["train", "--urdf", urdf, "--out", "/nonexistent/x"]),
            s(&["--urdf", "--env arm"]),
        ),
        (
            s(&["optimum", "--preset", "variational", "--seed", "3"]),
            s(&["--seed", "surgery"]),
        ),
        (
            s(&["optimum", "--preset", "clinical", "--cells", "100"]),
            s(&["--cells", "clinical"]),
        ),
        (
            s(&["optimum", "--preset", "clinical", "--seed", "1"]),
            s(&["--seed", "clinical"]),
        ),
    ]);
}

/// Work is counted before it is built: a sweep whose grid multiplies to
/// more jobs than `--max-jobs` is refused at once, naming the count and its
/// factors, without a folder; raising the cap plans it.
#[test]
fn a_sweep_grid_is_counted_before_it_is_built() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let values: Vec<String> = (0..1000)
        .map(|i| format!("{}", 0.001 + i as f64 * 1e-6))
        .collect();
    let seeds: Vec<String> = (0..1000).map(|i| i.to_string()).collect();
    let file = write_file(
        d,
        "huge.toml",
        &format!(
            "preset = \"variational\"\nseeds = [{}]\n[grid]\n\"train.agent.tau\" = [{}]\n\"train.agent.gamma\" = [{}]\n",
            seeds.join(", "),
            values.join(", "),
            values
                .iter()
                .map(|v| format!("0.9{}", &v[2..]))
                .collect::<Vec<_>>()
                .join(", ")
        ),
    );
    let out = d.join("sweep").display().to_string();
    let (code, _, err) = common::guarded(std::time::Duration::from_secs(60), {
        let (file, out) = (file.clone(), out.clone());
        move || common::neuroretract(&["sweep", "plan", &file, "--out", &out])
    })
    .expect("answers at once")
    .0;
    assert_eq!(code, 2, "{err}");
    for needle in ["--max-jobs", "1000000000 jobs", "1000 seeds", "huge.toml"] {
        assert!(err.contains(needle), "`{needle}` not in {err}");
    }
    assert!(!Path::new(&out).exists(), "nothing written");
    // Under the cap, a small grid plans; the cap is an option.
    let small = write_file(
        d,
        "small.toml",
        "preset = \"variational\"\nseeds = [0, 1, 2]\n[grid]\n\"train.agent.tau\" = [0.01, 0.02]\n",
    );
    let (code, _, err) =
        common::neuroretract(&["sweep", "plan", &small, "--out", &out, "--max-jobs", "5"]);
    assert_eq!(code, 2, "6 jobs over a cap of 5: {err}");
    assert!(err.contains("6 jobs"), "{err}");
    let (code, _, err) =
        common::neuroretract(&["sweep", "plan", &small, "--out", &out, "--max-jobs", "6"]);
    assert_eq!(code, 0, "{err}");
}

/// Every error names the file, the field and the value, in words.
#[test]
fn errors_name_the_file_the_field_and_the_value_once() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let range = write_file(
        d,
        "range.toml",
        "preset = \"surgery\"\n[task.clinical.surgery]\nduration_s = -10\n",
    );
    let length = write_file(
        d,
        "length.toml",
        "preset = \"surgery\"\n[task.clinical.surgery]\npause_s = []\n",
    );
    let train_range = write_file(d, "train.toml", "[train]\nreplay_capacity = 0\n");
    let unknown = write_file(d, "unknown.toml", "preset = \"nope\"\n");
    let missing = d.join("missing.toml").display().to_string();
    let missing_agent = d.join("no_run").display().to_string();
    assert_bad_input(&[
        (
            s(&["eval", "--config", &range]),
            s(&[&range, "task.clinical.surgery.duration_s", "-10"]),
        ),
        (
            s(&["eval", "--config", &length]),
            s(&[&length, "task.clinical.surgery.pause_s", "length 0"]),
        ),
        (
            s(&["train", "--config", &train_range, "--out", "/nonexistent/x"]),
            s(&[&train_range, "replay_capacity", "0"]),
        ),
        (
            s(&["eval", "--config", &unknown]),
            s(&["nope", "surgery", "clinical-robust"]),
        ),
        (s(&["eval", "--config", &missing]), s(&[&missing])),
        (
            s(&["eval", "--agent", &missing_agent]),
            s(&[&missing_agent]),
        ),
    ]);
    // The operating system's reason is said once.
    for args in [
        vec!["eval", "--config", &missing],
        vec!["eval", "--agent", &missing_agent],
        vec!["urdf-info", &missing],
    ] {
        let (_, _, err) = neuroretract(&args);
        assert_eq!(err.matches("No such file").count(), 1, "{args:?}: {err}");
    }
    // Resuming onto another preset says what differs in words, not Rust's
    // debug text.
    let paper = d.join("paper");
    let paper_s = paper.display().to_string();
    train_one_episode("paper", &paper_s);
    let out = d.join("resumed").display().to_string();
    let (code, _, err) = neuroretract(&[
        "train", "--preset", "goal", "--resume", &paper_s, "--out", &out,
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("metadata") && !err.contains("Some(") && err.contains("another preset"),
        "{err}"
    );
}

/// `key = value` of the dotted path `path`, as a TOML file (its tables as
/// headers).
fn dotted_toml(path: &str, value: &str) -> String {
    let (table, key) = path.rsplit_once('.').unwrap();
    format!("preset = \"surgery\"\n[{table}]\n{key} = {value}\n")
}

#[test]
fn a_renamed_key_is_refused_by_a_message_that_names_the_new_one() {
    use neuroretract::config::{Config, RENAMED_KEYS};
    use neuroretract::task::Preset;
    let dir = tempfile::tempdir().unwrap();
    for (old, new) in RENAMED_KEYS {
        // The new key's value in a preset that has it (clinical-robust draws
        // the mean arterial pressure), as TOML.
        let preset_value = |preset: Preset| {
            let table = toml::Table::try_from(Config::preset(preset)).unwrap();
            new.split('.')
                .try_fold(toml::Value::Table(table), |v, k| v.get(k).cloned())
        };
        // An optional feature's key no preset sets (`[task.tilt]`,
        // `[task.shield]`): a value in its range, with the feature's
        // required key beside it.
        let (value, beside) = match *new {
            "task.tilt.max_rad" => (toml::Value::Float(0.05), ""),
            "task.tilt.surface_incline_rad" => (toml::Value::Float(0.02), "max_rad = 0.05\n"),
            "task.tilt.surface_incline_range_rad" => (
                toml::Value::Array(vec![toml::Value::Float(-0.02), toml::Value::Float(0.03)]),
                "max_rad = 0.05\n",
            ),
            "task.shield.peak_cell_m" => (toml::Value::Float(0.002), ""),
            _ => (
                preset_value(Preset::Surgery)
                    .or_else(|| preset_value(Preset::ClinicalRobust))
                    .unwrap_or_else(|| panic!("{new} in a preset")),
                "",
            ),
        };
        let value = &value.to_string();
        // The library: the old key is refused, naming both.
        let err = Config::parse(&dotted_toml(old, value), "renamed.toml", Preset::Surgery)
            .expect_err(old)
            .to_string();
        assert!(err.contains(old) && err.contains(new), "{old}: {err}");
        // The new key is read, and holds the value.
        let read = Config::parse(
            &format!("{}{beside}", dotted_toml(new, value)),
            "renamed.toml",
            Preset::Surgery,
        )
        .unwrap_or_else(|e| panic!("{new} = {value}: {e}"));
        let table = toml::Table::try_from(read).unwrap();
        let got = new
            .split('.')
            .try_fold(toml::Value::Table(table), |v, k| v.get(k).cloned())
            .unwrap_or_else(|| panic!("{new} read back"));
        assert_eq!(&got.to_string(), value, "{new}");
        // The command line: exit 2, the file, the old key and the new.
        let file = write_file(dir.path(), "renamed.toml", &dotted_toml(old, value));
        assert_bad_input(&[(
            s(&["eval", "--config", &file, "--json"]),
            vec![file.clone(), old.to_string(), new.to_string()],
        )]);
        // As a sweep's or Python's dotted override, too.
        let mut overrides = std::collections::BTreeMap::new();
        overrides.insert(old.to_string(), value.parse::<toml::Value>().unwrap());
        let err = neuroretract::run::Request::with_overrides(Preset::Surgery, &overrides, "grid")
            .resolve()
            .map(|_| ())
            .expect_err(old)
            .to_string();
        assert!(err.contains(new), "{old} as an override: {err}");
    }
}

#[test]
fn a_reader_that_goes_away_ends_the_command_quietly_never_a_panic() {
    // `neuroretract eval --json | head -c 10`, with the reader gone before
    // the first line: the print meets a closed pipe. Rust's `println!`
    // panics there unless SIGPIPE takes its default, which ends the command
    // as it ends `cat`.
    use std::os::unix::process::ExitStatusExt;
    use std::process::Stdio;
    for args in [
        &["eval", "--json"][..],
        &["bench", "seed", "--controller", "eq1", "--patients", "2"][..],
        &["--help"][..],
    ] {
        let mut child = common::bin()
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        drop(child.stdout.take());
        let out = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert_eq!(
            out.status.signal(),
            Some(SIGPIPE),
            "{args:?}: {:?} {err}",
            out.status
        );
    }
}

/// SIGPIPE's number on Linux and the BSDs.
const SIGPIPE: i32 = 13;
