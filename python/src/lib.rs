//! `neuroretract._core`: the Rust side of the Python package. One
//! [`Core`] is one environment of the library (the kinematic model or the
//! rapier arm) with the bookkeeping `neuroretract eval` does per episode;
//! [`VecCore`] steps many of them on a small spinning thread pool with the GIL released.
//! The Python classes in `neuroretract/` wrap these in the Gymnasium API.
//!
//! Actions cross the boundary as `u` in `[-1, 1]`: the learner's normalised
//! action is `a = (u + 1) / 2` in `[0, 1]` (what the Rust actor outputs), and
//! the task turns `a` into a blade speed exactly as the Rust agent does
//! ([`Task::speed_of_action`]).

use std::path::PathBuf;

use neuroretract::agent::{checkpoint, Policy};
use neuroretract::env::{Fault, MAX_OBS};
use neuroretract::safety::Intervention;
use neuroretract::task::{Task, Termination};

use numpy::{PyArray1, PyArray2, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// The preset names, in the order the documentation lists them.
mod bench;
mod convert;
mod fields;
mod single;
mod vector;

use convert::*;
use fields::*;
use single::*;
use vector::*;

// ---------------------------------------------------------------- agent

/// The Rust agent's normalised actions `a` in `[0, 1]` for each row of
/// `features` (N x obs_dim), computed by `agent::Policy` one observation at
/// a time, as the agent acts in `neuroretract eval`: N of them, or N x 2
/// (the speed's and the tilt's) for an agent that also sets the tilt.
#[pyfunction]
fn policy_actions<'py>(
    py: Python<'py>,
    checkpoint: PathBuf,
    features: PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, PyAny>> {
    let actor = checkpoint::load_actor(&checkpoint).map_err(|e| py_err(e.into()))?;
    let shape = features.shape();
    if shape[1] != actor.obs_dim() {
        return Err(PyValueError::new_err(format!(
            "{}: the actor reads {} features, got {}",
            checkpoint.display(),
            actor.obs_dim(),
            shape[1]
        )));
    }
    let rows: Vec<Vec<f64>> = features
        .as_array()
        .rows()
        .into_iter()
        .map(|r| r.to_vec())
        .collect();
    let m = actor.act_dim();
    let mut policy = Policy::new(actor, &Task::default());
    if m == 1 {
        return Ok(
            PyArray1::from_vec(py, rows.iter().map(|r| policy.action(r)).collect()).into_any(),
        );
    }
    let rows: Vec<Vec<f64>> = rows.iter().map(|r| policy.actions(r).to_vec()).collect();
    Ok(PyArray2::from_vec2(py, &rows)
        .map_err(|e| PyValueError::new_err(e.to_string()))?
        .into_any())
}

/// Resolve a configuration as `neuroretract eval` would and return it as
/// TOML (raises the same errors the environments raise).
#[pyfunction]
#[pyo3(signature = (preset=None, config=None, x_desired=None, default_preset="variational", packaged_table=None))]
fn resolve_config(
    preset: Option<&str>,
    config: Option<PathBuf>,
    x_desired: Option<f64>,
    default_preset: &str,
    packaged_table: Option<PathBuf>,
) -> PyResult<String> {
    Ok(resolve(
        preset,
        config.as_deref(),
        x_desired,
        default_preset,
        packaged_table.as_deref(),
    )?
    .to_toml())
}

/// A Python value of an override as TOML: bool, int, float or str.
fn toml_value(key: &str, v: &Bound<'_, PyAny>) -> PyResult<toml::Value> {
    if let Ok(b) = v.extract::<bool>() {
        if v.is_instance_of::<pyo3::types::PyBool>() {
            return Ok(toml::Value::Boolean(b));
        }
    }
    if v.is_instance_of::<pyo3::types::PyInt>() {
        return Ok(toml::Value::Integer(v.extract::<i64>()?));
    }
    if let Ok(f) = v.extract::<f64>() {
        return Ok(toml::Value::Float(f));
    }
    if let Ok(s) = v.extract::<String>() {
        return Ok(toml::Value::String(s));
    }
    Err(PyValueError::new_err(format!(
        "override `{key}`: a bool, int, float or str, found {}",
        v.get_type().name()?
    )))
}

/// One trial, in-process with the GIL released: `preset` patched by the
/// dotted `overrides` (`{"train.agent.tau": 0.01}`), trained on the
/// kinematic environment from `seed`, the kept agent evaluated on
/// `eval_episodes` seeds of its own task against Eq. 1. Returns `J_ratio`
/// (mean `J / J_eq1`), `success_rate`, `episodes`, `train_episodes`,
/// `train_wall_s`, `eval_wall_s`.
#[pyfunction]
#[pyo3(signature = (preset, overrides=None, seed=None, eval_episodes=None))]
fn train_eval<'py>(
    py: Python<'py>,
    preset: &str,
    overrides: Option<&Bound<'py, PyDict>>,
    seed: Option<&Bound<'py, PyAny>>,
    eval_episodes: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    // Defaults: seed 0, 10 evaluation episodes.
    let seed = seed.map_or(Ok(0), |v| int_arg("seed", v, 0, u64::MAX))?;
    let eval_episodes = eval_episodes.map_or(Ok(10), |v| {
        int_arg(
            "eval_episodes",
            v,
            1,
            neuroretract::run::trial::MAX_EVAL_EPISODES,
        )
    })?;
    let preset = parse_preset(preset)?;
    let mut map = std::collections::BTreeMap::new();
    if let Some(d) = overrides {
        for (k, v) in d.iter() {
            let key: String = k.extract()?;
            map.insert(key.clone(), toml_value(&key, &v)?);
        }
    }
    let (config, train_cfg) =
        neuroretract::run::resolve::resolve_overrides(preset, &map, "overrides").map_err(py_err)?;
    let result = py
        .detach(|| {
            neuroretract::run::trial::train_and_evaluate(&config, &train_cfg, seed, eval_episodes)
        })
        .map_err(py_err)?
        .1;
    let d = PyDict::new(py);
    d.set_item("J_ratio", result.j_ratio)?;
    d.set_item("success_rate", result.success_rate)?;
    d.set_item("episodes", result.episodes)?;
    d.set_item("train_episodes", result.train_episodes)?;
    d.set_item("train_wall_s", result.train_wall_s)?;
    d.set_item("eval_wall_s", result.eval_wall_s)?;
    Ok(d)
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(train_eval, m)?)?;
    m.add_class::<Core>()?;
    m.add_class::<VecCore>()?;
    m.add_function(wrap_pyfunction!(policy_actions, m)?)?;
    m.add_function(wrap_pyfunction!(resolve_config, m)?)?;
    m.add_function(wrap_pyfunction!(bench::bench_score, m)?)?;
    m.add_function(wrap_pyfunction!(bench::bench_suites, m)?)?;
    m.add_function(wrap_pyfunction!(bench::bench_yardsticks, m)?)?;
    m.add_function(wrap_pyfunction!(bench::bench_suite_config, m)?)?;
    m.add("PRESETS", neuroretract::task::Preset::names())?;
    let with_none = |names: Vec<&'static str>| [vec![""], names].concat();
    m.add(
        "TERMINATIONS",
        with_none(Termination::ALL.iter().map(|t| t.name()).collect()),
    )?;
    m.add(
        "INTERVENTIONS",
        with_none(Intervention::ALL.iter().map(|i| i.name()).collect()),
    )?;
    m.add("FAULTS", with_none(Fault::KINDS.to_vec()))?;
    m.add("MAX_OBS", MAX_OBS)?;
    m.add("X_D_REF_M", neuroretract::env::X_D_REF_M)?;
    m.add("RELEASE_TIME_REF_S", neuroretract::env::RELEASE_TIME_REF_S)?;
    Ok(())
}
