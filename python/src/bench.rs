//! `neuroretract.bench.score` on the Rust side: a Python policy scored on a
//! suite's held-out patients, as `neuroretract bench` scores a controller.
//! A batch of patients is stepped together: the policy is called once per
//! control step on the batch's observations (what the Gymnasium
//! environments show), then the patients step on threads with the GIL
//! released. Each patient is a [`PatientEpisode`], the episode the command
//! line runs, so a policy scores here what the same controller scores there.

use neuroretract::bench::{
    cached_yardsticks, scorecard, scorecard_and_distributions, PatientEpisode, PatientScore, Suite,
    Yardsticks, MAX_PATIENTS,
};
use neuroretract::env::{BuiltEnv, EnvKind};
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::*;

/// Patients stepped together by default (one policy call serves them all).
const DEFAULT_BATCH: u64 = 1000;

/// The suites' names, in the scorecard's order.
#[pyfunction]
pub(crate) fn bench_suites() -> Vec<&'static str> {
    Suite::ALL.iter().map(|s| s.name()).collect()
}

/// The yardsticks of `suite`, in the scorecard's order (the oracle last,
/// on the surgery suites).
#[pyfunction]
pub(crate) fn bench_yardsticks(suite: &str) -> PyResult<Vec<&'static str>> {
    let suite: Suite = suite.parse().map_err(py_err)?;
    Ok(suite.yardstick_names())
}

/// The configuration of `suite`'s task as TOML (what its environments and
/// `--config` files resolve to).
#[pyfunction]
pub(crate) fn bench_suite_config(suite: &str) -> PyResult<String> {
    let suite: Suite = suite.parse().map_err(py_err)?;
    Ok(suite.config().to_toml())
}

/// Score `policy` (a callable on a batch of observations, `B x obs_dim`
/// float32, returning `B` or `B x action_dim` actions in `[-1, 1]`) on the
/// first `patients` held-out patients of `suite` in `env`, beside the
/// suite's yardsticks. Returns the scorecard as JSON, as the table the
/// command line prints, and the policy's per-patient scores as JSON.
#[pyfunction]
#[pyo3(signature = (suite, policy, patients=None, env="kinematic", batch=None, recompute=false, name="policy", png=None, force=false, out=None, page=None, command=None))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn bench_score(
    py: Python<'_>,
    suite: &str,
    policy: &Bound<'_, PyAny>,
    patients: Option<&Bound<'_, PyAny>>,
    env: &str,
    batch: Option<&Bound<'_, PyAny>>,
    recompute: bool,
    name: &str,
    png: Option<std::path::PathBuf>,
    force: bool,
    out: Option<std::path::PathBuf>,
    page: Option<std::path::PathBuf>,
    command: Option<String>,
) -> PyResult<(String, String, String)> {
    let suite: Suite = suite.parse().map_err(py_err)?;
    let kind = if parse_env_kind(env)? {
        EnvKind::Arm
    } else {
        EnvKind::Kinematic
    };
    if !policy.is_callable() {
        return Err(pyo3::exceptions::PyTypeError::new_err(format!(
            "policy: a {} is not callable (pass a function of a batch of observations or an \
             object with Stable-Baselines3's predict)",
            policy.get_type().name()?
        )));
    }
    let n = match patients {
        Some(v) => int_arg("patients", v, 1, MAX_PATIENTS as u64)? as usize,
        None => suite.default_patients(kind),
    };
    let batch = match batch {
        Some(v) => int_arg("batch", v, 1, MAX_PATIENTS as u64)? as usize,
        None => DEFAULT_BATCH as usize,
    }
    .min(n);
    // Every output is checked before any work, so nothing is written half.
    for (arg, path) in [("png", &png), ("out", &out), ("page", &page)] {
        if let Some(path) = path {
            neuroretract::run::dir::refuse_existing(arg, [path.as_path()], force)
                .map_err(py_err)?;
        }
    }
    // The yardsticks first: a missing or short file is refused before any work.
    let file = Yardsticks::load_for(suite, kind).map_err(py_err)?;
    if !recompute {
        cached_yardsticks(suite, kind, &file, n).map_err(py_err)?;
    }
    let config = suite.config();
    let seeds = suite.held_out(n);
    let mut scores = Vec::with_capacity(n);
    for chunk in seeds.chunks(batch) {
        scores.extend(score_batch(py, suite, kind, &config, chunk, policy)?);
    }
    let (card, distributions) = py
        .detach(|| {
            scorecard_and_distributions(suite, kind, &file, n, Some((name, &scores)), recompute)
        })
        .map_err(py_err)?;
    if let Some(png) = &png {
        neuroretract::bench::figure(&card, &distributions, png).map_err(py_err)?;
    }
    let json = serde_json::to_string_pretty(&card)
        .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
    let per_patient = serde_json::to_string(&scores)
        .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
    if let Some(out) = &out {
        neuroretract::run::dir::write_atomic(out, json.as_bytes()).map_err(py_err)?;
    }
    if let Some(page) = &page {
        let command = command.as_deref().unwrap_or("neuroretract.bench.score");
        let text = scorecard::page(&card, command, &neuroretract::bench::commit());
        neuroretract::run::dir::write_atomic(page, text.as_bytes()).map_err(py_err)?;
    }
    Ok((json, scorecard::table(&card), per_patient))
}

/// One patient of a batch: its environment and its episode.
struct Patient {
    sim: BuiltEnv,
    episode: PatientEpisode,
    /// The blade speed (m/s) and tilt (rad) of the next step.
    command: (f64, Option<f64>),
}

/// Score the patients `seeds` together: one policy call per control step.
fn score_batch(
    py: Python<'_>,
    suite: Suite,
    kind: EnvKind,
    config: &neuroretract::config::Config,
    seeds: &[u64],
    policy: &Bound<'_, PyAny>,
) -> PyResult<Vec<PatientScore>> {
    let mut patients: Vec<Patient> = py
        .detach(|| {
            seeds
                .iter()
                .map(|&seed| {
                    let mut sim = kind.build(config, None)?;
                    let episode = PatientEpisode::begin(suite, sim.env(), seed);
                    Ok(Patient {
                        sim,
                        episode,
                        command: (0.0, None),
                    })
                })
                .collect::<neuroretract::Result<Vec<_>>>()
        })
        .map_err(py_err)?;
    let task = patients[0].sim.env_ref().task().clone();
    let dim = patients[0].sim.env_ref().obs_dim();
    let a_dim = if task.tilt_max_rad().is_some() { 2 } else { 1 };
    let b = patients.len();
    let asarray = py.import("numpy")?.getattr("asarray")?;
    let kwargs = PyDict::new(py);
    kwargs.set_item("dtype", "float64")?;
    let threads = std::thread::available_parallelism()
        .map_or(1, |t| t.get())
        .min(b);
    let mut step = 0usize;
    while patients.iter().any(|p| !p.episode.done()) {
        py.check_signals()?;
        let mut flat = Vec::with_capacity(b * dim);
        for p in &patients {
            flat.extend_from_slice(&obs_array(p.episode.obs())[..dim]);
        }
        let obs = PyArray1::from_vec(py, flat).reshape([b, dim])?;
        let where_ =
            |seed: u64| format!("suite `{}`, patient seed {seed}, step {step}", suite.name());
        let out = policy.call1((obs,)).map_err(|e| {
            let msg = format!("{}: the policy raised", where_(patients[0].episode.seed()));
            let err = PyValueError::new_err(msg);
            err.set_cause(py, Some(e));
            err
        })?;
        let actions = asarray.call((out,), Some(&kwargs)).map_err(|e| {
            PyValueError::new_err(format!(
                "{}: the policy's output is not an array of numbers ({e})",
                where_(patients[0].episode.seed())
            ))
        })?;
        let actions: PyReadonlyArrayDyn<'_, f64> = actions.extract()?;
        let shape = actions.shape().to_vec();
        if !(shape == [b, a_dim] || (a_dim == 1 && shape == [b])) {
            let expected = if a_dim == 1 {
                format!("({b},) or ({b}, 1)")
            } else {
                format!("({b}, {a_dim})")
            };
            return Err(PyValueError::new_err(format!(
                "{}: the policy returned actions of shape {shape:?} for {b} observations \
                 (expected {expected}: one row per observation, {a_dim} action(s) in [-1, 1])",
                where_(patients[0].episode.seed())
            )));
        }
        let actions: Vec<f64> = actions.as_array().iter().copied().collect();
        for (k, p) in patients.iter_mut().enumerate() {
            if p.episode.done() {
                continue;
            }
            let row = &actions[a_dim * k..a_dim * (k + 1)];
            if let Some(bad) = row.iter().find(|u| !u.is_finite()) {
                return Err(PyValueError::new_err(format!(
                    "{}: the policy's action {bad} is not finite",
                    where_(p.episode.seed())
                )));
            }
            // The Gymnasium environments' mapping: `u` clipped to [-1, 1],
            // `a = (u + 1) / 2`, the task's speed of `a`; the tilt `w` of
            // the task's range.
            let obs = p.episode.obs();
            let v = task.speed_of_action(normalised(row[0]), obs.x_m, obs.x_d_m);
            let tilt = task
                .tilt_max_rad()
                .filter(|_| a_dim == 2)
                .map(|max| row[1].clamp(-1.0, 1.0) * max);
            p.command = (v, tilt);
        }
        py.detach(|| step_all(&mut patients, threads));
        step += 1;
    }
    Ok(patients.iter().map(|p| p.episode.score()).collect())
}

/// One control step of every running patient, over `threads` threads.
fn step_all(patients: &mut [Patient], threads: usize) {
    let per = patients.len().div_ceil(threads.max(1));
    std::thread::scope(|s| {
        for chunk in patients.chunks_mut(per.max(1)) {
            s.spawn(move || {
                for p in chunk {
                    let (v, tilt) = p.command;
                    p.episode.step(p.sim.env(), v, tilt);
                }
            });
        }
    });
}
