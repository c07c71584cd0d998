//! The command line: JSON contracts and bad input (exit code 2, a message
//! naming the file, field and value, never a panic).

mod common;
use common::neuroretract;

#[test]
fn eval_prints_the_contract_json() {
    let (code, out, err) = neuroretract(&[
        "eval",
        "--env",
        "kinematic",
        "--preset",
        "variational",
        "--controller",
        "eq1",
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    for key in [
        "J",
        "J_eq1",
        "J_ratio",
        "x_end",
        "success",
        "peak_force_N",
        "peak_pressure_Pa",
        "steps",
        "wall_s",
    ] {
        assert!(v.get(key).is_some(), "missing {key} in {out}");
    }
    assert_eq!(v["J_ratio"], 1.0);
    assert_eq!(v["success"], true);
    assert_eq!(v["steps"], 200);
    assert!((v["x_end"].as_f64().unwrap() - 0.010).abs() < 1e-4);

    let (code, out, _) = neuroretract(&[
        "eval",
        "--controller",
        "constant",
        "--speed",
        "0.05",
        "--json",
    ]);
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(
        v["J_ratio"].as_f64().unwrap() > 1.2,
        "full speed then stop is far from optimal: {out}"
    );

    let (code, out, _) = neuroretract(&[
        "eval",
        "--preset",
        "goal",
        "--x-desired",
        "0.0125",
        "--json",
    ]);
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!((v["x_end"].as_f64().unwrap() - 0.0125).abs() < 1e-4);
}

#[test]
fn optimum_reports_eq1_within_half_a_percent() {
    let (code, out, err) = neuroretract(&["optimum", "--preset", "variational", "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let r = v["J_eq1_over_J_opt"].as_f64().unwrap();
    assert!((1.0..1.005).contains(&r), "{out}");
}

fn write(dir: &tempfile::TempDir, name: &str, text: &str) -> String {
    let p = dir.path().join(name);
    std::fs::write(&p, text).unwrap();
    p.display().to_string()
}

#[test]
fn bad_input_exits_2_with_a_clear_message() {
    let dir = tempfile::tempdir().unwrap();
    let neg_ts = write(&dir, "neg_ts.toml", "[task]\nts_s = -0.02\n");
    let far = write(&dir, "far.toml", "[task.target.fixed]\nx_d_m = 0.025\n");
    let unknown = write(&dir, "unknown.toml", "[task]\nspeed = 3\n");
    let wrong_type = write(&dir, "type.toml", "[task]\nts_s = \"fast\"\n");
    let nan = write(&dir, "nan.toml", "[task]\nv_max_m_s = nan\n");
    let bad_preset = write(&dir, "preset.toml", "preset = \"fast\"\n");
    let csv = write(&dir, "bad.csv", "stretch,force_norm\n1.0,0\n1.1,oops\n");
    let table = write(
        &dir,
        "table.toml",
        &format!("[tissue]\nlaw = \"table\"\ntable_csv = \"{csv}\"\n"),
    );
    let missing = dir.path().join("missing.toml").display().to_string();
    let cases: Vec<(Vec<&str>, Vec<&str>)> = vec![
        (vec!["eval", "--preset", "fast"], vec!["fast"]),
        (
            vec!["eval", "--config", &neg_ts],
            vec!["task.ts_s", "-0.02"],
        ),
        (
            vec!["eval", "--config", &far],
            vec!["deformation limit", "0.025"],
        ),
        (
            vec!["eval", "--x-desired", "0.03"],
            vec!["deformation limit", "0.03"],
        ),
        (
            vec!["eval", "--config", &unknown],
            vec!["unknown.toml", "task.speed"],
        ),
        (
            vec!["eval", "--config", &wrong_type],
            vec!["type.toml", "task.ts_s", "string"],
        ),
        (
            vec!["eval", "--config", &nan],
            vec!["task.v_max_m_s", "NaN"],
        ),
        (
            vec!["eval", "--config", &bad_preset],
            vec!["unknown preset", "fast"],
        ),
        (vec!["eval", "--config", &table], vec!["bad.csv", "line 3"]),
        (vec!["eval", "--config", &missing], vec!["missing.toml"]),
        (vec!["optimum", "--cells", "3"], vec!["--cells", "3"]),
    ];
    for (args, needles) in cases {
        let (code, _, err) = neuroretract(&args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        for n in needles {
            assert!(err.contains(n), "{args:?}: `{n}` not in: {err}");
        }
    }
}

#[test]
fn a_resolved_config_reads_back_to_the_same_run() {
    for preset in [
        neuroretract::task::Preset::Paper,
        neuroretract::task::Preset::Variational,
        neuroretract::task::Preset::Goal,
    ] {
        let c = neuroretract::config::Config::preset(preset);
        let back = neuroretract::config::Config::parse(
            &c.to_toml(),
            "resolved.toml",
            neuroretract::task::Preset::Variational,
        )
        .unwrap();
        assert_eq!(c, back);
    }
}
