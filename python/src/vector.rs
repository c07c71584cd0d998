//! The vector environment ([`VecCore`]): many [`EnvState`]s stepped on a
//! small spinning thread pool with the GIL released.

use neuroretract::env::MAX_OBS;
use neuroretract::pool::{block_range, SendPtr, SpinPool};
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;

use crate::*;

/// N environments stepped on a thread pool, for `neuroretract.RetractVectorEnv`.
#[pyclass(module = "neuroretract._core")]
pub(crate) struct VecCore {
    pub(crate) envs: std::sync::Mutex<Vec<EnvState>>,
    pub(crate) pool: SpinPool,
    pub(crate) dim: usize,
    /// Actions per environment (2 with the task's tilt control).
    pub(crate) action_dim: usize,
    pub(crate) clinical: bool,
    /// Gymnasium's NEXT_STEP (true) or SAME_STEP (false) autoreset.
    pub(crate) next_step: bool,
    /// Environments whose episode ended in the last step (NEXT_STEP: the
    /// next step resets them instead of stepping).
    pub(crate) pending: Vec<bool>,
    /// A step panicked: the environments are in an unknown state, and steps
    /// are refused until `reset`.
    pub(crate) poisoned: bool,
}

#[pymethods]
impl VecCore {
    #[new]
    #[pyo3(signature = (num_envs, env, preset=None, config=None, x_desired=None, default_preset="variational", packaged_table=None, num_threads=None, autoreset="next_step"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        num_envs: usize,
        env: &str,
        preset: Option<&str>,
        config: Option<PathBuf>,
        x_desired: Option<f64>,
        default_preset: &str,
        packaged_table: Option<PathBuf>,
        num_threads: Option<usize>,
        autoreset: &str,
    ) -> PyResult<Self> {
        if num_envs == 0 {
            return Err(PyValueError::new_err("num_envs = 0: must be at least 1"));
        }
        let next_step = match autoreset {
            "next_step" => true,
            "same_step" => false,
            other => {
                return Err(PyValueError::new_err(format!(
                    "autoreset_mode = {other:?}: expected NEXT_STEP or SAME_STEP"
                )))
            }
        };
        let arm = parse_env_kind(env)?;
        let config = resolve(
            preset,
            config.as_deref(),
            x_desired,
            default_preset,
            packaged_table.as_deref(),
        )?;
        let envs = (0..num_envs)
            .map(|_| EnvState::new(&config, arm))
            .collect::<PyResult<Vec<_>>>()?;
        let threads = match num_threads {
            Some(0) => return Err(PyValueError::new_err("num_threads = 0: must be at least 1")),
            Some(n) => n,
            None => std::thread::available_parallelism().map_or(1, |n| n.get()),
        }
        .min(num_envs);
        let pool = SpinPool::new(threads)
            .map_err(|e| PyRuntimeError::new_err(format!("thread pool: {e}")))?;
        let dim = envs[0].sim.env_ref().obs_dim();
        let action_dim = envs[0].action_dim();
        Ok(Self {
            envs: std::sync::Mutex::new(envs),
            pool,
            dim,
            action_dim,
            clinical: config.task.clinical.is_some(),
            next_step,
            pending: vec![false; num_envs],
            poisoned: false,
        })
    }

    /// Observation features per environment.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.dim
    }

    /// Actions per environment: 2 (speed, tilt) with the task's tilt
    /// control, else 1.
    #[getter]
    fn action_dim(&self) -> usize {
        self.action_dim
    }

    #[getter]
    fn num_threads(&self) -> usize {
        self.pool.threads()
    }

    /// Reset every environment, env `i` with `seeds[i]`; returns the
    /// observations (N x dim, float32).
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seeds: Option<Vec<u64>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let n = self.pending.len();
        let seeds = match seeds {
            Some(s) => s,
            None => {
                let envs = self.envs.lock().unwrap_or_else(|p| p.into_inner());
                envs.iter()
                    .map(|e| e.next_seed)
                    .collect::<Option<Vec<u64>>>()
                    .ok_or_else(|| {
                        PyRuntimeError::new_err("an unseeded reset() needs an earlier seeded one")
                    })?
            }
        };
        if seeds.len() != n {
            return Err(PyValueError::new_err(format!(
                "{} seeds for {n} environments",
                seeds.len()
            )));
        }
        let outs = {
            let mut guard = self.envs.lock().unwrap_or_else(|p| p.into_inner());
            let envs: &mut Vec<EnvState> = &mut guard;
            run_on(&mut self.pool, py, envs, |e, k| {
                e.reset(seeds[k], None);
                reset_out(e)
            })?
        };
        // Every environment is in a fresh episode again.
        self.poisoned = false;
        self.pending.iter_mut().for_each(|p| *p = false);
        let obs = self.obs_of(py, &outs, |o| Some(o.obs))?;
        let info = self.info_of(py, &outs)?;
        Ok((obs, info).into_pyobject(py)?.into_any())
    }

    /// One step of every environment with actions `u` (N, in [-1, 1]).
    /// Returns (obs, rewards, terminations, truncations, info arrays).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArrayDyn<'py, f64>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let n = self.pending.len();
        let a_dim = self.action_dim;
        let shape = actions.shape().to_vec();
        // (N, A); with one action per environment also (N,).
        let fits = shape == [n, a_dim] || (a_dim == 1 && shape == [n]);
        if !fits {
            let expected = if a_dim == 1 {
                format!("({n},) or ({n}, 1)")
            } else {
                format!("({n}, {a_dim})")
            };
            return Err(PyValueError::new_err(format!(
                "actions: shape {shape:?} for {n} environments of {a_dim} action(s) each \
                 (expected shape {expected})"
            )));
        }
        let actions: Vec<f64> = actions.as_array().iter().copied().collect();
        let next_step = self.next_step;
        let outs: Vec<Out> = {
            let mut guard = self.envs.lock().unwrap_or_else(|p| p.into_inner());
            let envs: &mut Vec<EnvState> = &mut guard;
            if envs.iter().any(|e| e.next_seed.is_none()) {
                return Err(PyRuntimeError::new_err("step() before reset()"));
            }
            if self.poisoned {
                return Err(PyRuntimeError::new_err(
                    "an environment panicked in an earlier step; call reset() first",
                ));
            }
            let pending = &self.pending;
            let poisoned = &mut self.poisoned;
            run_on(&mut self.pool, py, envs, |e, k| {
                if next_step && pending[k] {
                    let seed = e.next_seed.unwrap_or(0);
                    e.reset(seed, None);
                    return reset_out(e);
                }
                let step = if a_dim == 2 {
                    e.step_tilted(actions[2 * k], Some(actions[2 * k + 1]))
                } else {
                    e.step(actions[k])
                };
                let mut out = step_out(e, &step);
                if !next_step && step.done() {
                    out.final_obs = Some(out.obs);
                    let seed = e.next_seed.unwrap_or(0);
                    e.reset(seed, None);
                    out.obs = obs_array(&e.obs);
                }
                out
            })
            .inspect_err(|_| *poisoned = true)?
        };
        for (p, o) in self.pending.iter_mut().zip(&outs) {
            *p = next_step && (o.terminated || o.truncated);
        }
        let obs = self.obs_of(py, &outs, |o| Some(o.obs))?;
        let reward = PyArray1::from_vec(py, outs.iter().map(|o| o.reward).collect());
        let term = PyArray1::from_vec(py, outs.iter().map(|o| o.terminated).collect());
        let trunc = PyArray1::from_vec(py, outs.iter().map(|o| o.truncated).collect());
        let info = self.info_of(py, &outs)?;
        if !next_step {
            let done: Vec<bool> = outs.iter().map(|o| o.final_obs.is_some()).collect();
            info.set_item("final_obs", self.obs_of(py, &outs, |o| o.final_obs)?)?;
            info.set_item("_final_obs", PyArray1::from_vec(py, done))?;
        }
        Ok((obs, reward, term, trunc, info)
            .into_pyobject(py)?
            .into_any())
    }

    /// Every environment's current episode seed.
    fn seeds(&self) -> Vec<u64> {
        let envs = self.envs.lock().unwrap_or_else(|p| p.into_inner());
        envs.iter().map(|e| e.seed).collect()
    }

    /// The Eq. 1 actions of every environment at its current observation.
    fn eq1_actions<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let envs = self.envs.lock().unwrap_or_else(|p| p.into_inner());
        PyArray1::from_vec(py, envs.iter().map(EnvState::eq1_action).collect())
    }

    /// Every environment's current features in float64 (N x dim).
    fn features<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let envs = self.envs.lock().unwrap_or_else(|p| p.into_inner());
        let flat: Vec<f64> = envs
            .iter()
            .flat_map(|e| e.obs.features().to_vec())
            .collect();
        Ok(PyArray1::from_vec(py, flat)
            .reshape([envs.len(), self.dim])?
            .into_any())
    }
}

/// `f(env, k)` for every environment `k`, in contiguous blocks on `pool`,
/// with the GIL released.
pub(crate) fn run_on<F>(
    pool: &mut SpinPool,
    py: Python<'_>,
    envs: &mut [EnvState],
    f: F,
) -> PyResult<Vec<Out>>
where
    F: Fn(&mut EnvState, usize) -> Out + Sync,
{
    let n = envs.len();
    let mut outs = vec![Out::default(); n];
    // Blocks small enough that a thread finishing early takes work from
    // a slow one (a loaded core), large enough to cost nothing to share.
    let blocks = if pool.threads() == 1 {
        1
    } else {
        n.min(pool.threads() * 8)
    };
    let envs_p = SendPtr(envs.as_mut_ptr());
    let outs_p = SendPtr(outs.as_mut_ptr());
    let job = |b: usize| {
        for k in block_range(b, blocks, n) {
            // SAFETY: blocks cover disjoint index ranges of `envs` and
            // `outs`, both alive until `broadcast` returns.
            let (e, o) = unsafe { (&mut *envs_p.get().add(k), &mut *outs_p.get().add(k)) };
            *o = f(e, k);
        }
    };
    py.detach(|| pool.broadcast(blocks, &job))
        .map_err(|_| PyRuntimeError::new_err("an environment panicked while stepping"))?;
    Ok(outs)
}

impl VecCore {
    pub(crate) fn obs_of<'py>(
        &self,
        py: Python<'py>,
        outs: &[Out],
        pick: impl Fn(&Out) -> Option<[f32; MAX_OBS]>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let d = self.dim;
        let mut flat = Vec::with_capacity(outs.len() * d);
        for o in outs {
            match pick(o) {
                Some(f) => flat.extend_from_slice(&f[..d]),
                None => flat.extend(std::iter::repeat_n(0.0, d)),
            }
        }
        Ok(PyArray1::from_vec(py, flat)
            .reshape([outs.len(), d])?
            .into_any())
    }

    pub(crate) fn info_of<'py>(
        &self,
        py: Python<'py>,
        outs: &[Out],
    ) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for f in FIELDS.iter().filter(|f| f.carried(self.clinical)) {
            let column = match outs.first().map(|o| (f.get)(o)) {
                Some(Val::I(_)) => PyArray1::from_vec(
                    py,
                    outs.iter()
                        .map(|o| match (f.get)(o) {
                            Val::I(v) => v,
                            _ => 0,
                        })
                        .collect(),
                )
                .into_any(),
                Some(Val::B(_)) => PyArray1::from_vec(
                    py,
                    outs.iter()
                        .map(|o| matches!((f.get)(o), Val::B(true)))
                        .collect(),
                )
                .into_any(),
                _ => PyArray1::from_vec(
                    py,
                    outs.iter()
                        .map(|o| match (f.get)(o) {
                            Val::F(v) => v,
                            _ => 0.0,
                        })
                        .collect(),
                )
                .into_any(),
            };
            d.set_item(f.name, column)?;
        }
        macro_rules! col {
            ($name:literal, $f:expr) => {
                d.set_item($name, PyArray1::from_vec(py, outs.iter().map($f).collect()))?;
            };
        }
        col!("termination_code", |o: &Out| o.termination);
        col!("shield_intervention_code", |o: &Out| o.intervention);
        col!("fault_code", |o: &Out| o.fault);
        col!("reset", |o: &Out| o.reset);
        Ok(d)
    }
}
