//! `neuroretract sweep`: a plan is a pure function of its file, each job
//! writes one result line atomically, finished jobs are not rerun, a failed
//! job records its error without stopping the others, a killed job leaves
//! no result, and the report aggregates per configuration.

use crate::common;

use std::path::Path;
use std::process::Stdio;
use std::time::Duration;

use common::{neuroretract, write_file};

fn read_json(path: &Path) -> serde_json::Value {
    serde_json::from_str(std::fs::read_to_string(path).unwrap().trim()).unwrap()
}

#[test]
fn the_minimal_sweep_file_plans_every_job_deterministically() {
    let dir = tempfile::tempdir().unwrap();
    let file = write_file(
        dir.path(),
        "sweep.toml",
        "preset = [\"variational\", \"goal\"]   # a string or a list\n\
         seeds = [0, 1, 2]\n\
         [grid]                             # optional: dotted config keys -> values\n\
         \"train.agent.tau\" = [0.005, 0.01]\n",
    );
    let plan = |out: &Path| {
        let (code, _, err) =
            neuroretract(&["sweep", "plan", &file, "--out", out.to_str().unwrap()]);
        assert_eq!(code, 0, "{err}");
        std::fs::read(out.join("plan.json")).unwrap()
    };
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let (pa, pb) = (plan(&a), plan(&b));
    assert_eq!(pa, pb, "the plan is a pure function of the file");
    let jobs = read_json(&a.join("plan.json"))["jobs"]
        .as_array()
        .unwrap()
        .clone();
    assert_eq!(jobs.len(), 2 * 3 * 2);
    for (i, j) in jobs.iter().enumerate() {
        assert_eq!(j["index"], i);
        let text = std::fs::read_to_string(a.join("jobs").join(format!("{i}.toml"))).unwrap();
        assert_eq!(
            text,
            std::fs::read_to_string(b.join("jobs").join(format!("{i}.toml"))).unwrap()
        );
        // The resolved configuration carries the job's grid value.
        let tau = j["overrides"]["train.agent.tau"].as_f64().unwrap();
        assert!(text.contains(&format!("tau = {tau}")), "job {i}: {text}");
    }
    // A planned folder is not replaced without --force.
    let (code, _, err) = neuroretract(&["sweep", "plan", &file, "--out", a.to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
}

/// A small sweep: `variational`, 4 seeds, 12 training episodes, 2 eval episodes.
fn small_sweep(dir: &Path) -> String {
    let file = write_file(
        dir,
        "small.toml",
        "preset = \"variational\"\nseeds = [0, 1, 2, 3]\neval_episodes = 2\n\
         [grid]\n\"train.max_episodes\" = [12]\n",
    );
    let out = dir.join("sweep");
    let (code, _, err) = neuroretract(&["sweep", "plan", &file, "--out", out.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    out.display().to_string()
}

#[test]
fn jobs_run_once_over_workers_and_the_report_aggregates_them() {
    let dir = tempfile::tempdir().unwrap();
    let out = small_sweep(dir.path());
    let out_p = Path::new(&out);
    // One job by index: one JSON line.
    let (code, line, err) = neuroretract(&["sweep", "run", &out, "--index", "1"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(line.trim()).unwrap();
    assert_eq!(v["status"], "ok", "{v}");
    assert_eq!(v["seed"], 1);
    assert!(v["J_ratio"].as_f64().unwrap() > 0.0);
    let result = out_p.join("results/1.json");
    let first = std::fs::read(&result).unwrap();
    // Running it again is a no-op.
    let (code, _, _) = neuroretract(&["sweep", "run", &out, "--index", "1"]);
    assert_eq!(code, 0);
    assert_eq!(std::fs::read(&result).unwrap(), first);
    // The rest over 2 workers: only the missing jobs run.
    let (code, _, err) = neuroretract(&["sweep", "run", &out, "--workers", "2"]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("3 jobs run"), "{err}");
    assert_eq!(std::fs::read(&result).unwrap(), first);
    for i in 0..4 {
        assert_eq!(
            read_json(&out_p.join(format!("results/{i}.json")))["status"],
            "ok"
        );
    }
    let (code, text, err) = neuroretract(&["sweep", "report", &out, "--json"]);
    assert_eq!(code, 0, "{err}");
    let report: serde_json::Value = serde_json::from_str(text.trim()).unwrap();
    let rows = report["configurations"].as_array().unwrap();
    assert_eq!(rows.len(), 1);
    assert_eq!(rows[0]["runs"], 4);
    let mean = rows[0]["J_ratio_mean"].as_f64().unwrap();
    let ci = rows[0]["J_ratio_ci95"].as_array().unwrap();
    let (lo, hi) = (ci[0].as_f64().unwrap(), ci[1].as_f64().unwrap());
    assert!(lo <= mean && mean <= hi && lo < hi, "{lo} {mean} {hi}");
    let ratios: Vec<f64> = (0..4)
        .map(|i| {
            read_json(&out_p.join(format!("results/{i}.json")))["J_ratio"]
                .as_f64()
                .unwrap()
        })
        .collect();
    assert!((mean - ratios.iter().sum::<f64>() / 4.0).abs() < 1e-12);
    assert!(out_p.join("report.json").is_file() && out_p.join("report.png").is_file());
}

#[test]
fn a_failed_job_records_its_error_and_the_others_finish() {
    let dir = tempfile::tempdir().unwrap();
    let out = small_sweep(dir.path());
    let out_p = Path::new(&out);
    // Job 2's run folder is a file: its training cannot write.
    std::fs::write(out_p.join("runs/2"), "").unwrap();
    let (code, _, err) = neuroretract(&["sweep", "run", &out, "--workers", "2"]);
    // A failure is not a success: exit 1, the failed job named.
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("sweep jobs [2]") && err.contains("results"),
        "{err}"
    );
    let failed = read_json(&out_p.join("results/2.json"));
    assert_eq!(failed["status"], "failed");
    assert!(
        failed["error"].as_str().unwrap().contains("runs/2"),
        "{failed}"
    );
    for i in [0, 1, 3] {
        assert_eq!(
            read_json(&out_p.join(format!("results/{i}.json")))["status"],
            "ok"
        );
    }
    let (code, text, _) = neuroretract(&["sweep", "report", &out]);
    assert_eq!(code, 0);
    assert!(text.contains("variational"), "{text}");
    // The one job alone exits 1 too, naming its record.
    let (code, _, err) = neuroretract(&["sweep", "run", &out, "--index", "2"]);
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("sweep job 2") && err.contains("2.json"),
        "{err}"
    );
    // A later run does not take the failed job for done: with the cause
    // removed it runs job 2 again (and only job 2), and succeeds.
    let done: Vec<_> = [0, 1, 3]
        .map(|i| std::fs::read(out_p.join(format!("results/{i}.json"))).unwrap())
        .into();
    std::fs::remove_file(out_p.join("runs/2")).unwrap();
    let (code, _, err) = neuroretract(&["sweep", "run", &out, "--workers", "2"]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("1 jobs run"), "{err}");
    assert_eq!(read_json(&out_p.join("results/2.json"))["status"], "ok");
    for (k, i) in [0, 1, 3].into_iter().enumerate() {
        let now = std::fs::read(out_p.join(format!("results/{i}.json"))).unwrap();
        assert_eq!(now, done[k], "job {i}'s result is left as it was");
    }
}

#[test]
fn a_job_killed_inside_its_result_write_leaves_no_result_and_runs_again() {
    // The result write is held open between its synced temporary file and
    // the rename (the atomic writer's test hook), and the job is killed
    // there: inside the write, not somewhere in the training.
    let dir = tempfile::tempdir().unwrap();
    let file = write_file(
        dir.path(),
        "short.toml",
        "preset = \"variational\"\nseeds = [0, 1]\neval_episodes = 1\n\
         [grid]\n\"train.max_episodes\" = [5]\n",
    );
    let out = dir.path().join("sweep");
    let (code, _, err) = neuroretract(&["sweep", "plan", &file, "--out", out.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let results = out.join("results");
    let temporaries = || -> Vec<String> {
        std::fs::read_dir(&results)
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with(".0.json.tmp-"))
            .collect()
    };
    let mut child = common::bin()
        .args(["sweep", "run"])
        .arg(&out)
        .args(["--index", "0"])
        .env(neuroretract::atomic::PAUSE_ENV, "0.json=60000")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let deadline = std::time::Instant::now() + Duration::from_secs(120);
    while temporaries().is_empty() && std::time::Instant::now() < deadline {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the write is held open"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    assert_eq!(temporaries().len(), 1, "killed inside the write");
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(!results.join("0.json").exists(), "no partial result");
    // The job runs again (it has no result), clears what the killed write
    // left and writes a whole result.
    let (code, _, err) = neuroretract(&["sweep", "run", out.to_str().unwrap(), "--index", "0"]);
    assert_eq!(code, 0, "{err}");
    let text = std::fs::read_to_string(results.join("0.json")).unwrap();
    let line: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(line["status"], "ok", "{text}");
    assert!(temporaries().is_empty(), "the stale temporary file is gone");
}

#[test]
fn bad_sweep_files_exit_2_naming_file_and_key() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x").display().to_string();
    for (text, needle) in [
        ("preset = \"nope\"\n", "nope"),
        ("preset = \"variational\"\nseed = [0]\n", "seed"),
        ("preset = \"variational\"\nseeds = [-1]\n", "seeds"),
        (
            "preset = \"variational\"\n[grid]\n\"train.agent.tau\" = [2.0]\n",
            "train.agent.tau",
        ),
        (
            "preset = \"variational\"\n[grid]\n\"task.nope\" = [1]\n",
            "nope",
        ),
        ("seeds = [0]\n", "preset"),
    ] {
        let file = write_file(dir.path(), "bad.toml", text);
        let (code, _, err) = neuroretract(&["sweep", "plan", &file, "--out", &out]);
        assert_eq!(code, 2, "{text}: {err}");
        assert!(err.contains(needle), "{text}: `{needle}` in {err}");
        assert!(
            !Path::new(&out).join("plan.json").exists(),
            "nothing planned"
        );
    }
}

#[test]
fn a_bench_split_into_jobs_merges_into_the_scorecard_bench_prints() {
    // The surgery suite's MPC on 40 held-out patients in 4 jobs over 2
    // workers: the report's scorecard is `bench --controller mpc`'s on the
    // same 40, line for line.
    let dir = tempfile::tempdir().unwrap();
    let file = write_file(
        dir.path(),
        "bench.toml",
        "[bench]\nsuite = \"surgery\"\ncontroller = \"mpc\"\npatients = 40\nshards = 4\n",
    );
    let out = dir.path().join("sweep");
    let out_s = out.display().to_string();
    let (code, _, err) = neuroretract(&["sweep", "plan", &file, "--out", &out_s]);
    assert_eq!(code, 0, "{err}");
    let jobs = read_json(&out.join("plan.json"))["jobs"]
        .as_array()
        .unwrap()
        .clone();
    assert_eq!(jobs.len(), 4);
    assert_eq!(jobs[1]["bench"]["first_patient"], 10);
    // The report refuses while shards are missing, naming them.
    let (code, _, err) = neuroretract(&["sweep", "report", &out_s]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("jobs 0, 1, 2, 3"), "{err}");
    let (code, _, err) = neuroretract(&["sweep", "run", &out_s, "--workers", "2"]);
    assert_eq!(code, 0, "{err}");
    let (code, report, err) = neuroretract(&["sweep", "report", &out_s, "--json"]);
    assert_eq!(code, 0, "{err}");
    let report: serde_json::Value = serde_json::from_str(report.trim()).unwrap();
    let (code, direct, err) = neuroretract(&[
        "bench",
        "surgery",
        "--controller",
        "mpc",
        "--patients",
        "40",
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let direct: serde_json::Value = serde_json::from_str(&direct).unwrap();
    let (a, b) = (&report["bench"]["controllers"], &direct["controllers"]);
    assert_eq!(a[0]["name"], "mpc (run now)");
    assert_eq!(a[0], b[0], "the whole line");
    for key in [
        "j_mean",
        "j_p05",
        "j_p50",
        "j_p95",
        "success_rate",
        "breaches",
        "wins",
    ] {
        assert_eq!(a[0][key], b[0][key], "{key}");
    }
    assert_eq!(a.as_array().unwrap().len(), b.as_array().unwrap().len());
    for f in ["report.json", "report.md", "report.png"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    // Bad [bench] tables are refused by name before anything is written.
    for (text, says) in [
        (
            "[bench]\nsuite = \"surgery\"\ncontroller = \"eq1\"\n",
            "not a yardstick of `surgery`",
        ),
        (
            "[bench]\nsuite = \"nope\"\ncontroller = \"mpc\"\n",
            "bench.suite",
        ),
        ("[bench]\nsuite = \"seed\"\n", "at least one of"),
        (
            "[bench]\nsuite = \"seed\"\ncontroller = \"eq1\"\nshards = 0\n",
            "bench.shards",
        ),
        (
            "[bench]\nsuite = \"seed\"\ncontroller = \"eq1\"\nwhen = 1\n",
            "bench.when",
        ),
        (
            "preset = \"goal\"\n[bench]\nsuite = \"seed\"\ncontroller = \"eq1\"\n",
            "`preset`",
        ),
    ] {
        assert_plan_refused(dir.path(), text, says);
    }
}

/// `sweep plan` of the sweep file `text` exits 2 with an error that says
/// `says`, and writes nothing.
fn assert_plan_refused(dir: &Path, text: &str, says: &str) {
    let bad = write_file(dir, "bad.toml", text);
    let fresh = dir.join("fresh");
    let (code, _, err) = neuroretract(&["sweep", "plan", &bad, "--out", fresh.to_str().unwrap()]);
    assert_eq!(code, 2, "{text}: {err}");
    assert!(err.contains(says), "{text}: {err}");
    assert!(!fresh.exists(), "{text}: nothing written");
}

/// Plan, run over 2 workers and report a bench sweep; its report as JSON.
fn bench_sweep(dir: &Path, text: &str) -> (std::path::PathBuf, serde_json::Value) {
    let file = write_file(dir, "bench.toml", text);
    let out = dir.join("sweep");
    let out_s = out.display().to_string();
    let (code, _, err) = neuroretract(&["sweep", "plan", &file, "--out", &out_s]);
    assert_eq!(code, 0, "{err}");
    let (code, _, err) = neuroretract(&["sweep", "run", &out_s, "--workers", "2"]);
    assert_eq!(code, 0, "{err}");
    let (code, report, err) = neuroretract(&["sweep", "report", &out_s, "--json"]);
    assert_eq!(code, 0, "{err}");
    (out, serde_json::from_str(report.trim()).unwrap())
}

#[test]
fn a_yardsticks_sweep_tunes_as_bench_tune_does_and_writes_the_same_file() {
    // `yardsticks = "tune"` on the seed suite, 6 patients in 2 shards per
    // yardstick: the parameters and every per-patient score are those of
    // the shipped file that `bench tune seed` wrote (its first 6 patients),
    // to the bit.
    let dir = tempfile::tempdir().unwrap();
    let (out, report) = bench_sweep(
        dir.path(),
        "[bench]\nsuite = \"seed\"\nyardsticks = \"tune\"\npatients = 6\nshards = 2\n",
    );
    let plan = read_json(&out.join("plan.json"));
    assert_eq!(
        plan["jobs"].as_array().unwrap().len(),
        4 * 2,
        "4 yardsticks"
    );
    let made = read_json(&out.join("yardsticks.json"));
    let shipped = read_json(&Path::new(env!("CARGO_MANIFEST_DIR")).join("bench/seed.json"));
    assert_eq!(made["params"], shipped["params"]);
    assert_eq!(made["training_patients"], shipped["training_patients"]);
    let (a, b) = (
        made["scores"].as_array().unwrap(),
        shipped["scores"].as_array().unwrap(),
    );
    assert_eq!(a.len(), b.len());
    for (a, b) in a.iter().zip(b) {
        assert_eq!(a["yardstick"], b["yardstick"]);
        let bj: Vec<_> = b["j"].as_array().unwrap()[..6].to_vec();
        assert_eq!(a["j"].as_array().unwrap(), &bj, "{}", a["yardstick"]);
    }
    // The scorecard reads the file the sweep wrote.
    let card = &report["bench"];
    assert!(card["yardsticks_from"]
        .as_str()
        .unwrap()
        .contains("yardsticks.json"));
    assert_eq!(card["controllers"].as_array().unwrap().len(), 4);
    // The report is not written over.
    let (code, _, err) = neuroretract(&["sweep", "report", out.to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--force"), "{err}");
}

#[test]
fn a_learners_seeds_and_the_recomputed_yardsticks_merge_into_one_scorecard() {
    // Two agents (the shipped surgery-deep agent and a copy of its folder)
    // with the yardsticks scored again, 12 patients in 3 shards each: both
    // agents' lines are `bench --agent`'s on the same 12, the yardsticks
    // are the shipped file's first 12 to the bit, and the spread over the
    // agents is nil.
    let dir = tempfile::tempdir().unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let agent = root.join("bench/agents/surgery-deep-ddpg-seed0");
    let copy = dir.path().join("copy");
    std::fs::create_dir(&copy).unwrap();
    for f in ["agent.safetensors", "config.toml"] {
        std::fs::copy(agent.join(f), copy.join(f)).unwrap();
    }
    let (out, report) = bench_sweep(
        dir.path(),
        &format!(
            "[bench]\nsuite = \"surgery-deep\"\nyardsticks = \"recompute\"\noracle_patients = 0\n\
             agent = [{:?}, {:?}]\npatients = 12\nshards = 3\n",
            agent.display().to_string(),
            copy.display().to_string()
        ),
    );
    let made = read_json(&out.join("yardsticks.json"));
    let shipped = read_json(&root.join("bench/surgery-deep.json"));
    assert_eq!(made["params"], shipped["params"]);
    assert!(made.get("oracle").is_none(), "no oracle asked");
    for (a, b) in made["scores"]
        .as_array()
        .unwrap()
        .iter()
        .zip(shipped["scores"].as_array().unwrap())
    {
        let bj: Vec<_> = b["j"].as_array().unwrap()[..12].to_vec();
        assert_eq!(a["j"].as_array().unwrap(), &bj, "{}", a["yardstick"]);
    }
    let lines = report["bench"]["controllers"].as_array().unwrap();
    let (code, direct, err) = neuroretract(&[
        "bench",
        "surgery-deep",
        "--agent",
        agent.to_str().unwrap(),
        "--patients",
        "12",
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let direct: serde_json::Value = serde_json::from_str(&direct).unwrap();
    for line in &lines[..2] {
        for key in ["j_mean", "j_p50", "success_rate", "breaches"] {
            assert_eq!(line[key], direct["controllers"][0][key], "{key}");
        }
    }
    assert_eq!(lines.len(), 2 + 6, "two agents, six yardsticks");
    let over = &report["over_agents"];
    assert_eq!(over["agents"], 2);
    assert_eq!(over["j_mean"]["sd"], 0.0);
    assert_eq!(
        over["j_mean"]["mean"],
        direct["controllers"][0]["j_mean"]["value"]
    );
    assert!(read_json(&out.join("report.json"))["over_agents"].is_object());
}

#[test]
fn bad_bench_sweep_lists_and_yardsticks_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let agent = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("bench/agents/surgery-deep-ddpg-seed0")
        .display()
        .to_string();
    for (text, says) in [
        (
            "[bench]\nsuite = \"seed\"\nyardsticks = \"all\"\n".to_string(),
            "`bench.yardsticks` = \"all\"",
        ),
        (
            "[bench]\nsuite = \"seed\"\nyardsticks = \"tune\"\ncontroller = \"eq1\"\n".into(),
            "leave `controller` out",
        ),
        (
            "[bench]\nsuite = \"seed\"\ncontroller = [\"eq1\", \"eq1\"]\n".into(),
            "lists \"eq1\" twice",
        ),
        (
            "[bench]\nsuite = \"seed\"\ncontroller = []\n".into(),
            "non-empty list",
        ),
        (
            "[bench]\nsuite = \"seed\"\ncontroller = [\"eq1\", 3]\n".into(),
            "entries must be strings",
        ),
        (
            "[bench]\nsuite = \"seed\"\ncontroller = [\"eq1\", \"mpc\"]\n".into(),
            "\"mpc\": not a yardstick of `seed`",
        ),
        (
            "[bench]\nsuite = \"seed\"\nyardsticks = \"tune\"\noracle_patients = 2\npatients = 4\n"
                .into(),
            "has no oracle",
        ),
        (
            "[bench]\nsuite = \"surgery\"\ncontroller = \"mpc\"\noracle_patients = 2\n".into(),
            "goes with `bench.yardsticks`",
        ),
        (
            format!("[bench]\nsuite = \"surgery-deep\"\nagent = [{agent:?}, {agent:?}]\n"),
            "twice",
        ),
        (
            format!("[bench]\nsuite = \"seed\"\nagent = [{agent:?}]\n"),
            "agent",
        ),
    ] {
        assert_plan_refused(dir.path(), &text, says);
    }
}
