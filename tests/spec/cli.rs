//! The command line: JSON contracts and bad input (exit code 2, a message
//! naming the file, field and value, never a panic).

use crate::common;
use common::{assert_bad_input, neuroretract, write_file};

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
    // The CLI's J is the library's Eq. 1 rollout, and within 0.5% of the
    // dynamic-programming optimum of the same task.
    let config = neuroretract::config::Config::preset(neuroretract::task::Preset::Variational);
    let tissue = config.tissue.build().unwrap();
    let mut env = neuroretract::env::KinematicEnv::new(config.task.clone(), tissue.clone());
    let eq1 = neuroretract::control::rollout(
        &mut env,
        &mut neuroretract::control::Eq1::for_task(&config.task),
        0,
    );
    assert_eq!(v["J"].as_f64().unwrap(), eq1.j);
    let dp = neuroretract::control::optimum(
        &config.task,
        &tissue,
        0.010,
        neuroretract::control::DpGrid::default(),
    );
    let gap = eq1.j / dp.j_opt;
    assert!(
        (1.0..1.005).contains(&gap),
        "Eq. 1 over the DP optimum: {gap}"
    );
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
fn eval_reports_the_worst_cell_under_the_blade() {
    // One episode and an aggregate: the map of the episode's tissue, scaled
    // to the lumped pressure, read against the library's own map. The
    // clinical episode's report is read by every check below.
    let clinical_args = ["eval", "--preset", "clinical", "--no-optimum", "--json"];
    let (code, clinical_out, err) = neuroretract(&clinical_args);
    assert_eq!(code, 0, "{err}");
    let (code, robust_out, err) =
        neuroretract(&["eval", "--preset", "robust", "--episodes", "3", "--json"]);
    assert_eq!(code, 0, "{err}");
    for (args, out) in [
        (&clinical_args[..], &clinical_out),
        (&["eval", "--preset", "robust"][..], &robust_out),
    ] {
        let v: serde_json::Value = serde_json::from_str(out).unwrap();
        let f = |k: &str| v[k].as_f64().unwrap_or_else(|| panic!("{k} in {out}"));
        let cfg = neuroretract::pressure_map::MapConfig::default();
        assert_eq!(f("map_cell_m"), cfg.cell_m);
        let (nx, nz) = cfg.cells();
        assert_eq!(v["map_cells"], serde_json::json!([nx, nz]));
        // The mean at the worst step is a lumped pressure of the episode.
        assert!(f("mean_pressure_Pa") > 0.0 && f("mean_pressure_Pa") <= f("peak_pressure_Pa"));
        let ratio = f("peak_cell_pressure_Pa") / f("mean_pressure_Pa");
        assert!((ratio / f("map_peak_over_mean") - 1.0).abs() < 1e-12);
        // A flat blade's corners carry more than its mean.
        assert!(ratio > 1.5, "{args:?}: {out}");
        assert!(
            (f("peak_cell_pressure_mmHg") * neuroretract::tissue::PA_PER_MMHG
                / f("peak_cell_pressure_Pa")
                - 1.0)
                .abs()
                < 1e-12
        );
    }
    // Harm by region: the worst region's load at least the blade mean's
    // (the books'), on one cell at every depth.
    let v: serde_json::Value = serde_json::from_str(&clinical_out).unwrap();
    let w = &v["worst_region"];
    assert!(
        w["peak_ischaemic_load"].as_f64().unwrap() >= v["peak_ischaemic_load"].as_f64().unwrap()
    );
    assert!(
        w["infarct_probability"].as_f64().unwrap() >= v["infarct_probability"].as_f64().unwrap()
    );
    assert_eq!(w["one_peak_cell"], serde_json::json!(true));
    assert!(
        w["infarct_criterion"].is_null(),
        "no criterion off the surgery benchmark"
    );
    // The clinical default patient: the library's rollout of the same
    // controller gives the same worst cell, and the table it reads agrees
    // with a direct solve at the worst step's depth.
    let v: serde_json::Value = serde_json::from_str(&clinical_out).unwrap();
    let config = neuroretract::config::Config::preset(neuroretract::task::Preset::Clinical);
    let mut env = neuroretract::env::build::kinematic(&config).unwrap();
    let r = neuroretract::control::rollout(
        &mut env,
        &mut neuroretract::control::Eq1::for_task(&config.task),
        0,
    );
    let tissue = neuroretract::env::Env::tissue(&env).unwrap().clone();
    let cfg = neuroretract::pressure_map::MapConfig::default();
    let max_x = r.steps.iter().map(|s| s.x_m).fold(0.0, f64::max);
    let table = neuroretract::pressure_map::RatioTable::new(&tissue, &cfg, max_x, 8);
    let worst = neuroretract::pressure_map::worst_cell(
        &table,
        r.steps.iter().map(|s| (s.x_m, s.peak_pressure_pa)),
    );
    assert_eq!(
        v["peak_cell_pressure_Pa"].as_f64().unwrap(),
        worst.peak_cell_pa
    );
    let map = neuroretract::pressure_map::solve(
        &tissue,
        &cfg,
        &neuroretract::pressure_map::BladePose {
            depth_m: worst.depth_m,
            ..Default::default()
        },
        1e-12,
        None,
    );
    let direct = map.peak_pa() / map.mean_pa();
    assert!((worst.peak_over_mean / direct - 1.0).abs() < 1e-3);
}

#[test]
fn optimum_reports_eq1_within_half_a_percent() {
    let (code, out, err) = neuroretract(&["optimum", "--preset", "variational", "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let r = v["J_eq1_over_J_opt"].as_f64().unwrap();
    assert!((1.0..1.005).contains(&r), "{out}");
}

#[test]
fn bad_input_exits_2_with_a_clear_message() {
    let dir = tempfile::tempdir().unwrap();
    let neg_ts = write_file(dir.path(), "neg_ts.toml", "[task]\nts_s = -0.02\n");
    let far = write_file(
        dir.path(),
        "far.toml",
        "[task.target.fixed]\nx_d_m = 0.025\n",
    );
    let unknown = write_file(dir.path(), "unknown.toml", "[task]\nspeed = 3\n");
    let wrong_type = write_file(dir.path(), "type.toml", "[task]\nts_s = \"fast\"\n");
    let nan = write_file(dir.path(), "nan.toml", "[task]\nv_max_m_s = nan\n");
    let bad_preset = write_file(dir.path(), "preset.toml", "preset = \"fast\"\n");
    let csv = write_file(
        dir.path(),
        "bad.csv",
        "stretch,force_norm\n1.0,0\n1.1,oops\n",
    );
    let table = write_file(
        dir.path(),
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
    assert_bad_input(&cases);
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

/// `tissue relax --json`: its parsed `t_s` and `p_norm`, checked for shape.
fn relax(args: &[&str]) -> (Vec<f64>, Vec<f64>) {
    let mut all = vec!["tissue", "relax"];
    all.extend_from_slice(args);
    all.push("--json");
    let (code, out, err) = neuroretract(&all);
    assert_eq!(code, 0, "{args:?}: {err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let obj = v.as_object().unwrap();
    let mut keys: Vec<&String> = obj.keys().collect();
    keys.sort();
    assert_eq!(keys, ["p_norm", "t_s"], "{out}");
    let floats = |k: &str| -> Vec<f64> {
        v[k].as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    let (t, p) = (floats("t_s"), floats("p_norm"));
    assert_eq!(t.len(), p.len());
    // Log-spaced from 0.1 s to 30 min.
    assert!((t[0] - 0.1).abs() < 1e-12 && (t[t.len() - 1] - 1800.0).abs() < 1e-9);
    let ratio = t[1] / t[0];
    for w in t.windows(2) {
        assert!(
            (w[1] / w[0] / ratio - 1.0).abs() < 1e-9,
            "not log-spaced: {w:?}"
        );
    }
    (t, p)
}

/// `p_norm` at `t`, linearly interpolated in log time.
fn at(t_s: &[f64], p: &[f64], t: f64) -> f64 {
    let j = t_s.partition_point(|&s| s <= t);
    let (a, b) = (t_s[j - 1].ln(), t_s[j].ln());
    p[j - 1] + (p[j] - p[j - 1]) * (t.ln() - a) / (b - a)
}

#[test]
fn tissue_relax_prints_the_normalised_relaxation_curve() {
    // Elastic tissue does not relax.
    let (_, p) = relax(&[]);
    assert!(p.iter().all(|&v| v == 1.0), "{p:?}");

    // The clinical series, in compression on a 30 mm column at 8 mm.
    let clinical = neuroretract::tissue::Prony::clinical();
    let dir = tempfile::tempdir().unwrap();
    let cfg = write_file(
        dir.path(),
        "clinical.toml",
        &format!(
            "[tissue]\nviscoelastic = true\nloading = \"compression\"\nl0_m = 0.03\n\
             [tissue.prony]\ng = {:?}\ntau_s = {:?}\n",
            clinical.g, clinical.tau_s
        ),
    );
    let (t, p) = relax(&["--config", &cfg, "--x", "0.008"]);
    // Decreasing from the instantaneous response; half at Hongo's 6.6 min
    // (the fit's residual there is 0.002, the log-time interpolation
    // between grid points adds less than 0.003).
    assert!(p[0] < 1.0 && p[0] > 0.98, "{}", p[0]);
    assert!(p.windows(2).all(|w| w[1] < w[0]));
    let half = at(&t, &p, 396.0);
    assert!((half - 0.5).abs() < 0.005, "p_norm(396 s) = {half}");
    // Computed by the recursive state, it agrees with the closed form g(t).
    for (&ti, &pi) in t.iter().zip(&p) {
        assert!(
            (pi - clinical.relaxation(ti)).abs() < 1e-5,
            "t = {ti}: {pi}"
        );
    }
}

#[test]
fn tissue_relax_bad_input_exits_2_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let crushed = write_file(
        dir.path(),
        "crushed.toml",
        "[tissue]\nloading = \"compression\"\n",
    );
    let cases: Vec<(Vec<&str>, Vec<&str>)> = vec![
        (
            vec!["tissue", "relax", "--x", "-0.001"],
            vec!["--x", "-0.001"],
        ),
        (
            vec!["tissue", "relax", "--x", "0.05"],
            vec!["--x", "0.05", "deformation_limit_m"],
        ),
        (vec!["tissue", "relax", "--x", "NaN"], vec!["--x", "NaN"]),
        (
            vec!["tissue", "relax", "--config", &crushed],
            vec!["tissue.loading", "compression", "deformation_limit_m"],
        ),
        (
            vec!["eval", "--config", &crushed],
            vec!["tissue.loading", "compression"],
        ),
    ];
    assert_bad_input(&cases);
}

#[test]
fn the_cli_reference_in_the_docs_is_the_binarys_help() {
    let generated = neuroretract::cli::reference_markdown();
    // Help text comes from doc comments: a rustdoc link there reads as
    // noise in a terminal and as a dead link in the book.
    let rustdoc_links: Vec<&str> = generated
        .lines()
        .filter(|l| l.contains("[`") || l.contains("](super::") || l.contains("](crate::"))
        .collect();
    assert!(
        rustdoc_links.is_empty(),
        "rustdoc link syntax in the binary's help: {rustdoc_links:#?}"
    );
    // The oracle's help names its search and its patients in words.
    let (r, g, n) = neuroretract::bench::ORACLE_SEARCH;
    let oracle = format!("{r} restarts of {g} generations of {n}");
    assert!(
        generated.contains(&oracle),
        "the oracle's help names {oracle}"
    );
    let patients = format!("first {} held-out", neuroretract::bench::ORACLE_PATIENTS);
    assert!(
        generated.contains(&patients),
        "the oracle's help names {patients}"
    );
    if crate::common::generated_section(
        "docs/cli.md",
        "cli-reference",
        &generated,
        "cli::the_cli_reference",
    ) {
        return;
    }
    // The generated text is the binary's: `eval --help` as printed.
    let (code, out, _) = neuroretract(&["eval", "--help"]);
    assert_eq!(code, 0);
    assert!(
        generated.contains(out.trim_end()),
        "eval --help in the reference"
    );
}
