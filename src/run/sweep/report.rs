//! The report of a sweep: per configuration, the mean and 95% interval of
//! `J_ratio`, the success rate and wall time; a bench sweep's one
//! scorecard of all its shards.

use std::collections::BTreeMap;
use std::path::Path;

use serde_json::json;

use super::{load_plan, ok_result, result_path, BenchShard, Job};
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
    let jobs = load_plan(dir)?;
    if let Some(Some(b)) = jobs.first().map(|j| j.bench.clone()) {
        return bench_report(dir, &jobs, &b, force);
    }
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
/// scorecard beside the suite's yardsticks (`report.json`, the table,
/// `report.md` and `report.png`). Refused while a shard has no `ok`
/// result, naming them.
fn bench_report(
    dir: &Path,
    jobs: &[Job],
    b: &BenchShard,
    force: bool,
) -> Result<serde_json::Value> {
    let files = ["report.json", "report.png", "report.md"].map(|f| dir.join(f));
    run_dir::refuse_existing("DIR", files.iter().map(|p| p.as_path()), force)?;
    let mut scores: Vec<crate::bench::PatientScore> = Vec::with_capacity(b.total_patients);
    let mut missing = Vec::new();
    for job in jobs {
        match ok_result(dir, job.index) {
            Some(line) => {
                let v: serde_json::Value = serde_json::from_str(&line).map_err(|e| {
                    Error::config(
                        result_path(dir, job.index).display().to_string(),
                        e.to_string(),
                    )
                })?;
                let part: Vec<crate::bench::PatientScore> =
                    serde_json::from_value(v["scores"].clone()).map_err(|e| {
                        Error::config(
                            result_path(dir, job.index).display().to_string(),
                            format!("`scores`: {e}"),
                        )
                    })?;
                scores.extend(part);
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
    let expected = crate::bench::HELD_OUT_FIRST_SEED..;
    if scores.len() != b.total_patients
        || scores.iter().zip(expected).any(|(s, seed)| s.seed != seed)
    {
        return Err(Error::config(
            dir.join("results").display().to_string(),
            format!(
                "the shards hold {} patients' scores, not the {} consecutive held-out ones planned",
                scores.len(),
                b.total_patients
            ),
        ));
    }
    let file = crate::bench::Yardsticks::load_for(b.suite, b.env)?;
    let name = b.name();
    let (card, dist) = crate::bench::scorecard_and_distributions(
        b.suite,
        b.env,
        &file,
        b.total_patients,
        Some((&name, &scores)),
        false,
    )?;
    let table = crate::bench::scorecard::table(&card);
    let page = crate::bench::scorecard::page(
        &card,
        &format!("neuroretract sweep report {}", dir.display()),
        &crate::bench::commit(),
    );
    run_dir::write_json(&files[0], &card)?;
    crate::bench::figure(&card, &dist, &files[1])?;
    run_dir::write_atomic(&files[2], page.as_bytes())?;
    Ok(json!({ "bench": card, "table": table, "jobs": jobs.len() }))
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
