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

use std::path::{Path, PathBuf};

use neuroretract::agent::{checkpoint, Policy};
use neuroretract::arm::{ArmModel, ArmParams};
use neuroretract::config::{Config, LawKind};
use neuroretract::control::EpisodeBooks;
use neuroretract::control::{Controller, Eq1};
use neuroretract::env::{ArmEnv, ClinicalOutcome, Env, Fault, KinematicEnv, Obs, Step, MAX_OBS};
use neuroretract::safety::Intervention;
use neuroretract::task::{Preset, Target, Task, Termination};
use neuroretract::Error;

use neuroretract::pool::{block_range, SendPtr, SpinPool};

use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyFloat};

/// The preset names, in the order the documentation lists them.
const PRESETS: &str = "paper, variational, goal, robust, clinical, clinical-robust";

/// The tissue table the `paper` preset reads, relative to the working
/// directory (the command line runs from the repository root).
const DEFAULT_TABLE: &str = "assets/ogden_miller_chinzei.csv";

// ---------------------------------------------------------------- errors

/// A library error as the Python exception a user expects: files that
/// cannot be read are `OSError` (`FileNotFoundError` when missing), every
/// bad value `ValueError`; the message names the file, field and value.
fn py_err(e: Error) -> PyErr {
    match e {
        Error::Io { path, message } => io_err(&path, &message),
        Error::UnknownPreset { name } => unknown_preset(&name),
        Error::Checkpoint(neuroretract::agent::CheckpointError::Io { path, source }) => {
            io_err(&path.display().to_string(), &source.to_string())
        }
        Error::Record { .. } => PyRuntimeError::new_err(e.to_string()),
        other => PyValueError::new_err(other.to_string()),
    }
}

fn io_err(path: &str, message: &str) -> PyErr {
    if message.contains("os error 2") {
        PyFileNotFoundError::new_err(format!("{path}: {message}"))
    } else {
        PyOSError::new_err(format!("{path}: {message}"))
    }
}

fn unknown_preset(name: &str) -> PyErr {
    PyValueError::new_err(format!(
        "unknown preset {name:?} (expected one of: {PRESETS})"
    ))
}

fn parse_preset(name: &str) -> PyResult<Preset> {
    name.parse::<Preset>().map_err(|_| unknown_preset(name))
}

// ---------------------------------------------------------------- config

/// The configuration the command line's `--preset`, `--config` and
/// `--x-desired` would resolve to (`TaskArgs::resolve`): the file's own
/// `preset` key wins over `preset`, which is only its default.
///
/// `packaged_table` is the package's copy of the `paper` preset's force
/// table: used when the default relative path does not exist in the working
/// directory (Python runs from anywhere, the command line from the
/// repository root).
fn resolve(
    preset: Option<&str>,
    config: Option<&Path>,
    x_desired_m: Option<f64>,
    default_preset: &str,
    packaged_table: Option<&Path>,
) -> PyResult<Config> {
    let preset = parse_preset(preset.unwrap_or(default_preset))?;
    let fallback = packaged_table.filter(|_| !Path::new(DEFAULT_TABLE).exists());
    let mut config = match config {
        None => {
            let mut c = Config::preset(preset);
            if let Some(p) = fallback {
                if c.tissue.law == LawKind::Table && c.tissue.table_csv == Path::new(DEFAULT_TABLE)
                {
                    c.tissue.table_csv = p.to_path_buf();
                }
            }
            c
        }
        Some(path) => load_config(path, preset, fallback)?,
    };
    if let Some(x) = x_desired_m {
        if !(x.is_finite() && x > 0.0) {
            return Err(PyValueError::new_err(format!(
                "x_desired = {x} m: must be a positive, finite target displacement in metres"
            )));
        }
        config.task.target = Target::Fixed { x_d_m: x };
    }
    config.validate().map_err(|e| match e {
        Error::Invalid {
            field,
            value,
            reason,
        } if x_desired_m.is_some() && field.starts_with("task.target") => {
            PyValueError::new_err(format!("x_desired = {value}: {reason} (field {field})"))
        }
        e => py_err(e),
    })?;
    Ok(config)
}

/// `Config::load`, with the packaged force table put in for the default
/// relative path when that does not exist here (a file that names its own
/// `tissue.table_csv` keeps it).
fn load_config(path: &Path, preset: Preset, fallback: Option<&Path>) -> PyResult<Config> {
    let source = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| io_err(&source, &e.to_string()))?;
    let text = match (fallback, text.parse::<toml::Table>()) {
        (Some(table), Ok(mut user)) => {
            let tissue = user
                .entry("tissue")
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            match tissue {
                toml::Value::Table(t)
                    if t.get("table_csv")
                        .is_none_or(|v| v.as_str() == Some(DEFAULT_TABLE)) =>
                {
                    t.insert(
                        "table_csv".into(),
                        toml::Value::String(table.display().to_string()),
                    );
                    user.to_string()
                }
                _ => text,
            }
        }
        // A malformed file: let the library report it, naming the file.
        _ => text,
    };
    Config::parse(&text, &source, preset).map_err(|e| match e {
        Error::UnknownPreset { name } => PyValueError::new_err(format!(
            "{source}: unknown preset {name:?} (expected one of: {PRESETS})"
        )),
        e => py_err(e),
    })
}

// ---------------------------------------------------------------- one env

/// The simulation behind one environment. The kinematic one stays inline
/// (the vector environment steps hundreds of them; no pointer chase), the
/// arm, far larger, is boxed.
#[allow(clippy::large_enum_variant)]
enum Sim {
    Kinematic(KinematicEnv),
    Arm(Box<ArmEnv>),
}

impl Sim {
    fn build(config: &Config, arm: bool) -> PyResult<Self> {
        let tissue = config.tissue.build().map_err(py_err)?;
        // As `neuroretract eval` builds its environments (cli::eval::make_env).
        Ok(if arm {
            let env = ArmEnv::new(
                config.task.clone(),
                tissue,
                ArmModel::default_arm(),
                ArmParams::default(),
            )
            .map_err(|e| py_err(e.into()))?
            .with_randomization(config.randomization.clone());
            Sim::Arm(Box::new(env))
        } else {
            Sim::Kinematic(
                KinematicEnv::new(config.task.clone(), tissue)
                    .with_randomization(config.randomization.clone()),
            )
        })
    }

    #[inline]
    fn env(&mut self) -> &mut dyn Env {
        match self {
            Sim::Kinematic(e) => e,
            Sim::Arm(e) => e.as_mut(),
        }
    }

    #[inline]
    fn env_ref(&self) -> &dyn Env {
        match self {
            Sim::Kinematic(e) => e,
            Sim::Arm(e) => e.as_ref(),
        }
    }
}

/// One environment and the episode's books, kept as `control::rollout`
/// keeps them for `neuroretract eval`.
struct EnvState {
    sim: Sim,
    obs: Obs,
    /// `reset` was called and the episode is not over.
    running: bool,
    /// The seed the next unseeded reset uses (the last one plus 1, as
    /// `eval --episodes N` seeds episode `k` with `seed + k`).
    next_seed: Option<u64>,
    seed: u64,
    /// The episode's books, kept as `rollout` keeps them.
    books: EpisodeBooks,
    /// The last step's cost terms (see [`EnvState::cost_terms`]).
    terms: [f64; 3],
    /// Clinical: the infarct probability before the last step.
    probability: f64,
}

/// `u` in `[-1, 1]` (clipped; NaN passes, the shield stops on it) to the
/// learner's normalised action `a` in `[0, 1]`.
#[inline]
fn normalised(u: f64) -> f64 {
    0.5 * (u.clamp(-1.0, 1.0) + 1.0)
}

impl EnvState {
    fn new(config: &Config, arm: bool) -> PyResult<Self> {
        let mut sim = Sim::build(config, arm)?;
        let obs = sim.env().core().observe(0.0, 0.0);
        Ok(Self {
            sim,
            obs,
            running: false,
            next_seed: None,
            seed: 0,
            books: EpisodeBooks::default(),
            terms: [0.0; 3],
            probability: 0.0,
        })
    }

    fn task(&self) -> &Task {
        self.sim.env_ref().task()
    }

    fn reset(&mut self, seed: u64, x_d_m: Option<f64>) {
        let env = self.sim.env();
        self.obs = match x_d_m {
            Some(x) => env.reset_to(x, seed),
            None => env.reset(seed),
        };
        self.seed = seed;
        self.next_seed = Some(seed.wrapping_add(1));
        self.running = true;
        self.books = EpisodeBooks::new(self.obs.x_m);
        self.terms = [0.0; 3];
        self.probability = 0.0;
    }

    /// The blade speed, m/s, of action `u` at the current observation.
    #[inline]
    fn speed_of(&self, u: f64) -> f64 {
        self.task()
            .speed_of_action(normalised(u), self.obs.x_m, self.obs.x_d_m)
    }

    #[inline]
    fn step(&mut self, u: f64) -> Step {
        let v = self.speed_of(u);
        let step = self.sim.env().step(v);
        let x_d_m = self.obs.x_d_m;
        self.books.absorb(self.sim.env_ref(), x_d_m, &step);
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
    /// infarct probability's increment, s) and 0; their sum is `cost_j`.
    fn cost_terms(&mut self, step: &Step) -> [f64; 3] {
        let i = &step.info;
        let task = self.sim.env_ref().task();
        match (task.clinical, self.sim.env_ref().core().clinical_outcome()) {
            (Some(spec), Some(c)) => {
                let harm = spec.harm_weight_s * (c.infarct_probability - self.probability);
                self.probability = c.infarct_probability;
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
    fn eq1_action(&self) -> f64 {
        let v = Eq1::for_task(self.task()).act(&self.obs);
        self.action_of_speed(v)
    }

    fn action_of_speed(&self, v: f64) -> f64 {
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

fn termination_name(t: Option<Termination>) -> Option<&'static str> {
    t.map(|t| match t {
        Termination::Overshoot => "overshoot",
        Termination::Negative => "negative",
        Termination::Closing => "closing",
    })
}

fn termination_code(t: Option<Termination>) -> u8 {
    match t {
        None => 0,
        Some(Termination::Overshoot) => 1,
        Some(Termination::Negative) => 2,
        Some(Termination::Closing) => 3,
    }
}

fn intervention_name(i: Option<Intervention>) -> Option<&'static str> {
    i.map(|i| match i {
        Intervention::NanCommand => "nan_command",
        Intervention::Negative => "negative",
        Intervention::OverSpeed => "over_speed",
        Intervention::Pressure => "pressure",
        Intervention::Deformation => "deformation",
        Intervention::Retreat => "retreat",
    })
}

fn intervention_code(i: Option<Intervention>) -> u8 {
    match i {
        None => 0,
        Some(Intervention::NanCommand) => 1,
        Some(Intervention::Negative) => 2,
        Some(Intervention::OverSpeed) => 3,
        Some(Intervention::Pressure) => 4,
        Some(Intervention::Deformation) => 5,
        Some(Intervention::Retreat) => 6,
    }
}

fn fault_name(f: &Option<Fault>) -> Option<String> {
    f.as_ref().map(|f| match f {
        Fault::NanAction => "nan_action".to_string(),
        Fault::PhysicsBlowUp(why) => format!("physics_blow_up: {why}"),
        Fault::Collision(why) => format!("collision: {why}"),
        Fault::JointLimit(why) => format!("joint_limit: {why}"),
    })
}

fn fault_code(f: &Option<Fault>) -> u8 {
    match f {
        None => 0,
        Some(Fault::NanAction) => 1,
        Some(Fault::PhysicsBlowUp(_)) => 2,
        Some(Fault::Collision(_)) => 3,
        Some(Fault::JointLimit(_)) => 4,
    }
}

/// The action `u` of a Python value: a float, a numpy scalar, or an array
/// or sequence holding one number.
fn action_value(action: &Bound<'_, PyAny>) -> PyResult<f64> {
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
    if let Ok(v) = action.extract::<Vec<f64>>() {
        if v.len() == 1 {
            return Ok(v[0]);
        }
    }
    if let Ok(v) = action
        .call_method0("__array__")
        .and_then(|a| a.call_method0("ravel"))
        .and_then(|a| a.call_method0("tolist"))
        .and_then(|a| a.extract::<Vec<f64>>())
    {
        if v.len() == 1 {
            return Ok(v[0]);
        }
    }
    Err(PyValueError::new_err(format!(
        "action = {}: expected one number in [-1, 1] (shape (1,))",
        action
            .repr()
            .map(|r| r.to_string())
            .unwrap_or_else(|_| "?".into())
    )))
}

fn features_f32<'py>(py: Python<'py>, obs: &Obs) -> Bound<'py, PyArray1<f32>> {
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
struct Core {
    state: std::sync::Mutex<EnvState>,
    config: Config,
    arm: bool,
}

impl Core {
    fn lock(&self) -> std::sync::MutexGuard<'_, EnvState> {
        // A panic cannot poison it: every step runs to completion or is not begun.
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }
}

fn step_info<'py>(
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
    d.set_item(key!(py, "termination"), termination_name(i.termination))?;
    d.set_item(key!(py, "fault"), fault_name(&i.fault))?;
    d.set_item(
        key!(py, "shield_intervention"),
        intervention_name(i.intervention),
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
        let u = action_value(action)?;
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
            py.detach(|| s.step(u))
        } else {
            s.step(u)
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
fn clinical_info(py: Python<'_>, d: &Bound<'_, PyDict>, s: &EnvState) -> PyResult<()> {
    if let Some(c) = s.sim.env_ref().core().clinical_outcome() {
        d.set_item(key!(py, "work_s"), c.work_s)?;
        d.set_item(key!(py, "lost_time_s"), c.lost_time_s)?;
        d.set_item(key!(py, "releases"), c.releases)?;
        d.set_item(key!(py, "ischaemic_dose_min"), c.ischaemic_dose_min)?;
        d.set_item(key!(py, "peak_load_min"), c.peak_load_min)?;
        d.set_item(key!(py, "infarct_probability"), c.infarct_probability)?;
        d.set_item(key!(py, "injury"), c.injury)?;
        d.set_item(key!(py, "completed"), c.completed)?;
    }
    Ok(())
}

fn parse_env_kind(env: &str) -> PyResult<bool> {
    match env {
        "kinematic" => Ok(false),
        "arm" => Ok(true),
        other => Err(PyValueError::new_err(format!(
            "env = {other:?}: expected \"kinematic\" or \"arm\""
        ))),
    }
}

// ---------------------------------------------------------------- vector

/// Per-environment results of one vector step, gathered on the pool.
#[derive(Clone, Copy, Default)]
struct Out {
    obs: [f32; MAX_OBS],
    reward: f64,
    terminated: bool,
    truncated: bool,
    x_m: f64,
    force_n: f64,
    sensed_x_m: f64,
    sensed_force_n: f64,
    x_d_m: f64,
    pressure_pa: f64,
    peak_pressure_pa: f64,
    v_cmd_m_s: f64,
    v_m_s: f64,
    cost_j: f64,
    terms: [f64; 3],
    j: f64,
    termination: u8,
    intervention: u8,
    fault: u8,
    interventions: i64,
    retreats: i64,
    limit_breaches: i64,
    steps: i64,
    is_success: bool,
    episode_peak_pressure_pa: f64,
    episode_limit_breaches: i64,
    reset: bool,
    clinical: Option<ClinicalOutcome>,
    final_obs: Option<[f32; MAX_OBS]>,
}

/// A value of the outward step record.
#[derive(Clone, Copy)]
enum Val {
    F(f64),
    I(i64),
    B(bool),
}

/// One field of the outward step record: the single environment's `info`
/// key and the vector environment's column of the same name.
struct Field {
    name: &'static str,
    /// `Some(true)`: clinical tasks only; `Some(false)`: the seed's tasks
    /// only; `None`: every task.
    clinical: Option<bool>,
    /// The single environment reports it once the episode has ended (the
    /// vector environment in every row).
    at_end: bool,
    get: fn(&Out) -> Val,
}

impl Field {
    fn carried(&self, clinical: bool) -> bool {
        self.clinical.is_none_or(|c| c == clinical)
    }
}

const fn field(name: &'static str, clinical: Option<bool>, get: fn(&Out) -> Val) -> Field {
    Field {
        name,
        clinical,
        at_end: false,
        get,
    }
}

const fn at_end(name: &'static str, get: fn(&Out) -> Val) -> Field {
    Field {
        name,
        clinical: None,
        at_end: true,
        get,
    }
}

/// The clinical outcome's field, or its zero before there is one.
fn outcome<T: Default>(o: &Out, f: impl Fn(&ClinicalOutcome) -> T) -> T {
    o.clinical.as_ref().map(f).unwrap_or_default()
}

/// Every numeric field of the outward step record, in one table for both
/// environments (the names of the termination, fault and intervention are
/// added beside it: strings in the single environment, codes in the vector).
const FIELDS: &[Field] = &[
    field("x_m", None, |o| Val::F(o.x_m)),
    field("force_n", None, |o| Val::F(o.force_n)),
    field("sensed_x_m", None, |o| Val::F(o.sensed_x_m)),
    field("sensed_force_n", None, |o| Val::F(o.sensed_force_n)),
    field("x_d_m", None, |o| Val::F(o.x_d_m)),
    field("pressure_pa", None, |o| Val::F(o.pressure_pa)),
    field("peak_pressure_pa", None, |o| Val::F(o.peak_pressure_pa)),
    field("v_cmd_m_s", None, |o| Val::F(o.v_cmd_m_s)),
    field("v_m_s", None, |o| Val::F(o.v_m_s)),
    field("cost_j", None, |o| Val::F(o.cost_j)),
    field("j", None, |o| Val::F(o.j)),
    field("cost_lost_time_s", Some(true), |o| Val::F(o.terms[0])),
    field("cost_harm_s", Some(true), |o| Val::F(o.terms[1])),
    field("cost_force", Some(false), |o| Val::F(o.terms[0])),
    field("cost_error", Some(false), |o| Val::F(o.terms[1])),
    field("cost_speed", Some(false), |o| Val::F(o.terms[2])),
    field("shield_interventions", None, |o| Val::I(o.interventions)),
    field("shield_retreats", None, |o| Val::I(o.retreats)),
    field("limit_breaches", None, |o| Val::I(o.limit_breaches)),
    field("episode_steps", None, |o| Val::I(o.steps)),
    field("work_s", Some(true), |o| Val::F(outcome(o, |c| c.work_s))),
    field("lost_time_s", Some(true), |o| {
        Val::F(outcome(o, |c| c.lost_time_s))
    }),
    field("releases", Some(true), |o| {
        Val::I(outcome(o, |c| c.releases as i64))
    }),
    field("ischaemic_dose_min", Some(true), |o| {
        Val::F(outcome(o, |c| c.ischaemic_dose_min))
    }),
    field("peak_load_min", Some(true), |o| {
        Val::F(outcome(o, |c| c.peak_load_min))
    }),
    field("infarct_probability", Some(true), |o| {
        Val::F(outcome(o, |c| c.infarct_probability))
    }),
    field("injury", Some(true), |o| Val::B(outcome(o, |c| c.injury))),
    field("completed", Some(true), |o| {
        Val::B(outcome(o, |c| c.completed))
    }),
    at_end("is_success", |o| Val::B(o.is_success)),
    at_end("episode_peak_pressure_pa", |o| {
        Val::F(o.episode_peak_pressure_pa)
    }),
    at_end("episode_limit_breaches", |o| {
        Val::I(o.episode_limit_breaches)
    }),
];

fn obs_array(obs: &Obs) -> [f32; MAX_OBS] {
    let mut f = [0.0_f32; MAX_OBS];
    for (o, x) in f.iter_mut().zip(obs.features()) {
        *o = *x as f32;
    }
    f
}

fn reset_out(s: &EnvState) -> Out {
    Out {
        obs: obs_array(&s.obs),
        x_m: s.obs.x_m,
        force_n: s.obs.force_n,
        x_d_m: s.obs.x_d_m,
        reset: true,
        ..Out::default()
    }
}

fn step_out(s: &EnvState, step: &Step) -> Out {
    let i = &step.info;
    let clinical = s.sim.env_ref().core().clinical_outcome();
    Out {
        obs: obs_array(&step.obs),
        reward: step.reward,
        terminated: step.terminated,
        truncated: step.truncated,
        x_m: i.x_m,
        force_n: i.force_n,
        sensed_x_m: i.sensed_x_m,
        sensed_force_n: i.sensed_force_n,
        x_d_m: s.obs.x_d_m,
        pressure_pa: i.pressure_pa,
        peak_pressure_pa: i.peak_pressure_pa,
        v_cmd_m_s: i.v_cmd_m_s,
        v_m_s: i.v_m_s,
        cost_j: i.cost_j,
        terms: s.terms,
        j: s.books.j,
        termination: termination_code(i.termination),
        intervention: intervention_code(i.intervention),
        fault: fault_code(&i.fault),
        interventions: s.books.interventions as i64,
        retreats: s.books.shield_retreats as i64,
        limit_breaches: i64::from(i.limit_breaches),
        steps: s.books.steps as i64,
        is_success: !s.running && s.books.success,
        episode_peak_pressure_pa: s.books.peak_pressure_pa,
        episode_limit_breaches: s.books.limit_breaches as i64,
        reset: false,
        clinical,
        final_obs: None,
    }
}

/// N environments stepped on a thread pool, for `neuroretract.RetractVectorEnv`.
#[pyclass(module = "neuroretract._core")]
struct VecCore {
    envs: std::sync::Mutex<Vec<EnvState>>,
    pool: SpinPool,
    dim: usize,
    clinical: bool,
    /// Gymnasium's NEXT_STEP (true) or SAME_STEP (false) autoreset.
    next_step: bool,
    /// Environments whose episode ended in the last step (NEXT_STEP: the
    /// next step resets them instead of stepping).
    pending: Vec<bool>,
    /// A step panicked: the environments are in an unknown state, and steps
    /// are refused until `reset`.
    poisoned: bool,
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
        Ok(Self {
            envs: std::sync::Mutex::new(envs),
            pool,
            dim,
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
        actions: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let n = self.pending.len();
        let actions = actions.as_slice()?.to_vec();
        if actions.len() != n {
            return Err(PyValueError::new_err(format!(
                "actions of length {} for {n} environments (expected shape ({n}, 1))",
                actions.len()
            )));
        }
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
                let step = e.step(actions[k]);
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
fn run_on<F>(pool: &mut SpinPool, py: Python<'_>, envs: &mut [EnvState], f: F) -> PyResult<Vec<Out>>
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
    fn obs_of<'py>(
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

    fn info_of<'py>(&self, py: Python<'py>, outs: &[Out]) -> PyResult<Bound<'py, PyDict>> {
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

// ---------------------------------------------------------------- agent

/// The Rust agent's normalised actions `a` in `[0, 1]` for each row of
/// `features` (N x obs_dim), computed by `agent::Policy` one observation at
/// a time, as the agent acts in `neuroretract eval`.
#[pyfunction]
fn policy_actions<'py>(
    py: Python<'py>,
    checkpoint: PathBuf,
    features: PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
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
    let mut policy = Policy::new(actor, &Task::default());
    Ok(PyArray1::from_vec(
        py,
        rows.iter().map(|r| policy.action(r)).collect(),
    ))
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
#[pyo3(signature = (preset, overrides=None, seed=0, eval_episodes=10))]
fn train_eval<'py>(
    py: Python<'py>,
    preset: &str,
    overrides: Option<&Bound<'py, PyDict>>,
    seed: u64,
    eval_episodes: u64,
) -> PyResult<Bound<'py, PyDict>> {
    let preset = parse_preset(preset)?;
    let mut map = std::collections::BTreeMap::new();
    if let Some(d) = overrides {
        for (k, v) in d.iter() {
            let key: String = k.extract()?;
            map.insert(key.clone(), toml_value(&key, &v)?);
        }
    }
    let (config, train_cfg) =
        neuroretract::trial::resolve(preset, &map, "overrides").map_err(py_err)?;
    let result = py
        .detach(|| {
            neuroretract::trial::train_and_evaluate(&config, &train_cfg, seed, eval_episodes)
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
    m.add("PRESETS", PRESETS)?;
    m.add("MAX_OBS", MAX_OBS)?;
    m.add("X_D_REF_M", neuroretract::env::X_D_REF_M)?;
    m.add("RELEASE_TIME_REF_S", neuroretract::env::RELEASE_TIME_REF_S)?;
    Ok(())
}
