//! Running a planned sweep: one job in-process, the missing jobs over a
//! process pool, or the whole plan as a Slurm array.

use std::path::Path;
use std::time::Instant;

use serde_json::json;

use super::{bench_shard, job_config, load_plan, ok_result, result_path, Job};
use crate::error::{Error, Result};
use crate::run::dir as run_dir;

/// Run job `index` of the sweep in `dir`; its result line (also written to
/// `results/I.json`). A job with an `ok` result is not run again unless
/// `force`; a failed one is run again. A job that fails records its error
/// in its result and returns [`Error::Failed`] (exit code 1).
pub fn run_job(dir: &Path, index: usize, force: bool) -> Result<String> {
    let jobs = load_plan(dir)?;
    let job = jobs
        .get(index)
        .ok_or_else(|| {
            Error::invalid(
                "--index",
                index,
                format!("the plan has {} jobs", jobs.len()),
            )
        })?
        .clone();
    let path = result_path(dir, index);
    if !force {
        if let Some(line) = ok_result(dir, index) {
            return Ok(line);
        }
    }
    let start = Instant::now();
    let outcome = match &job.bench {
        Some(b) => bench_shard(b),
        None => train_and_evaluate(dir, &job),
    };
    let base = json!({
        "index": job.index,
        "config_id": job.config_id,
        "preset": job.preset,
        "seed": job.seed,
        "overrides": job.overrides,
    });
    let mut line = base.as_object().cloned().unwrap_or_default();
    let failure = match outcome {
        Ok(fields) => {
            line.insert("status".into(), json!("ok"));
            line.extend(fields);
            None
        }
        Err(e) => {
            line.insert("status".into(), json!("failed"));
            line.insert("error".into(), json!(e.to_string()));
            Some(e.to_string())
        }
    };
    line.insert("wall_s".into(), json!(start.elapsed().as_secs_f64()));
    let text = serde_json::to_string(&line).map_err(|e| Error::Write {
        path: path.display().to_string(),
        message: e.to_string(),
    })?;
    // A run of this job killed inside its write left its temporary file.
    crate::atomic::remove_stale_temporaries(&path);
    run_dir::write_atomic(&path, format!("{text}\n").as_bytes())?;
    match failure {
        None => Ok(text),
        Some(message) => Err(Error::Failed {
            what: format!("sweep job {index}"),
            message: format!("{message} (recorded in {})", path.display()),
        }),
    }
}

fn train_and_evaluate(dir: &Path, job: &Job) -> Result<serde_json::Map<String, serde_json::Value>> {
    let source = dir.join("jobs").join(format!("{}.toml", job.index));
    let (config, train_cfg) = job_config(job, &source.display().to_string())?;
    let (out, result) =
        crate::run::trial::train_and_evaluate(&config, &train_cfg, job.seed, job.eval_episodes)?;
    let run = dir.join("runs").join(job.index.to_string());
    run_dir::prepare(&run, true)?;
    run_dir::save_agent_with_config(
        out.kept(),
        &config,
        &train_cfg,
        &run.join("agent.safetensors"),
    )?;
    run_dir::write_config(&run, &config, &train_cfg)?;
    run_dir::write_json(&run.join("summary.json"), &out.summary)?;
    match serde_json::to_value(&result) {
        Ok(serde_json::Value::Object(m)) => Ok(m),
        _ => Ok(serde_json::Map::new()),
    }
}

/// Run every job without a result (all with `force`) over `workers`
/// processes of the `neuroretract` binary `exe` (`sweep run DIR --index
/// I`). A failed job does not stop the others. Returns a one-line account.
pub fn run_workers(exe: &Path, dir: &Path, workers: usize, force: bool) -> Result<String> {
    if workers == 0 {
        return Err(Error::invalid("--workers", 0, "at least 1"));
    }
    let jobs = load_plan(dir)?;
    let pending: Vec<usize> = jobs
        .iter()
        .map(|j| j.index)
        .filter(|&i| force || ok_result(dir, i).is_none())
        .collect();
    let started = pending.len();
    let mut queue = pending.into_iter();
    let mut running: Vec<(usize, std::process::Child)> = Vec::new();
    let mut failed = Vec::new();
    let start = Instant::now();
    loop {
        while running.len() < workers {
            let Some(i) = queue.next() else { break };
            let mut cmd = std::process::Command::new(exe);
            cmd.args(["sweep", "run"])
                .arg(dir)
                .args(["--index", &i.to_string()]);
            if force {
                cmd.arg("--force");
            }
            let child = cmd
                .stdout(std::process::Stdio::null())
                .spawn()
                .map_err(|e| Error::Io {
                    path: exe.display().to_string(),
                    message: e.to_string(),
                })?;
            running.push((i, child));
        }
        if running.is_empty() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
        let mut k = 0;
        while k < running.len() {
            match running[k].1.try_wait() {
                Ok(Some(status)) => {
                    let (i, _) = running.swap_remove(k);
                    if !status.success() {
                        failed.push(i);
                    }
                }
                Ok(None) => k += 1,
                Err(_) => {
                    let (i, _) = running.swap_remove(k);
                    failed.push(i);
                }
            }
        }
    }
    let summary = format!(
        "{} jobs run in {:.1} s on {workers} workers",
        started,
        start.elapsed().as_secs_f64()
    );
    if failed.is_empty() {
        return Ok(format!("sweep: {summary}"));
    }
    failed.sort_unstable();
    Err(Error::Failed {
        what: format!("sweep jobs {failed:?}"),
        message: format!(
            "{summary}; {} of them failed (their errors are in {}; `sweep run` \
             again runs the failed jobs and skips the others)",
            failed.len(),
            dir.join("results").display()
        ),
    })
}

/// What each job of a Slurm array asks for.
#[derive(Clone, Copy, Debug)]
pub struct SlurmResources {
    /// CPUs per job, 1 to 1024.
    pub cpus: u32,
    /// Memory per job, MB, 64 to 16 777 216 (Slurm reads 0 as the whole node's).
    pub mem_mb: u32,
    /// Time limit per job, minutes, 1 to 525 600 (a year; Slurm reads 0 as none).
    pub time_min: u32,
}

impl SlurmResources {
    /// Each resource within its range, or an error naming the option.
    pub fn validate(&self) -> Result<()> {
        let check = |flag: &str, v: u32, lo: u32, hi: u32, why: &str| {
            if (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err(Error::invalid(
                    flag,
                    v,
                    format!("must be from {lo} to {hi}{why}"),
                ))
            }
        };
        check("--cpus", self.cpus, 1, 1024, "")?;
        check(
            "--mem-mb",
            self.mem_mb,
            64,
            16_777_216,
            " (Slurm reads --mem=0 as all of a node's memory)",
        )?;
        check(
            "--time-min",
            self.time_min,
            1,
            525_600,
            " (Slurm reads --time=0 as no limit)",
        )
    }
}

/// `dir/slurm.sh`: an `sbatch --array` script over the plan's jobs asking
/// `res` each; submitted with `sbatch` when it is on `PATH` and `no_submit`
/// is false. An existing `slurm.sh` is replaced only when `force`.
pub fn slurm(dir: &Path, res: SlurmResources, no_submit: bool, force: bool) -> Result<()> {
    res.validate()?;
    let SlurmResources {
        cpus,
        mem_mb,
        time_min,
    } = res;
    let jobs = load_plan(dir)?;
    run_dir::refuse_existing("DIR", [dir.join("slurm.sh").as_path()], force)?;
    let exe = std::env::current_exe().map_err(|e| Error::Io {
        path: "the neuroretract binary".into(),
        message: e.to_string(),
    })?;
    let dir_abs = std::fs::canonicalize(dir).map_err(|e| Error::Io {
        path: dir.display().to_string(),
        message: e.to_string(),
    })?;
    let logs = dir_abs.join("logs");
    run_dir::prepare_folder(&logs)?;
    let script = format!(
        "#!/bin/bash\n\
         #SBATCH --job-name=neuroretract-sweep\n\
         #SBATCH --array=0-{last}\n\
         #SBATCH --cpus-per-task={cpus}\n\
         #SBATCH --mem={mem_mb}M\n\
         #SBATCH --time={time_min}\n\
         #SBATCH --output={logs}/%a.out\n\
         set -euo pipefail\n\
         exec \"{exe}\" sweep run \"{dir}\" --index \"$SLURM_ARRAY_TASK_ID\"\n",
        last = jobs.len().saturating_sub(1),
        logs = logs.display(),
        exe = exe.display(),
        dir = dir_abs.display(),
    );
    let path = dir.join("slurm.sh");
    run_dir::write_atomic(&path, script.as_bytes())?;
    println!("wrote {}", path.display());
    let has_sbatch = std::process::Command::new("sbatch")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !no_submit && has_sbatch {
        let out = std::process::Command::new("sbatch")
            .arg(&path)
            .output()
            .map_err(|e| Error::Io {
                path: "sbatch".into(),
                message: e.to_string(),
            })?;
        if !out.status.success() {
            return Err(Error::Write {
                path: path.display().to_string(),
                message: format!("sbatch: {}", String::from_utf8_lossy(&out.stderr).trim()),
            });
        }
        print!("{}", String::from_utf8_lossy(&out.stdout));
    } else if !no_submit {
        println!(
            "sbatch is not installed: submit with `sbatch {}`",
            path.display()
        );
    }
    Ok(())
}
