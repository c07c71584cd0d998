//! The report of a sweep: per configuration, the mean and 95% interval of
//! `J_ratio`, the success rate and wall time; a bench sweep's one
//! scorecard of all its shards.

use std::collections::BTreeMap;
use std::path::Path;

use serde_json::json;

use super::{load_plan_file, ok_result, result_path, BenchShard, Plan, YardsticksMode};
use crate::error::{Error, Result};
use crate::run::dir as run_dir;

/// Student's t quantile at 0.975 for `df` degrees of freedom.
fn t975(df: usize) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    match df {
        0 => f64::NAN,
        d if d <= 30 => T[d - 1],
        _ => 1.96,
    }
}

/// The per-configuration aggregate of the results in `dir`; also writes
/// `report.json` and `report.png`, replacing existing ones only when
/// `force`.
pub fn report(dir: &Path, force: bool) -> Result<serde_json::Value> {
    let plan = load_plan_file(dir)?;
    if plan.jobs.first().is_some_and(|j| j.bench.is_some()) {
        return bench_report(dir, &plan, force);
    }
    let jobs = plan.jobs;
    run_dir::refuse_existing(
        "DIR",
        [
            dir.join("report.json").as_path(),
            dir.join("report.png").as_path(),
        ],
        force,
    )?;
    let mut by_config: BTreeMap<String, Vec<serde_json::Value>> = BTreeMap::new();
    let mut order: Vec<String> = Vec::new();
    let mut missing = Vec::new();
    for job in &jobs {
        if !order.contains(&job.config_id) {
            order.push(job.config_id.clone());
        }
        let path = result_path(dir, job.index);
        match std::fs::read_to_string(&path) {
            Ok(text) => {
                let v: serde_json::Value = serde_json::from_str(text.trim())
                    .map_err(|e| Error::config(path.display().to_string(), e.to_string()))?;
                by_config.entry(job.config_id.clone()).or_default().push(v);
            }
            Err(_) => missing.push(job.index),
        }
    }
    let mut rows = Vec::new();
    let mut bars = Vec::new();
    for id in &order {
        let lines = by_config.get(id).cloned().unwrap_or_default();
        let ok: Vec<&serde_json::Value> = lines.iter().filter(|l| l["status"] == "ok").collect();
        let ratios: Vec<f64> = ok.iter().filter_map(|l| l["J_ratio"].as_f64()).collect();
        let n = ratios.len();
        let mean = ratios.iter().sum::<f64>() / n.max(1) as f64;
        let half = if n >= 2 {
            let var = ratios.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
            t975(n - 1) * (var / n as f64).sqrt()
        } else {
            0.0
        };
        let success = ok
            .iter()
            .filter_map(|l| l["success_rate"].as_f64())
            .sum::<f64>()
            / ok.len().max(1) as f64;
        let wall = lines
            .iter()
            .filter_map(|l| l["wall_s"].as_f64())
            .sum::<f64>()
            / lines.len().max(1) as f64;
        rows.push(json!({
            "config_id": id,
            "runs": n,
            "failed": lines.len() - ok.len(),
            "J_ratio_mean": if n > 0 { json!(mean) } else { json!(null) },
            "J_ratio_ci95": if n > 0 { json!([mean - half, mean + half]) } else { json!(null) },
            "success_rate": success,
            "wall_s_mean": wall,
        }));
        if n > 0 {
            bars.push(crate::record::plot::SweepBar {
                label: id.clone(),
                mean,
                interval: (mean - half, mean + half),
            });
        }
    }
    let report = json!({ "configurations": rows, "jobs": jobs.len(), "missing": missing });
    run_dir::write_json(&dir.join("report.json"), &report)?;
    crate::record::plot::sweep_figure(&dir.join("report.png"), &bars)?;
    Ok(report)
}

/// A bench sweep's report: every shard's scores, in order, as one
/// scorecard of every controller it scored beside the suite's yardsticks
/// (`report.json`, the table, `report.md` and `report.png`). A sweep of
/// the yardsticks also writes them as a yardsticks file,
/// `yardsticks.json`, which the scorecard reads. Refused while a shard has
/// no `ok` result, naming them.
fn bench_report(dir: &Path, plan: &Plan, force: bool) -> Result<serde_json::Value> {
    use crate::bench::{PatientScore, ScoreColumns, Yardstick, Yardsticks, HELD_OUT_FIRST_SEED};
    let mut files = vec![
        dir.join("report.json"),
        dir.join("report.png"),
        dir.join("report.md"),
    ];
    if plan.yardsticks.is_some() {
        files.push(dir.join("yardsticks.json"));
    }
    run_dir::refuse_existing("DIR", files.iter().map(|p| p.as_path()), force)?;
    // Each controller's shards, in the plan's order.
    let mut groups: Vec<(BenchShard, Vec<PatientScore>)> = Vec::new();
    let mut missing = Vec::new();
    for job in &plan.jobs {
        let b = job.bench.as_ref().ok_or_else(|| {
            Error::config(
                dir.join("plan.json").display().to_string(),
                format!("job {} is not a bench job", job.index),
            )
        })?;
        let at = match groups
            .iter()
            .position(|(g, _)| (g.controller, &g.agent) == (b.controller, &b.agent))
        {
            Some(at) => at,
            None => {
                groups.push((b.clone(), Vec::with_capacity(b.total_patients)));
                groups.len() - 1
            }
        };
        match ok_result(dir, job.index) {
            Some(line) => {
                let v: serde_json::Value = serde_json::from_str(&line).map_err(|e| {
                    Error::config(
                        result_path(dir, job.index).display().to_string(),
                        e.to_string(),
                    )
                })?;
                let part: Vec<PatientScore> =
                    serde_json::from_value(v["scores"].clone()).map_err(|e| {
                        Error::config(
                            result_path(dir, job.index).display().to_string(),
                            format!("`scores`: {e}"),
                        )
                    })?;
                groups[at].1.extend(part);
            }
            None => missing.push(job.index.to_string()),
        }
    }
    if !missing.is_empty() {
        return Err(Error::invalid(
            "DIR",
            dir.display(),
            format!(
                "jobs {} have no ok result: run them first (`sweep run DIR --workers N` or \
                 `sweep slurm DIR`)",
                missing.join(", ")
            ),
        ));
    }
    for (b, scores) in &groups {
        let expected = HELD_OUT_FIRST_SEED..;
        if scores.len() != b.total_patients
            || scores.iter().zip(expected).any(|(s, seed)| s.seed != seed)
        {
            return Err(Error::config(
                dir.join("results").display().to_string(),
                format!(
                    "the shards of `{}` hold {} patients' scores, not the {} consecutive \
                     held-out ones planned",
                    b.name(),
                    scores.len(),
                    b.total_patients
                ),
            ));
        }
    }
    let b0 = groups[0].0.clone();
    let (suite, env) = (b0.suite, b0.env);
    let is_yardstick = |b: &BenchShard| plan.yardsticks.is_some() && b.agent.is_none();
    let (file, path, patients) = match &plan.yardsticks {
        Some(y) => {
            let of = |want: Yardstick| {
                groups
                    .iter()
                    .find(|(b, _)| b.agent.is_none() && b.controller == Some(want))
                    .map(|(_, s)| ScoreColumns::of(want, s))
            };
            let mut scores = Vec::new();
            for &want in suite.yardsticks() {
                scores.push(of(want).ok_or_else(|| {
                    Error::config(
                        dir.join("plan.json").display().to_string(),
                        format!("plans no job of the yardstick `{}`", want.name()),
                    )
                })?);
            }
            let mode = match y.mode {
                YardsticksMode::Tune => "tune",
                YardsticksMode::Recompute => "recompute",
            };
            let file = Yardsticks {
                suite,
                command: format!(
                    "neuroretract sweep plan with [bench] suite = \"{}\", env = \"{}\", \
                     yardsticks = \"{mode}\", patients = {}, oracle_patients = {}; sweep run; \
                     sweep report",
                    suite.name(),
                    env.name(),
                    y.patients,
                    y.oracle_patients
                ),
                commit: crate::bench::commit(),
                training_patients: y.training_patients,
                params: y.params.clone(),
                env,
                scores,
                oracle: (y.oracle_patients > 0)
                    .then(|| of(Yardstick::Oracle))
                    .flatten(),
            };
            (file, dir.join("yardsticks.json"), y.patients)
        }
        None => (
            Yardsticks::load_for(suite, env)?,
            crate::bench::yardsticks_path(suite, env),
            b0.total_patients,
        ),
    };
    let names: Vec<String> = groups
        .iter()
        .filter(|(b, _)| !is_yardstick(b))
        .map(|(b, _)| b.name())
        .collect();
    let scored: Vec<(&str, &[PatientScore])> = groups
        .iter()
        .filter(|(b, _)| !is_yardstick(b))
        .zip(&names)
        .map(|((_, s), name)| (name.as_str(), s.as_slice()))
        .collect();
    let (card, dist) =
        crate::bench::scorecard_of_file(suite, env, &file, &path, patients, &scored)?;
    // A learner's seeds: the spread of their means over the agents.
    let agents: Vec<&[PatientScore]> = groups
        .iter()
        .filter(|(b, _)| b.agent.is_some())
        .map(|(_, s)| s.as_slice())
        .collect();
    let over_agents = (agents.len() >= 2).then(|| {
        let mean = |s: &[PatientScore], f: &dyn Fn(&PatientScore) -> f64| {
            s.iter().map(f).sum::<f64>() / s.len() as f64
        };
        let spread = |v: Vec<f64>| {
            let n = v.len() as f64;
            let m = v.iter().sum::<f64>() / n;
            let sd = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
            let h = t975(v.len() - 1) * sd / n.sqrt();
            json!({ "mean": m, "sd": sd, "ci95": [m - h, m + h], "per_agent": v })
        };
        json!({
            "agents": agents.len(),
            "j_mean": spread(agents.iter().map(|s| mean(s, &|p| p.j)).collect()),
            "success_rate": spread(
                agents
                    .iter()
                    .map(|s| mean(s, &|p| f64::from(u8::from(p.success))))
                    .collect()
            ),
        })
    });
    let mut table = crate::bench::scorecard::table(&card);
    let mut page = crate::bench::scorecard::page(
        &card,
        &format!("neuroretract sweep report {}", dir.display()),
        &crate::bench::commit(),
    );
    if let Some(o) = &over_agents {
        let j = &o["j_mean"];
        let sr = &o["success_rate"];
        let line = format!(
            "Over the {} agents (a learner's seeds): J mean {:.4e} s (sd {:.3e}, 95% t \
             interval [{:.4e}, {:.4e}]); success {:.1}% (sd {:.1} points).\n",
            o["agents"],
            j["mean"].as_f64().unwrap_or(f64::NAN),
            j["sd"].as_f64().unwrap_or(f64::NAN),
            j["ci95"][0].as_f64().unwrap_or(f64::NAN),
            j["ci95"][1].as_f64().unwrap_or(f64::NAN),
            100.0 * sr["mean"].as_f64().unwrap_or(f64::NAN),
            100.0 * sr["sd"].as_f64().unwrap_or(f64::NAN),
        );
        table.push_str(&line);
        page.push('\n');
        page.push_str(&line);
    }
    if plan.yardsticks.is_some() {
        // Compact, as `bench tune` writes it.
        let text = serde_json::to_string(&file)
            .map_err(|e| Error::invalid("yardsticks", "?", e.to_string()))?;
        run_dir::write_atomic(&files[3], format!("{text}\n").as_bytes())?;
    }
    let mut report = json!({ "bench": card, "table": table, "jobs": plan.jobs.len() });
    // report.json: the scorecard, with the spread over the agents beside it.
    let mut written = report["bench"].clone();
    if let Some(o) = over_agents {
        written["over_agents"] = o.clone();
        report["over_agents"] = o;
    }
    run_dir::write_json(&files[0], &written)?;
    crate::bench::figure(&card, &dist, &files[1])?;
    run_dir::write_atomic(&files[2], page.as_bytes())?;
    Ok(report)
}

/// The report as a text table.
pub fn report_table(report: &serde_json::Value) -> String {
    if let Some(t) = report["table"].as_str() {
        return t.to_string();
    }
    let mut s = format!(
        "{:<44} {:>5} {:>7} {:>10} {:>22} {:>8} {:>9}\n",
        "configuration", "runs", "failed", "J/J_eq1", "95% interval", "success", "wall (s)"
    );
    for r in report["configurations"].as_array().into_iter().flatten() {
        let ci = r["J_ratio_ci95"]
            .as_array()
            .map(|a| {
                format!(
                    "{:.4} - {:.4}",
                    a[0].as_f64().unwrap_or(f64::NAN),
                    a[1].as_f64().unwrap_or(f64::NAN)
                )
            })
            .unwrap_or_else(|| "-".into());
        s.push_str(&format!(
            "{:<44} {:>5} {:>7} {:>10} {:>22} {:>7.1}% {:>9.2}\n",
            r["config_id"].as_str().unwrap_or(""),
            r["runs"].as_u64().unwrap_or(0),
            r["failed"].as_u64().unwrap_or(0),
            r["J_ratio_mean"]
                .as_f64()
                .map_or("-".into(), |v| format!("{v:.4}")),
            ci,
            100.0 * r["success_rate"].as_f64().unwrap_or(0.0),
            r["wall_s_mean"].as_f64().unwrap_or(0.0),
        ));
    }
    if let Some(m) = report["missing"].as_array().filter(|m| !m.is_empty()) {
        s.push_str(&format!("missing results: jobs {m:?}\n"));
    }
    s
}
