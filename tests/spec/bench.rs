//! `neuroretract bench`: the scores do not depend on the threads, the
//! shipped yardstick files are what their parameters score today, the
//! scorecard's statistics are right, and bad input is refused by name.

use crate::common;

use neuroretract::bench::{
    constant_action_grid, score, score_patient, scorecard, tune_constant_action, yardstick,
    yardsticks_path, PatientEpisode, PatientScore, Suite, Yardstick, Yardsticks,
};
use neuroretract::env::EnvKind;

use common::{assert_bad_input, neuroretract};

fn patient(seed: u64, j: f64) -> PatientScore {
    PatientScore {
        seed,
        j,
        success: true,
        lost_s: None,
        infarct_criterion: None,
        infarct_dose_model: None,
        breaches: 0,
        peak_pressure_pa: 0.0,
        harm_models: None,
    }
}

#[test]
fn the_scorecards_statistics_are_right() {
    let v: Vec<f64> = (1..=101).map(f64::from).collect();
    assert_eq!(scorecard::percentile(&v, 0.5), 51.0);
    assert_eq!(scorecard::percentile(&v, 0.05), 6.0);
    assert_eq!(scorecard::percentile(&v, 0.95), 96.0);
    let mean = |x: &[f64]| x.iter().sum::<f64>() / x.len() as f64;
    let s = scorecard::bootstrap(&v, mean);
    assert_eq!(s.value, 51.0);
    // The mean's standard error is 29.3 / sqrt(101) = 2.9: the interval
    // spans about +-1.96 of it.
    let half = 0.5 * (s.ci95[1] - s.ci95[0]);
    assert!(s.ci95[0] < 51.0 && 51.0 < s.ci95[1], "{s:?}");
    assert!((half - 1.96 * 2.92).abs() < 1.0, "{s:?}");
    assert_eq!(scorecard::bootstrap(&v, mean), s, "a fixed resampling seed");
    let a: Vec<PatientScore> = (0..5).map(|k| patient(k, k as f64)).collect();
    let b: Vec<PatientScore> = (0..5).map(|k| patient(k, 2.0)).collect();
    let w = scorecard::wins(&a, &b, "b");
    assert_eq!((w.better, w.tied, w.worse), (2, 1, 2));
}

#[test]
fn scores_do_not_depend_on_the_threads() {
    // The parallel score equals a plain loop over the patients on one
    // environment, patient by patient, bit for bit.
    for suite in [Suite::Robust, Suite::ClinicalRobust, Suite::SurgeryDeep] {
        let path = yardsticks_path(suite, EnvKind::Kinematic);
        let file = Yardsticks::load(&path).unwrap();
        let y = suite.yardsticks()[0];
        let seeds = suite.held_out(6);
        let make = |e: &dyn neuroretract::env::Env| yardstick(suite, y, &file.params, e);
        let parallel = score(suite, EnvKind::Kinematic, &seeds, &make).unwrap();
        let mut built = EnvKind::Kinematic.build(&suite.config(), None).unwrap();
        let mut driven = make(built.env_ref()).unwrap();
        let serial: Vec<PatientScore> = seeds
            .iter()
            .map(|&s| score_patient(suite, built.env(), &mut driven, s))
            .collect();
        assert_eq!(parallel, serial, "{suite:?}");
        assert!(
            parallel.windows(2).any(|w| w[0].j != w[1].j) || suite == Suite::Seed,
            "{suite:?}: patients differ"
        );
    }
}

/// Every shipped yardstick file's cached scores are what its parameters
/// score now on its first `n` patients (bit for bit): the cache is true.
fn the_shipped_yardsticks_score_what_they_say(n: usize) {
    for suite in Suite::ALL {
        let path = yardsticks_path(suite, EnvKind::Kinematic);
        let file = Yardsticks::load(&path).unwrap();
        assert_eq!(file.suite, suite);
        let names: Vec<Yardstick> = file.scores.iter().map(|c| c.yardstick).collect();
        assert_eq!(
            names,
            suite.yardsticks(),
            "{suite:?}: every yardstick, in order"
        );
        for &y in suite.yardsticks() {
            let cached = file.scores_of(y, &path).unwrap();
            assert!(cached.len() >= 1000, "{suite:?} {y:?}: {}", cached.len());
            let seeds = suite.held_out(n);
            let make = |e: &dyn neuroretract::env::Env| yardstick(suite, y, &file.params, e);
            let now = score(suite, EnvKind::Kinematic, &seeds, &make).unwrap();
            for (a, b) in now.iter().zip(&cached[..n]) {
                assert_eq!(a, b, "{suite:?} {y:?}: scored now, then the file's");
            }
        }
    }
}

#[test]
fn the_shipped_yardsticks_score_what_they_say_sampled() {
    the_shipped_yardsticks_score_what_they_say(4);
}

#[test]
#[ignore = "acceptance tier: 200 patients of every yardstick of every suite"]
fn the_shipped_yardsticks_score_what_they_say_on_200_patients() {
    the_shipped_yardsticks_score_what_they_say(200);
}

#[test]
fn a_controller_scored_now_ties_its_cached_self_on_every_patient() {
    let (code, out, err) = neuroretract(&[
        "bench",
        "surgery-deep",
        "--controller",
        "mpc",
        "--patients",
        "8",
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let card: serde_json::Value = serde_json::from_str(&out).unwrap();
    let first = &card["controllers"][0];
    assert_eq!(first["name"], "mpc (run now)");
    let wins = first["wins"].as_array().unwrap();
    let cached = wins.iter().find(|w| w["against"] == "mpc").unwrap();
    assert_eq!(cached["tied"], 8, "{cached}");
    let names: Vec<&str> = card["controllers"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "mpc (run now)",
            "hold",
            "constant-action",
            "rule-20mmhg",
            "population-rule",
            "mpc",
            "untrained",
            "oracle"
        ]
    );
}

#[test]
fn bad_bench_input_is_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let out = common::write_file(dir.path(), "card.json", "mine");
    // An agent of the seed's task (2 inputs) on the surgery suite.
    let run = dir.path().join("paper");
    let run_s = run.display().to_string();
    let (code, _, err) = neuroretract(&[
        "train",
        "--preset",
        "paper",
        "--max-episodes",
        "1",
        "--out",
        &run_s,
    ]);
    assert_eq!(code, 0, "{err}");
    assert_bad_input(&[
        (vec!["bench", "nope"], vec!["nope", "surgery-deep"]),
        (
            vec!["bench", "surgery", "--controller", "eq1"],
            vec!["eq1", "surgery", "mpc"],
        ),
        (
            vec!["bench", "seed", "--patients", "0"],
            vec!["--patients", "0"],
        ),
        (
            vec!["bench", "seed", "--patients", "5000"],
            vec!["--patients", "--recompute", "seed.json"],
        ),
        (
            vec!["bench", "seed", "--out", &out],
            vec![out.as_str(), "--force"],
        ),
        (
            vec!["bench", "seed", "--png", &out],
            vec![out.as_str(), "--force"],
        ),
        (
            vec!["bench", "tune", "seed", "--oracle-patients", "5"],
            vec!["--oracle-patients", "no oracle"],
        ),
        (
            vec![
                "bench",
                "surgery-deep",
                "--agent",
                &run_s,
                "--patients",
                "2",
            ],
            vec!["agent.safetensors", "another task"],
        ),
        (
            vec!["bench", "seed", "--controller", "eq1", "--agent", &run_s],
            vec!["--agent"],
        ),
        (
            // No arm yardsticks are shipped for the surgery suite.
            vec!["bench", "surgery", "--env", "arm"],
            vec!["surgery-arm.json", "--env arm"],
        ),
    ]);
    assert_eq!(std::fs::read_to_string(&out).unwrap(), "mine");
}

#[test]
fn the_deep_variants_shipped_medians_are_the_published_ones() {
    // The shipped yardsticks' medians on the 1000 held-out patients
    // (docs/results/bench_surgery_deep.md): the best constant hold 18 s,
    // the population rule 15 s, the MPC 7 s.
    let suite = Suite::SurgeryDeep;
    let path = yardsticks_path(suite, EnvKind::Kinematic);
    let file = Yardsticks::load(&path).unwrap();
    for (y, median_s) in [
        (Yardstick::Hold, 18.0),
        (Yardstick::PopulationRule, 15.0),
        (Yardstick::Mpc, 7.0),
    ] {
        let j: Vec<f64> = file.scores_of(y, &path).unwrap()[..1000]
            .iter()
            .map(|s| s.j)
            .collect();
        assert_eq!(scorecard::percentile(&j, 0.5), median_s, "{y:?}");
    }
    // The need's report (`surgery_need --deep`), which tunes its own
    // yardsticks on the same training patients, finds the same medians on
    // the same held-out patients.
    use neuroretract::bench::results::surgery_need::{SurgeryNeedReport, JSON_DEEP};
    let report: SurgeryNeedReport =
        neuroretract::bench::results::load(&neuroretract::bench::results::dir().join(JSON_DEEP))
            .unwrap();
    assert_eq!(report.held_out_first_seed, 1_000_000);
    assert_eq!(report.held_out_patients, 1000);
    let headline = report.weights.iter().find(|w| w.headline).unwrap();
    for (name, median_s) in [
        ("best constant hold", 18.0),
        ("population rule", 15.0),
        ("MPC estimator", 7.0),
    ] {
        let row = headline
            .held_out
            .iter()
            .find(|r| r.controller.starts_with(name))
            .unwrap_or_else(|| panic!("no row {name}"));
        assert_eq!(row.j_p50_s.round(), median_s, "{name}: {row:?}");
    }
}

/// The yardsticks file's loader under mutation: cut short, a column made
/// shorter, a value of the wrong type, a seed that overflows, an unknown
/// yardstick. Each is refused naming the file, never a panic.
#[test]
fn a_damaged_yardsticks_file_is_refused_by_name() {
    let good = std::fs::read_to_string(yardsticks_path(Suite::Goal, EnvKind::Kinematic)).unwrap();
    let v: serde_json::Value = serde_json::from_str(&good).unwrap();
    let mut cases: Vec<(String, String)> = (1..20)
        .map(|k| {
            (
                format!("cut at {k}/20"),
                good[..good.len() * k / 20].to_string(),
            )
        })
        .collect();
    let edit = |f: &dyn Fn(&mut serde_json::Value)| {
        let mut w = v.clone();
        f(&mut w);
        serde_json::to_string(&w).unwrap()
    };
    cases.push((
        "a shorter column".into(),
        edit(&|w| {
            w["scores"][0]["breaches"].as_array_mut().unwrap().pop();
        }),
    ));
    cases.push((
        "a string J".into(),
        edit(&|w| w["scores"][1]["j"][3] = "fast".into()),
    ));
    cases.push((
        "an overflowing seed".into(),
        edit(&|w| w["scores"][0]["first_seed"] = u64::MAX.into()),
    ));
    cases.push((
        "an unknown yardstick".into(),
        edit(&|w| w["scores"][0]["yardstick"] = "oracle2".into()),
    ));
    cases.push((
        "a missing suite".into(),
        edit(&|w| {
            w.as_object_mut().unwrap().remove("suite");
        }),
    ));
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("damaged.json");
    for (what, text) in cases {
        std::fs::write(&path, text).unwrap();
        let p = path.clone();
        let result = common::guarded(std::time::Duration::from_secs(20), move || {
            Yardsticks::load(&p).and_then(|f| {
                for &y in Suite::Goal.yardsticks() {
                    f.scores_of(y, &p)?;
                }
                Ok(())
            })
        })
        .unwrap_or_else(|e| panic!("{what}: {e}"))
        .0;
        let err = result.expect_err(&what).to_string();
        assert!(err.contains("damaged.json"), "{what}: {err}");
    }
}

#[test]
fn a_patient_stepped_from_outside_scores_what_the_surgery_loop_scores() {
    // PatientEpisode (the Python bench, every controller of the observation)
    // against the surgery module's own loop for the same controller: the
    // same reset, books and score on every patient.
    use neuroretract::control::{ConstantAction, Controller};
    let suite = Suite::SurgeryDeep;
    let mut built = EnvKind::Kinematic.build(&suite.config(), None).unwrap();
    let task = built.env_ref().task().clone();
    let w = suite.harm_weight_s().unwrap();
    let mut js = Vec::new();
    for (k, seed) in suite.held_out(6).into_iter().enumerate() {
        let action = [0.3, 0.46875, 0.5, 0.6, 0.75, 1.0][k];
        let mut c = ConstantAction {
            action,
            task: task.clone(),
        };
        let o = neuroretract::surgery::run_env_controller(built.env(), &mut c, seed, w);
        let mut ep = PatientEpisode::begin(suite, built.env(), seed);
        c.reset();
        while !ep.done() {
            let v = c.act(ep.obs());
            ep.step(built.env(), v, None);
        }
        assert_eq!(
            ep.steps(),
            task.horizon_steps,
            "a procedure runs to its end"
        );
        let s = ep.score();
        assert_eq!(s.seed, seed);
        assert_eq!(s.j, o.j_s, "seed {seed}, action {action}");
        assert_eq!(s.lost_s, Some(o.lost_s));
        assert_eq!(s.infarct_criterion, Some(o.infarct_criterion));
        assert_eq!(s.infarct_dose_model, Some(o.infarct_dose_model));
        assert_eq!(s.breaches, u64::from(o.breaches));
        assert_eq!(s.peak_pressure_pa, o.peak_pressure_pa);
        assert_eq!(s.success, o.infarct_criterion == 0.0 && !o.nan);
        // A step after the end changes nothing.
        ep.step(built.env(), 1.0, None);
        assert_eq!(ep.score(), s);
        js.push(s.j);
    }
    // The six actions do not all cost the same (the test can tell them apart).
    assert!(js.windows(2).any(|w| w[0] != w[1]), "{js:?}");
}

#[test]
fn the_best_constant_action_is_the_grids_least_on_the_training_patients() {
    // The goal suite's tuning, repeated (33 actions on 100 patients); the
    // shipped action beats its grid neighbours on the training patients, and
    // it reaches the target on every one of them.
    let suite = Suite::Goal;
    let file = Yardsticks::load_for(suite, EnvKind::Kinematic).unwrap();
    let a = tune_constant_action(suite, &suite.training()).unwrap();
    assert_eq!(file.params.constant_action, Some(a));
    assert!(constant_action_grid().contains(&a));
    let mean_of = |a: f64| {
        let p = neuroretract::bench::TunedParams {
            constant_action: Some(a),
            ..Default::default()
        };
        let make =
            |e: &dyn neuroretract::env::Env| yardstick(suite, Yardstick::ConstantAction, &p, e);
        let s = score(suite, EnvKind::Kinematic, &suite.training(), &make).unwrap();
        (
            s.iter().map(|s| s.j).sum::<f64>() / s.len() as f64,
            s.iter().all(|s| s.success),
        )
    };
    let (j, all) = mean_of(a);
    assert!(all, "the best constant action reaches every target");
    for b in [a - 1.0 / 32.0, a + 1.0 / 32.0] {
        let (jb, all_b) = mean_of(b);
        assert!(!all_b || jb > j, "action {b}: mean J {jb} against {j}");
    }
}

#[test]
fn the_scorecards_figure_is_a_png_written_whole() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("card.png");
    let png_s = png.display().to_string();
    let (code, _, err) = neuroretract(&["bench", "surgery", "--patients", "40", "--png", &png_s]);
    assert_eq!(code, 0, "{err}");
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "a PNG file");
    assert!(
        bytes.len() > 10_000,
        "a drawn figure, {} bytes",
        bytes.len()
    );
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    assert_eq!(names, ["card.png"], "no partial file is left");
    // Again without --force: refused, the figure unchanged; with it, redrawn.
    let (code, _, err) = neuroretract(&["bench", "surgery", "--patients", "40", "--png", &png_s]);
    assert_eq!(code, 2, "{err}");
    assert_eq!(std::fs::read(&png).unwrap(), bytes);
    let (code, _, err) = neuroretract(&[
        "bench",
        "surgery",
        "--patients",
        "40",
        "--png",
        &png_s,
        "--force",
    ]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(
        std::fs::read(&png).unwrap(),
        bytes,
        "the same scores draw the same figure"
    );
}

#[test]
fn the_oracle_comparison_is_right() {
    let oracle: Vec<PatientScore> = (0..4)
        .map(|k| patient(k, [2.0, 4.0, 0.0, 8.0][k as usize]))
        .collect();
    let mine: Vec<PatientScore> = (0..6)
        .map(|k| patient(k, [4.0, 4.0, 1.0, 4.0, 9.0, 9.0][k as usize]))
        .collect();
    let a = scorecard::against_oracle(&mine, &oracle).unwrap();
    // The first 4 patients: medians (nearest rank) 4 against 4; per-patient
    // ratios 2, 1 and 0.5 (the third patient's oracle J is 0: left out).
    assert_eq!(a.patients, 4);
    assert_eq!(a.p50_ratio, 1.0);
    assert_eq!(a.median_ratio, 1.0);
    assert_eq!(a.below_oracle, 1, "patient 3: 4 against the oracle's 8");
    assert!(scorecard::against_oracle(&mine, &[]).is_none());
}

#[test]
fn the_shipped_oracle_is_the_surgery_suites_and_no_controller_beats_it_by_much() {
    for suite in [Suite::Surgery, Suite::SurgeryDeep] {
        let path = yardsticks_path(suite, EnvKind::Kinematic);
        let file = Yardsticks::load(&path).unwrap();
        let oracle = file.scores_of(Yardstick::Oracle, &path).unwrap();
        assert_eq!(
            oracle.len(),
            neuroretract::bench::ORACLE_PATIENTS,
            "{suite:?}"
        );
        assert_eq!(oracle[0].seed, neuroretract::bench::HELD_OUT_FIRST_SEED);
        // The oracle plans with the patient known: no yardstick is below it
        // on more than a few patients (it plans open loop, one hold per
        // segment, so a closed-loop controller may be on some).
        for &y in suite.yardsticks() {
            let s = file.scores_of(y, &path).unwrap();
            let below = s.iter().zip(&oracle).filter(|(a, o)| a.j < o.j).count();
            assert!(
                below <= 2,
                "{suite:?} {y:?}: below the oracle on {below} patients"
            );
        }
    }
    for suite in [Suite::Seed, Suite::Clinical] {
        let file = Yardsticks::load_for(suite, EnvKind::Kinematic).unwrap();
        assert!(file.oracle.is_none(), "{suite:?} has no oracle");
    }
}

#[test]
#[ignore = "acceptance tier: the oracle's search on two patients of each surgery suite (about 80 s)"]
fn the_shipped_oracle_scores_what_it_says() {
    for suite in [Suite::Surgery, Suite::SurgeryDeep] {
        let path = yardsticks_path(suite, EnvKind::Kinematic);
        let file = Yardsticks::load(&path).unwrap();
        let cached = file.scores_of(Yardstick::Oracle, &path).unwrap();
        let make =
            |e: &dyn neuroretract::env::Env| yardstick(suite, Yardstick::Oracle, &file.params, e);
        let now = score(suite, EnvKind::Kinematic, &suite.held_out(2), &make).unwrap();
        assert_eq!(now, cached[..2], "{suite:?}");
    }
}

#[test]
fn eval_runs_the_bench_yardsticks_by_name_and_never_rates_eq1_against_itself() {
    // `eval --controller mpc` on the surgery preset, on the first held-out
    // patients: the bench's cached J, patient by patient in the mean.
    let suite = Suite::Surgery;
    let path = yardsticks_path(suite, EnvKind::Kinematic);
    let file = Yardsticks::load(&path).unwrap();
    let cached = file.scores_of(Yardstick::Mpc, &path).unwrap();
    let (code, out, err) = neuroretract(&[
        "eval",
        "--preset",
        "surgery",
        "--controller",
        "mpc",
        "--episodes",
        "8",
        "--seed",
        "1000000",
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let mean = cached[..8].iter().map(|s| s.j).sum::<f64>() / 8.0;
    assert!(
        (v["J_mean"].as_f64().unwrap() - mean).abs() < 1e-9,
        "{} against {mean}",
        v["J_mean"]
    );
    assert_eq!(v["controller"], "mpc");
    assert!(
        v["J_ratio"].is_null(),
        "Eq. 1 is no yardstick of surgery: {v}"
    );
    // Eq. 1 by default: no ratio with itself; another controller: J / J_eq1.
    for (args, ratio) in [
        (vec!["eval", "--preset", "goal", "--json"], false),
        (
            vec![
                "eval",
                "--preset",
                "goal",
                "--controller",
                "constant-action",
                "--json",
            ],
            true,
        ),
    ] {
        let (code, out, err) = neuroretract(&args);
        assert_eq!(code, 0, "{err}");
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        assert_eq!(v["J_ratio"].is_f64(), ratio, "{args:?}: {}", v["J_ratio"]);
        assert!(v["J_ratio_reference"].is_string());
    }
    // The clinical reference optimum can be skipped: J_opt is then null.
    let (code, out, err) = neuroretract(&[
        "eval",
        "--preset",
        "clinical",
        "--controller",
        "constant-action",
        "--no-optimum",
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(
        v["J_opt"].is_null() && v["J"].as_f64().unwrap() > 0.0,
        "{v}"
    );
    assert_bad_input(&[
        (
            vec!["eval", "--preset", "paper", "--controller", "mpc"],
            vec!["mpc", "bench suites"],
        ),
        (
            vec!["bench", "seed", "--controller", "oracle"],
            vec!["oracle", "seed"],
        ),
    ]);
}

#[test]
fn the_shipped_results_pages_are_what_bench_pages_writes() {
    // docs/results/bench*.md and their figures are generated from the
    // yardsticks files, and the measurements' pages from their reports in
    // bench/results/, never typed: regenerated here, they are the same
    // bytes (a stale page fails).
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("results");
    let out_s = out.display().to_string();
    let (code, _, err) = neuroretract(&["bench", "pages", "--out", &out_s]);
    assert_eq!(code, 0, "{err}");
    let docs = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/results");
    let mut names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    names.sort();
    let results = neuroretract::bench::results::PAGES;
    assert_eq!(
        names.len(),
        1 + 2 * Suite::ALL.len() + results.len(),
        "{names:?}"
    );
    for name in &names {
        let fresh = std::fs::read(out.join(name)).unwrap();
        let shipped = std::fs::read(docs.join(name)).unwrap_or_else(|e| {
            panic!("docs/results/{name}: {e} (run `neuroretract bench pages --force`)")
        });
        assert!(
            fresh == shipped,
            "docs/results/{name} is stale: run `neuroretract bench pages --force`"
        );
    }
    let index = std::fs::read_to_string(out.join("bench.md")).unwrap();
    for s in Suite::ALL {
        assert!(index.contains(&format!("`{}`", s.name())), "{}", s.name());
    }
    for p in results {
        assert!(index.contains(&format!("]({})", p.file)), "{}", p.file);
    }
    // Again without --force: refused, nothing changed.
    let (code, _, err) = neuroretract(&["bench", "pages", "--out", &out_s]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--force"), "{err}");
}

#[test]
fn a_bad_results_report_is_named_by_file_and_field() {
    // Each page reads its reports from a folder: a report with a field of
    // the wrong type, or missing, is an error naming the file and the
    // field, not a panic or a page of defaults.
    use neuroretract::bench::results::{learner, PAGES};
    let dir = tempfile::tempdir().unwrap();
    let page = PAGES.iter().find(|p| p.file == "learner.md").unwrap();
    let shipped = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("bench/results")
        .join(learner::JSON);
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&shipped).unwrap()).unwrap();
    let good = (page.render)(shipped.parent().unwrap()).unwrap();
    v["runs"][0]["j_ratio"] = serde_json::json!("low");
    let path = dir.path().join(learner::JSON);
    std::fs::write(&path, v.to_string()).unwrap();
    let e = (page.render)(dir.path()).unwrap_err().to_string();
    assert!(
        e.contains(learner::JSON) && e.contains("runs[0].j_ratio"),
        "{e}"
    );
    v["runs"][0].as_object_mut().unwrap().remove("j_ratio");
    std::fs::write(&path, v.to_string()).unwrap();
    let e = (page.render)(dir.path()).unwrap_err().to_string();
    assert!(e.contains("j_ratio"), "{e}");
    std::fs::remove_file(&path).unwrap();
    let e = (page.render)(dir.path()).unwrap_err().to_string();
    assert!(e.contains(learner::JSON), "{e}");
    assert!(good.contains("| `variational` | 0 |"), "{good}");
}

#[test]
fn a_results_report_is_not_written_over_without_force() {
    use neuroretract::bench::results::{write, Provenance};
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sub/report.json");
    let first = Provenance::here("first");
    write(&path, &first, false, "--out").unwrap();
    let e = write(&path, &Provenance::here("second"), false, "--out")
        .unwrap_err()
        .to_string();
    assert!(e.contains("--out") && e.contains("--force"), "{e}");
    let kept: Provenance = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!(kept, first, "nothing written over");
    write(&path, &Provenance::here("third"), true, "--out").unwrap();
    let kept: Provenance = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!(kept.command, "third");
    // The date is UTC `YYYY-MM-DD HH:MM`, the machine's cores at least 1.
    let d = &kept.date_utc;
    assert_eq!(d.len(), 16, "{d}");
    assert!(
        d.starts_with("20") && &d[4..5] == "-" && &d[10..11] == " ",
        "{d}"
    );
    assert!(kept.machine.cores >= 1);
}
