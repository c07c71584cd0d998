//! One environment ([`Core`]) and its episode books ([`EnvState`]): what
//! `neuroretract eval` keeps per episode.

use neuroretract::config::Config;
use neuroretract::control::EpisodeTally;
use neuroretract::control::{Controller, Eq1};
use neuroretract::env::{BuiltEnv, EnvKind};
use neuroretract::env::{Fault, Obs, Step, MAX_OBS};
use neuroretract::safety::Intervention;
use neuroretract::task::{Task, Termination};
use numpy::{PyArray1, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyFloat};
use std::path::PathBuf;

use crate::*;

/// One environment and the episode's books, kept as `control::rollout`
/// keeps them for `neuroretract eval`.
pub(crate) struct EnvState {
    pub(crate) sim: BuiltEnv,
    pub(crate) obs: Obs,
    /// `reset` was called and the episode is not over.
    pub(crate) running: bool,
    /// The seed the next unseeded reset uses (the last one plus 1, as
    /// `eval --episodes N` seeds episode `k` with `seed + k`).
    pub(crate) next_seed: Option<u64>,
    pub(crate) seed: u64,
    /// The episode's books, kept as `rollout` keeps them.
    pub(crate) books: EpisodeTally,
    /// The last step's cost terms (see [`EnvState::cost_terms`]).
    pub(crate) terms: [f64; 3],
    /// Clinical: the infarct probability before the last step.
    pub(crate) probability: f64,
}

/// `u` in `[-1, 1]` (clipped; NaN passes, the shield stops on it) to the
/// learner's normalised action `a` in `[0, 1]`.
#[inline]
pub(crate) fn normalised(u: f64) -> f64 {
    0.5 * (u.clamp(-1.0, 1.0) + 1.0)
}

impl EnvState {
    pub(crate) fn new(config: &Config, arm: bool) -> PyResult<Self> {
        let kind = if arm {
            EnvKind::Arm
        } else {
            EnvKind::Kinematic
        };
        let mut sim = kind.build(config, None).map_err(py_err)?;
        let obs = sim.env().core().observe(0.0, 0.0);
        Ok(Self {
            sim,
            obs,
            running: false,
            next_seed: None,
            seed: 0,
            books: EpisodeTally::default(),
            terms: [0.0; 3],
            probability: 0.0,
        })
    }

    pub(crate) fn task(&self) -> &Task {
        self.sim.env_ref().task()
    }

    pub(crate) fn reset(&mut self, seed: u64, x_d_m: Option<f64>) {
        let env = self.sim.env();
        self.obs = match x_d_m {
            Some(x) => env.reset_to(x, seed),
            None => env.reset(seed),
        };
        self.seed = seed;
        self.next_seed = Some(seed.wrapping_add(1));
        self.running = true;
        self.books = EpisodeTally::new(self.obs.x_m);
        self.terms = [0.0; 3];
        self.probability = 0.0;
    }

    /// The blade speed, m/s, of action `u` at the current observation.
    #[inline]
    pub(crate) fn speed_of(&self, u: f64) -> f64 {
        self.task()
            .speed_of_action(normalised(u), self.obs.x_m, self.obs.x_d_m)
    }

    #[inline]
    pub(crate) fn step(&mut self, u: f64) -> Step {
        self.step_tilted(u, None)
    }

    /// Actions per step: 2 (speed, tilt) with the task's tilt control, else 1.
    pub(crate) fn action_dim(&self) -> usize {
        if self.task().tilt_max_rad().is_some() {
            2
        } else {
            1
        }
    }

    /// [`EnvState::step`] with the blade's tilt `w` in `[-1, 1]` of the
    /// task's range (clipped; None keeps the present tilt).
    #[inline]
    pub(crate) fn step_tilted(&mut self, u: f64, w: Option<f64>) -> Step {
        // A NaN in any component of the action is a fault: the blade is
        // stopped for the step and holds its tilt (`Fault::NanAction`),
        // counted like a NaN speed.
        let u = if w.is_some_and(f64::is_nan) {
            f64::NAN
        } else {
            u
        };
        let v = self.speed_of(u);
        let step = match (w, self.task().tilt_max_rad()) {
            (Some(w), Some(max)) => {
                // NaN (a fault, above) holds the present tilt.
                let tilt = if w.is_nan() {
                    w
                } else {
                    w.clamp(-1.0, 1.0) * max
                };
                self.sim.env().step_tilted(v, tilt)
            }
            _ => self.sim.env().step(v),
        };
        let x_d_m = self.obs.x_d_m;
        self.books.add_step(self.sim.env_ref(), x_d_m, &step);
        self.obs = step.obs;
        self.terms = self.cost_terms(&step);
        if step.done() {
            self.running = false;
        }
        step
    }

    /// The step's share of `J`, term by term. Seed tasks: `Ts lambda_F e^2
    /// F^2`, `Ts lambda_err e^2`, `Ts 2 lambda_v v^2` (true post-step `e`,
    /// `F` and the measured speed; their sum is `cost_j` to rounding).
    /// Clinical: lost working time (s), the harm (`harm_weight_s` times the
    /// increment of the infarct probability `cost_j` counts: the dose
    /// model's, in surgery the human criterion's; s) and 0; their sum is
    /// `cost_j`.
    pub(crate) fn cost_terms(&mut self, step: &Step) -> [f64; 3] {
        let i = &step.info;
        let task = self.sim.env_ref().task();
        match (task.clinical, self.sim.env_ref().core().clinical_outcome()) {
            (Some(spec), Some(c)) => {
                // The harm `cost_j` counts: the dose model's probability on
                // the clinical task, the human criterion's in surgery.
                let p = if spec.surgery.is_some() {
                    c.infarct_criterion
                } else {
                    c.infarct_probability
                };
                let harm = spec.harm_weight_s * (p - self.probability);
                self.probability = p;
                [i.cost_j - harm, harm, 0.0]
            }
            _ => {
                let w = &task.weights;
                let e = self.obs.x_d_m - i.x_m;
                let ts = task.ts_s;
                [
                    ts * w.lambda_f * e * e * i.force_n * i.force_n,
                    ts * w.lambda_err * e * e,
                    ts * 2.0 * w.lambda_v * i.v_m_s * i.v_m_s,
                ]
            }
        }
    }

    /// The action `u` in `[-1, 1]` whose speed is the Eq. 1 law's at the
    /// current observation, exactly when a float maps onto it (the mapping
    /// is monotone: bisection down to adjacent floats). Beyond the action's
    /// reach (faster than the task's largest speed here) it saturates.
    pub(crate) fn eq1_action(&self) -> f64 {
        let v = Eq1::for_task(self.task()).act(&self.obs);
        self.action_of_speed(v)
    }

    pub(crate) fn action_of_speed(&self, v: f64) -> f64 {
        if v.is_nan() {
            return f64::NAN;
        }
        let f = |u: f64| self.speed_of(u);
        let (mut lo, mut hi) = (-1.0_f64, 1.0_f64);
        if v <= f(lo) {
            return lo;
        }
        if v >= f(hi) {
            return hi;
        }
        // Invariant: f(lo) < v <= f(hi).
        for _ in 0..2200 {
            let mid = 0.5 * (lo + hi);
            if mid <= lo || mid >= hi {
                break;
            }
            if f(mid) < v {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        if f(hi) == v || (f(hi) - v).abs() <= (v - f(lo)).abs() {
            hi
        } else {
            lo
        }
    }
}

/// The action `u` of a Python value: a float, a numpy scalar, or an array
/// or sequence holding one number.
pub(crate) fn action_value(action: &Bound<'_, PyAny>) -> PyResult<f64> {
    // An array of two or more dimensions (shape (1, 1)) is not an action of
    // shape (1,), though numpy would convert it to a number.
    let ndim = action
        .getattr("ndim")
        .ok()
        .and_then(|n| n.extract::<usize>().ok());
    if ndim.is_some_and(|n| n > 1) {
        return Err(PyValueError::new_err(format!(
            "action = {}: expected one number in [-1, 1] (shape (1,))",
            action_repr(action)
        )));
    }
    if let Ok(f) = action.cast::<PyFloat>() {
        return Ok(f.value());
    }
    if let Ok(a) = action.cast::<PyArray1<f32>>() {
        if a.len() == 1 {
            return Ok(f64::from(a.readonly().as_slice()?[0]));
        }
    } else if let Ok(a) = action.cast::<PyArray1<f64>>() {
        if a.len() == 1 {
            return Ok(a.readonly().as_slice()?[0]);
        }
    }
    if let Ok(v) = action.extract::<f64>() {
        return Ok(v);
    }
    if let Some(v) = action_list(action).filter(|v| v.len() == 1) {
        return Ok(v[0]);
    }
    Err(PyValueError::new_err(format!(
        "action = {}: expected one number in [-1, 1] (shape (1,))",
        action_repr(action)
    )))
}

/// The numbers of a flat Python sequence or a one-dimensional array-like;
/// None otherwise (a nested list or an array of shape (1, 2) is not an
/// action of shape (2,)).
fn action_list(action: &Bound<'_, PyAny>) -> Option<Vec<f64>> {
    action.extract::<Vec<f64>>().ok().or_else(|| {
        let a = action.call_method0("__array__").ok()?;
        let ndim: usize = a.getattr("ndim").ok()?.extract().ok()?;
        if ndim != 1 {
            return None;
        }
        a.call_method0("tolist").ok()?.extract::<Vec<f64>>().ok()
    })
}

/// An action as Python shows it, for errors.
fn action_repr(action: &Bound<'_, PyAny>) -> String {
    action
        .repr()
        .map(|r| r.to_string())
        .unwrap_or_else(|_| "?".into())
}

/// The `(speed, tilt)` actions in `[-1, 1]` of a Python value with the
/// task's tilt control: an array or sequence of two numbers.
pub(crate) fn action_pair(action: &Bound<'_, PyAny>) -> PyResult<(f64, f64)> {
    match action_list(action) {
        Some(v) if v.len() == 2 => Ok((v[0], v[1])),
        _ => Err(PyValueError::new_err(format!(
            "action = {}: expected two numbers in [-1, 1] (shape (2,)): the speed and, with \
             the task's tilt control (task.tilt.max_rad), the blade's tilt over its range",
            action_repr(action)
        ))),
    }
}

pub(crate) fn features_f32<'py>(py: Python<'py>, obs: &Obs) -> Bound<'py, PyArray1<f32>> {
    let mut f = [0.0_f32; MAX_OBS];
    for (o, x) in f.iter_mut().zip(obs.features()) {
        *o = *x as f32;
    }
    PyArray1::from_slice(py, &f[..obs.dim])
}

/// Interned info keys (built once per interpreter).
macro_rules! key {
    ($py:expr, $s:literal) => {
        pyo3::intern!($py, $s)
    };
}

/// One environment, for `neuroretract.RetractEnv`.
#[pyclass(module = "neuroretract._core")]
pub(crate) struct Core {
    pub(crate) state: std::sync::Mutex<EnvState>,
    pub(crate) config: Config,
    pub(crate) arm: bool,
}

impl Core {
    pub(crate) fn lock(&self) -> std::sync::MutexGuard<'_, EnvState> {
        // A panic cannot poison it: every step runs to completion or is not begun.
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }
}

pub(crate) fn step_info<'py>(
    py: Python<'py>,
    s: &EnvState,
    step: &Step,
    clinical: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let i = &step.info;
    let out = step_out(s, step);
    let d = PyDict::new(py);
    for f in FIELDS {
        if !f.carried(clinical) || (f.at_end && s.running) {
            continue;
        }
        match (f.get)(&out) {
            Val::F(v) => d.set_item(f.name, v)?,
            Val::I(v) => d.set_item(f.name, v)?,
            Val::B(v) => d.set_item(f.name, v)?,
        }
    }
    d.set_item(
        key!(py, "termination"),
        i.termination.map(Termination::name),
    )?;
    d.set_item(key!(py, "fault"), i.fault.as_ref().map(Fault::describe))?;
    d.set_item(
        key!(py, "shield_intervention"),
        i.intervention.map(Intervention::name),
    )?;
    Ok(d)
}

#[pymethods]
impl Core {
    /// `env`: "kinematic" or "arm"; the task as `neuroretract eval
    /// --preset P --config FILE --x-desired X` resolves it.
    #[new]
    #[pyo3(signature = (env, preset=None, config=None, x_desired=None, default_preset="variational", packaged_table=None))]
    fn new(
        env: &str,
        preset: Option<&str>,
        config: Option<PathBuf>,
        x_desired: Option<f64>,
        default_preset: &str,
        packaged_table: Option<PathBuf>,
    ) -> PyResult<Self> {
        let arm = parse_env_kind(env)?;
        let config = resolve(
            preset,
            config.as_deref(),
            x_desired,
            default_preset,
            packaged_table.as_deref(),
        )?;
        let state = EnvState::new(&config, arm)?;
        Ok(Self {
            state: std::sync::Mutex::new(state),
            config,
            arm,
        })
    }

    /// Start an episode with `seed` (and, optionally, the target `x_d_m`,
    /// m); returns (observation, info).
    #[pyo3(signature = (seed, x_d_m=None))]
    fn reset<'py>(
        &self,
        py: Python<'py>,
        seed: u64,
        x_d_m: Option<f64>,
    ) -> PyResult<(Bound<'py, PyArray1<f32>>, Bound<'py, PyDict>)> {
        if let Some(x) = x_d_m {
            if !(x.is_finite() && x > 0.0) {
                return Err(PyValueError::new_err(format!(
                    "options['x_desired'] = {x} m: must be a positive, finite target in metres"
                )));
            }
        }
        let mut s = self.lock();
        s.reset(seed, x_d_m);
        let info = PyDict::new(py);
        info.set_item(key!(py, "seed"), seed)?;
        info.set_item(key!(py, "x_d_m"), s.obs.x_d_m)?;
        info.set_item(key!(py, "x_m"), s.obs.x_m)?;
        info.set_item(key!(py, "force_n"), s.obs.force_n)?;
        info.set_item(key!(py, "j_star"), s.sim.env_ref().core().j_star())?;
        Ok((features_f32(py, &s.obs), info))
    }

    /// One control period with action `u` in `[-1, 1]`; returns
    /// (observation, reward, terminated, truncated, info).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &self,
        py: Python<'py>,
        action: &Bound<'py, PyAny>,
    ) -> PyResult<(
        Bound<'py, PyArray1<f32>>,
        f64,
        bool,
        bool,
        Bound<'py, PyDict>,
    )> {
        let (u, w) = if self.config.task.tilt_max_rad().is_some() {
            let (u, w) = action_pair(action)?;
            (u, Some(w))
        } else {
            (action_value(action)?, None)
        };
        let clinical = self.config.task.clinical.is_some();
        let mut guard = self.lock();
        let s: &mut EnvState = &mut guard;
        if !s.running {
            return Err(PyRuntimeError::new_err(
                "step() before reset(), or after the episode ended (terminated or truncated): \
                 call reset() first",
            ));
        }
        let step = if self.arm {
            // An arm step is about 0.3 ms (15 ms on the clinical task's
            // 1 s steps): let other Python threads run meanwhile.
            py.detach(|| s.step_tilted(u, w))
        } else {
            s.step_tilted(u, w)
        };
        let info = step_info(py, s, &step, clinical)?;
        Ok((
            features_f32(py, &step.obs),
            step.reward,
            step.terminated,
            step.truncated,
            info,
        ))
    }

    /// The action in `[-1, 1]` the Eq. 1 law takes at the current observation.
    fn eq1_action(&self) -> f64 {
        self.lock().eq1_action()
    }

    /// The Eq. 1 law's speed at the current observation, m/s (before the shield).
    fn eq1_speed_m_s(&self) -> f64 {
        let s = self.lock();
        Eq1::for_task(s.task()).act(&s.obs)
    }

    /// The blade speed, m/s, that action `u` commands at the current
    /// observation (before the shield).
    fn speed_of_action(&self, u: f64) -> f64 {
        self.lock().speed_of(u)
    }

    /// The action `u` in `[-1, 1]` commanding speed `v_m_s` here (saturated).
    fn action_of_speed(&self, v_m_s: f64) -> f64 {
        self.lock().action_of_speed(v_m_s)
    }

    /// The current observation's features in float64 (what the Rust agent reads).
    fn features<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let s = self.lock();
        PyArray1::from_slice(py, s.obs.features())
    }

    /// The seed the next unseeded reset uses, if the env was ever reset.
    #[getter]
    fn next_seed(&self) -> Option<u64> {
        self.lock().next_seed
    }

    #[getter]
    fn obs_dim(&self) -> usize {
        self.lock().sim.env_ref().obs_dim()
    }

    /// Actions per step: 2 (speed, tilt) with the task's tilt control, else 1.
    #[getter]
    fn action_dim(&self) -> usize {
        self.lock().action_dim()
    }

    #[getter]
    fn preset(&self) -> &'static str {
        self.config.preset.name()
    }

    #[getter]
    fn env_kind(&self) -> &'static str {
        if self.arm {
            "arm"
        } else {
            "kinematic"
        }
    }

    #[getter]
    fn is_clinical(&self) -> bool {
        self.config.task.clinical.is_some()
    }

    /// Control period, s.
    #[getter]
    fn ts_s(&self) -> f64 {
        self.config.task.ts_s
    }

    /// Largest blade speed, m/s.
    #[getter]
    fn v_max_m_s(&self) -> f64 {
        self.config.task.v_max_m_s
    }

    #[getter]
    fn horizon_steps(&self) -> usize {
        self.config.task.horizon_steps
    }

    /// Contact pressure limit, Pa.
    #[getter]
    fn pressure_limit_pa(&self) -> f64 {
        self.config.task.pressure_limit_pa
    }

    /// The task's action scaling (`range`, `target_fraction`, `signed`, `position`).
    #[getter]
    fn action_scaling(&self) -> String {
        toml::Value::try_from(self.config.task.action_scaling)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_default()
    }

    /// This episode's target, m.
    #[getter]
    fn x_d_m(&self) -> f64 {
        self.lock().obs.x_d_m
    }

    /// The resolved configuration as TOML (what a run's config.toml holds).
    #[getter]
    fn config_toml(&self) -> String {
        self.config.to_toml()
    }

    /// The episode's books so far: J, return, steps, shield counts, success.
    fn episode<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.lock();
        let d = PyDict::new(py);
        d.set_item("seed", s.seed)?;
        d.set_item("x_d_m", s.obs.x_d_m)?;
        d.set_item("j", s.books.j)?;
        d.set_item("j_star", s.sim.env_ref().core().j_star())?;
        d.set_item("episode_return", s.books.episode_return)?;
        d.set_item("steps", s.books.steps)?;
        d.set_item("x_m", s.obs.x_m)?;
        d.set_item("shield_interventions", s.books.interventions)?;
        d.set_item("shield_retreats", s.books.shield_retreats)?;
        d.set_item("limit_breaches", s.books.limit_breaches)?;
        d.set_item("nan_actions", s.books.nan_actions)?;
        d.set_item("peak_pressure_pa", s.books.peak_pressure_pa)?;
        d.set_item("done", !s.running)?;
        d.set_item("is_success", s.books.success)?;
        if self.config.task.clinical.is_some() {
            clinical_info(py, &d, &s)?;
        }
        Ok(d)
    }
}

/// The clinical outcome's keys for the episode's books.
pub(crate) fn clinical_info(py: Python<'_>, d: &Bound<'_, PyDict>, s: &EnvState) -> PyResult<()> {
    if let Some(c) = s.sim.env_ref().core().clinical_outcome() {
        d.set_item(key!(py, "work_s"), c.work_s)?;
        d.set_item(key!(py, "lost_time_s"), c.lost_time_s)?;
        d.set_item(key!(py, "releases"), c.releases)?;
        d.set_item(key!(py, "ischaemic_dose_min"), c.ischaemic_dose_min)?;
        d.set_item(key!(py, "peak_load_min"), c.peak_load_min)?;
        d.set_item(key!(py, "infarct_probability"), c.infarct_probability)?;
        d.set_item(key!(py, "injury"), c.injury)?;
        d.set_item(key!(py, "completed"), c.completed)?;
        d.set_item(key!(py, "demand_s"), c.demand_s)?;
        d.set_item(key!(py, "longest_low_rpp_s"), c.longest_low_rpp_s)?;
        d.set_item(key!(py, "infarct_criterion"), c.infarct_criterion)?;
    }
    Ok(())
}

pub(crate) fn parse_env_kind(env: &str) -> PyResult<bool> {
    match env {
        "kinematic" => Ok(false),
        "arm" => Ok(true),
        other => Err(PyValueError::new_err(format!(
            "env = {other:?}: expected \"kinematic\" or \"arm\""
        ))),
    }
}
