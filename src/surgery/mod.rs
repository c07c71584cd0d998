//! The surgery benchmark (first part): a 60-min procedure in which the
//! surgeon's demand comes in working phases and pauses nobody schedules in
//! advance, the mean arterial pressure moves (and the controller reads it, as
//! the arterial line shows it), the patient's tissue is hidden, and harm is
//! judged by the human criterion: regional perfusion pressure (mean arterial
//! minus retraction pressure) under 10 mmHg for more than 6-8 min predicts an
//! infarct (Rosenorn 1987, 23 patients).
//!
//! The procedure runs on any [`Env`] with a clinical task (the kinematic
//! model or the arm): [`Procedure`] draws the demand, the blood-pressure
//! trace and the hidden patient's criterion from the episode seed; the
//! environment draws the tissue (stiffness, length, relaxation times) from
//! the same seed through its randomisation. [`run`] steps a
//! [`SurgeryController`] through it and keeps the books: lost working time,
//! the longest stretch of low perfusion, the infarct probability by the
//! criterion and by the dose model, releases, breaches of the ceiling.
//!
//! Every number is sourced in `docs/surgery.md` or named a modelling choice
//! there.

pub mod belief;
pub mod residual;
pub mod rules;

use serde::{Deserialize, Serialize};

use crate::config::Config;
use crate::env::{Env, KinematicEnv};
use crate::task::Preset;
pub use crate::task::{Procedure, SurgerySpec};

/// The benchmark's configuration: the `surgery` preset with `spec` (the
/// ceiling is also the task's pressure limit, which the shield certifies).
pub fn config(spec: &SurgerySpec) -> Config {
    Config {
        task: crate::task::Task::surgery(*spec),
        ..Config::preset(Preset::Surgery)
    }
}

/// The benchmark's kinematic environment.
pub fn kinematic_env(spec: &SurgerySpec) -> crate::Result<KinematicEnv> {
    let c = config(spec);
    c.validate()?;
    crate::env::build::kinematic(&c)
}

/// What a controller sees at each control step: what the operating room
/// shows (the demand as it happens, the arterial line, the robot's own
/// sensors), never the patient's parameters or the schedule ahead.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurgeryObs {
    /// Time since the start, s.
    pub t_s: f64,
    /// The surgeon needs the exposure now.
    pub demand: bool,
    /// Mean arterial pressure now, mmHg.
    pub mean_arterial_mmhg: f64,
    /// Sensed blade displacement, m.
    pub x_m: f64,
    /// Sensed pressure under the blade, Pa.
    pub pressure_pa: f64,
    /// The exposure the surgeon needs now (or last needed, in a pause), m.
    pub exposure_m: f64,
    /// How far under the exposure still counts as working, m.
    pub tolerance_m: f64,
    /// Control period, s.
    pub ts_s: f64,
    /// Largest blade speed, m/s.
    pub v_max_m_s: f64,
    /// Past this displacement the retraction ends as an overshoot, m (the
    /// deepest exposure plus the task's tolerance: known before the
    /// procedure).
    pub overshoot_m: f64,
    /// The flow monitor's last reading, flow over normal (the
    /// literature's hidden state with a monitor), else None.
    pub flow_fraction: Option<f64>,
}

/// A controller of the procedure: a blade speed (m/s, negative opens the
/// blade back: a release) for each observation.
pub trait SurgeryController {
    /// Start a procedure.
    fn reset(&mut self) {}
    /// The blade speed for this step, m/s.
    fn act(&mut self, o: &SurgeryObs) -> f64;
}

impl<T: SurgeryController + ?Sized> SurgeryController for &mut T {
    fn reset(&mut self) {
        (**self).reset();
    }
    fn act(&mut self, o: &SurgeryObs) -> f64 {
        (**self).act(o)
    }
}

impl<T: SurgeryController + ?Sized> SurgeryController for Box<T> {
    fn reset(&mut self) {
        (**self).reset();
    }
    fn act(&mut self, o: &SurgeryObs) -> f64 {
        (**self).act(o)
    }
}

/// A surgery controller as a controller of the environment's observation
/// ([`crate::control::Controller`]), so that it runs on every episode loop
/// of the library: it reads what the operating room shows from
/// [`crate::env::Obs::surgery`], the sensed displacement, and the pressure of
/// the sensed force on the nominal tissue (both 0 before the first step:
/// the displays start blank).
#[derive(Clone, Debug)]
pub struct OperatingRoom<C> {
    /// The surgery controller.
    pub inner: C,
    nominal: crate::tissue::Tissue,
    tolerance_m: f64,
    ts_s: f64,
    v_max_m_s: f64,
    overshoot_m: f64,
    started: bool,
}

impl<C: SurgeryController> OperatingRoom<C> {
    /// `inner` on `env`'s task (a surgery task: its exposure tolerance,
    /// control period, largest speed, overshoot limit and nominal tissue).
    ///
    /// # Panics
    /// If the task is not clinical.
    pub fn new(inner: C, env: &dyn Env) -> Self {
        let task = env.task();
        let cl = task
            .clinical
            .expect("a surgery controller runs on a clinical task");
        Self {
            inner,
            nominal: env.core().nominal_tissue().clone(),
            tolerance_m: cl.exposure_tolerance_m,
            ts_s: task.ts_s,
            v_max_m_s: task.v_max_m_s,
            overshoot_m: task.target.nominal_m() + task.overshoot_tolerance_m,
            started: false,
        }
    }
}

impl<C: SurgeryController> crate::control::Controller for OperatingRoom<C> {
    fn reset(&mut self) {
        self.started = false;
        self.inner.reset();
    }

    fn act(&mut self, obs: &crate::env::Obs) -> f64 {
        let Some(now) = obs.surgery else {
            // Not the surgery benchmark: nothing to read, the blade stops.
            return 0.0;
        };
        let (x_m, pressure_pa) = if self.started {
            (obs.x_m, self.nominal.pressure_pa(obs.force_n))
        } else {
            (0.0, 0.0)
        };
        self.started = true;
        self.inner.act(&SurgeryObs {
            t_s: now.t_s,
            demand: now.demand,
            mean_arterial_mmhg: now.mean_arterial_mmhg,
            x_m,
            pressure_pa,
            exposure_m: now.exposure_m,
            tolerance_m: self.tolerance_m,
            ts_s: self.ts_s,
            v_max_m_s: self.v_max_m_s,
            overshoot_m: self.overshoot_m,
            flow_fraction: now.flow_fraction,
        })
    }
}

/// What a procedure cost and did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SurgeryOutcome {
    /// The score: lost working time plus the harm weight times the
    /// criterion's infarct probability, s.
    pub j_s: f64,
    /// Time the surgeon needed the exposure and did not have it, s.
    pub lost_s: f64,
    /// Time the surgeon needed the exposure, s.
    pub demand_s: f64,
    /// Longest continuous time with perfusion pressure under the threshold, s.
    pub longest_low_rpp_s: f64,
    /// Infarct probability by the human criterion: 0 under the patient's
    /// 6-8 min, 1 over it (a hard rule: Rosenorn's 5 of 6).
    pub infarct_criterion: f64,
    /// Infarct probability of the dose model with the patient's recovery time.
    pub infarct_dose_model: f64,
    /// Peak true pressure, Pa.
    pub peak_pressure_pa: f64,
    /// Times the blade left the exposure after working there.
    pub releases: usize,
    /// Steps whose true pressure passed the ceiling.
    pub breaches: u32,
    /// A non-finite reading or cost occurred.
    pub nan: bool,
    /// True displacement at the end, m.
    pub final_x_m: f64,
    /// True pressure at the end, Pa.
    pub final_pressure_pa: f64,
}

/// Run one procedure of episode `seed` on `env` (a `surgery` task) with
/// `controller`; the harm weight `harm_weight_s` is the lost time a certain
/// infarct costs, s. The books are the environment's own
/// ([`crate::env::ClinicalOutcome`]).
pub fn run(
    env: &mut dyn Env,
    controller: &mut dyn SurgeryController,
    seed: u64,
    harm_weight_s: f64,
) -> SurgeryOutcome {
    let mut room = OperatingRoom::new(controller, &*env);
    run_inner(env, &mut room, seed, harm_weight_s, None)
}

/// [`run`] for a controller of the environment's own observation (a
/// learned [`crate::agent::Policy`]): the same procedure, books and score.
pub fn run_env_controller(
    env: &mut dyn Env,
    controller: &mut dyn crate::control::Controller,
    seed: u64,
    harm_weight_s: f64,
) -> SurgeryOutcome {
    run_inner(env, controller, seed, harm_weight_s, None)
}

/// What the operating room shows now on `env` (a surgery task), with the
/// sensed displacement `sensed_x_m` (m) and pressure `sensed_pa` (Pa) of the
/// last step (0 before the first).
pub(crate) fn surgery_obs<E: Env + ?Sized>(env: &E, sensed_x_m: f64, sensed_pa: f64) -> SurgeryObs {
    let task = env.task();
    let cl = task
        .clinical
        .expect("the surgery environment has a clinical task");
    let now = env
        .core()
        .surgery_now()
        .expect("the surgery environment has a procedure");
    SurgeryObs {
        t_s: now.t_s,
        demand: now.demand,
        mean_arterial_mmhg: now.mean_arterial_mmhg,
        x_m: sensed_x_m,
        pressure_pa: sensed_pa,
        exposure_m: now.exposure_m,
        tolerance_m: cl.exposure_tolerance_m,
        ts_s: task.ts_s,
        v_max_m_s: task.v_max_m_s,
        overshoot_m: task.target.nominal_m() + task.overshoot_tolerance_m,
        flow_fraction: now.flow_fraction,
    }
}

/// [`run`], also returning the procedure as a [`crate::control::Rollout`]
/// (every step, the books and the procedure) for the recorder: its
/// `plots/surgery/*` series and the `surgery` tab.
pub fn run_recorded(
    env: &mut dyn Env,
    controller: &mut dyn SurgeryController,
    seed: u64,
    harm_weight_s: f64,
) -> (SurgeryOutcome, crate::control::Rollout) {
    let mut steps = Vec::with_capacity(env.task().horizon_steps);
    let mut books = crate::control::EpisodeTally::new(0.0);
    let mut room = OperatingRoom::new(controller, &*env);
    let out = run_inner(
        env,
        &mut room,
        seed,
        harm_weight_s,
        Some((&mut steps, &mut books)),
    );
    let procedure = env.core().procedure().cloned();
    let rollout = books.into_rollout(env.x_d_m(), steps, procedure);
    (out, rollout)
}

/// A recording's part of [`run_inner`]: the steps and the episode's books.
type Record<'a> = (
    &'a mut Vec<crate::control::StepRecord>,
    &'a mut crate::control::EpisodeTally,
);

fn run_inner(
    env: &mut dyn Env,
    controller: &mut dyn crate::control::Controller,
    seed: u64,
    harm_weight_s: f64,
    mut record: Option<Record<'_>>,
) -> SurgeryOutcome {
    let task = env.task().clone();
    let mut obs = env.reset_to(task.target.nominal_m(), seed);
    controller.reset();
    let mut out = SurgeryOutcome::default();
    loop {
        let now = obs
            .surgery
            .expect("the surgery environment has a procedure");
        let v = controller.act(&obs);
        let step = env.step(v);
        let before = obs;
        obs = step.obs;
        let i = &step.info;
        out.peak_pressure_pa = out.peak_pressure_pa.max(i.peak_pressure_pa);
        out.breaches += i.limit_breaches;
        out.final_x_m = i.x_m;
        out.final_pressure_pa = i.pressure_pa;
        if !(i.pressure_pa.is_finite() && i.x_m.is_finite() && step.reward.is_finite()) {
            out.nan = true;
        }
        if let Some((steps, books)) = record.as_mut() {
            books.add_step(&*env, task.target.nominal_m(), &step);
            // Eq. 1 has no part in the procedure: drawn as 0.
            let t_s = now.t_s + task.ts_s;
            steps.push(crate::control::StepRecord::of(
                t_s, &step, 0.0, &before, task.ts_s,
            ));
        }
        if step.done() {
            break;
        }
    }
    let books = env
        .core()
        .clinical_outcome()
        .expect("the surgery environment keeps clinical books");
    out.lost_s = books.lost_time_s;
    out.demand_s = books.demand_s;
    out.longest_low_rpp_s = books.longest_low_rpp_s;
    out.infarct_criterion = books.infarct_criterion;
    out.infarct_dose_model = books.infarct_probability;
    out.releases = books.releases;
    out.j_s = out.lost_s + harm_weight_s * out.infarct_criterion;
    if !out.j_s.is_finite() {
        out.nan = true;
    }
    out
}

/// Run `f` on each item over two threads, each with its own surgery
/// environment of `spec`, the results in the items' order (the yardsticks'
/// per-patient searches and scores).
pub fn par_map<I: Sync, T: Send>(
    spec: &SurgerySpec,
    items: &[I],
    f: impl Fn(&mut dyn Env, &I) -> T + Sync,
) -> Vec<T> {
    par_map_with(items, || kinematic_env(spec), f).expect("the surgery environment builds")
}

/// [`par_map`] on environments built by `make` (one per thread; the arm
/// co-simulation, say): the first error `make` returns, or the results in
/// the items' order.
pub fn par_map_with<E: Env, I: Sync, T: Send>(
    items: &[I],
    make: impl Fn() -> crate::Result<E> + Sync,
    f: impl Fn(&mut dyn Env, &I) -> T + Sync,
) -> crate::Result<Vec<T>> {
    let half = items.len().div_ceil(2);
    std::thread::scope(|s| {
        let handles: Vec<_> = items
            .chunks(half.max(1))
            .map(|chunk| {
                let (make, f) = (&make, &f);
                s.spawn(move || -> crate::Result<Vec<T>> {
                    let mut env = make()?;
                    Ok(chunk.iter().map(|k| f(&mut env, k)).collect())
                })
            })
            .collect();
        let mut out = Vec::with_capacity(items.len());
        for h in handles {
            out.extend(h.join().expect("a worker finished")?);
        }
        Ok(out)
    })
}

pub use crate::stats::percentile;

/// Follows a schedule of hold positions, one per segment of the procedure
/// (the oracle's open-loop plan: it knows when the phases switch and when
/// the blood pressure moves), m.
#[derive(Clone, Debug)]
pub struct Schedule {
    /// The segments' boundaries, s ([`segments_s`]).
    pub switches_s: Vec<f64>,
    /// Hold position of each segment, m.
    pub targets_m: Vec<f64>,
    /// How far under the working window the blade was while the surgeon
    /// needed it, summed over the steps, mm s (the search's tie-breaker).
    pub shortfall_mm_s: f64,
}

impl SurgeryController for Schedule {
    fn reset(&mut self) {
        self.shortfall_mm_s = 0.0;
    }

    fn act(&mut self, o: &SurgeryObs) -> f64 {
        if o.demand {
            let edge = o.exposure_m - o.tolerance_m;
            self.shortfall_mm_s += (edge - o.x_m).max(0.0) * 1e3 * o.ts_s;
        }
        let k = self.switches_s.partition_point(|&s| s <= o.t_s);
        let k = k.min(self.targets_m.len().saturating_sub(1));
        let target = self.targets_m.get(k).copied().unwrap_or(0.0);
        ((target - o.x_m) / o.ts_s).clamp(-o.v_max_m_s, o.v_max_m_s)
    }
}

/// The longest segment of the oracle's schedules, s: a hold may change
/// every 2 min, so a schedule can follow the tissue's relaxation (minutes)
/// as a closed-loop controller does.
pub const ORACLE_SEGMENT_S: f64 = 120.0;

/// The boundaries of the oracle's segments, s: the demand's switches and,
/// when the procedure has a hypotensive period, the starts and ends of its
/// two ramps (so that each segment has one demand and a blood pressure that
/// is constant or moves one way), each segment then cut into equal pieces
/// of at most `max_segment_s`; inside `(0, duration_s)`, sorted.
pub fn segments_s(procedure: &Procedure, duration_s: f64, max_segment_s: f64) -> Vec<f64> {
    let mut b: Vec<f64> = procedure.switches_s.clone();
    if let Some(h) = procedure.hypotension {
        let (start, len) = (h.start_s, h.length_s);
        let ramp = procedure.mean_arterial_ramp_s().min(0.5 * len);
        b.extend([start, start + ramp, start + len - ramp, start + len]);
    }
    b.retain(|&t| t > 0.0 && t < duration_s);
    b.push(duration_s);
    b.sort_by(f64::total_cmp);
    b.dedup_by(|a, b| (*a - *b).abs() < 1.0);
    let mut out = Vec::new();
    let mut prev = 0.0;
    for &end in &b {
        let pieces = if max_segment_s > 0.0 {
            ((end - prev) / max_segment_s).ceil().max(1.0) as usize
        } else {
            1
        };
        for k in 1..=pieces {
            out.push(prev + (end - prev) * k as f64 / pieces as f64);
        }
        prev = end;
    }
    out.pop(); // the procedure's end is no boundary
    out
}

/// The oracle's search record on one patient.
#[derive(Clone, Debug)]
pub struct OracleResult {
    /// The best schedule found.
    pub schedule: Schedule,
    /// Its `J`, s.
    pub j_s: f64,
    /// The best `J` of each restart, s (the convergence evidence: restarts
    /// from different starts that agree).
    pub restarts_j_s: Vec<f64>,
    /// Procedures simulated.
    pub evaluations: usize,
}

/// The oracle on patient `seed`: with the patient, the demand and the blood
/// pressure known (the episode is deterministic in its seed), the best
/// open-loop schedule of hold positions, one per segment ([`segments_s`],
/// at most [`ORACLE_SEGMENT_S`] long),
/// by the cross-entropy method: `restarts` searches of `iterations`
/// generations of `population` schedules, the best fifth refitting a
/// Gaussian per segment, each search keeping its best schedule (elitism).
/// Restart `r < warm.len()` starts from the schedule that `warm[r]`
/// (any controller: the best constant action, the MPC) followed on this
/// patient, its median position over each segment; the others start from
/// uniform draws over `[0, overshoot - 0.5 mm]`.
pub fn oracle(
    env: &mut dyn Env,
    seed: u64,
    harm_weight_s: f64,
    warm: &mut [&mut dyn SurgeryController],
    restarts: usize,
    iterations: usize,
    population: usize,
) -> OracleResult {
    use rand::{Rng, SeedableRng};
    let task = env.task().clone();
    let _ = env.reset_to(task.target.nominal_m(), seed);
    let duration_s = task.horizon_steps as f64 * task.ts_s;
    let switches_s = env
        .core()
        .procedure()
        .map(|p| segments_s(p, duration_s, ORACLE_SEGMENT_S))
        .unwrap_or_default();
    let phases = switches_s.len() + 1;
    // The warm starts: each controller's median position per segment.
    let warm_starts: Vec<Vec<f64>> = warm
        .iter_mut()
        .map(|c| {
            let (_, r) = run_recorded(env, &mut **c, seed, harm_weight_s);
            let mut per: Vec<Vec<f64>> = vec![Vec::new(); phases];
            for st in &r.steps {
                let t = st.t_s - task.ts_s;
                let k = switches_s.partition_point(|&b| b <= t);
                per[k].push(st.x_m);
            }
            per.into_iter()
                .map(|v| percentile(&v, 0.5))
                .map(|x| if x.is_finite() { x } else { 0.0 })
                .collect()
        })
        .collect();
    let top = task.target.nominal_m() + task.overshoot_tolerance_m - 5e-4;
    let elites = (population / 5).max(2);
    let mut evaluations = 0;
    // Scored by J, ties broken by the shortfall under the window (J is flat
    // over most schedules: a phase held just under the window and one held
    // at 0 lose the same time; the shortfall says which is nearer).
    let mut eval = |env: &mut dyn Env, targets: &[f64]| {
        evaluations += 1;
        let mut s = Schedule {
            switches_s: switches_s.clone(),
            targets_m: targets.to_vec(),
            shortfall_mm_s: 0.0,
        };
        let j = run(env, &mut s, seed, harm_weight_s).j_s;
        (j, s.shortfall_mm_s)
    };
    let key = |a: &(f64, f64), b: &(f64, f64)| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1));
    let mut best: Option<(Vec<f64>, (f64, f64))> = None;
    let mut restarts_j_s = Vec::new();
    for r in 0..restarts.max(1) {
        let mut rng =
            rand_chacha::ChaCha8Rng::seed_from_u64(seed.wrapping_mul(31).wrapping_add(r as u64));
        let mut mean: Vec<f64> = match warm_starts.get(r) {
            Some(w) => w.iter().map(|x| x.clamp(0.0, top)).collect(),
            None => (0..phases).map(|_| top * rng.random::<f64>()).collect(),
        };
        let mut sd = vec![0.25 * top; phases];
        let mut local = (mean.clone(), eval(env, &mean));
        for _ in 0..iterations {
            let mut gen: Vec<(Vec<f64>, (f64, f64))> = (0..population)
                .map(|_| {
                    let c: Vec<f64> = mean
                        .iter()
                        .zip(&sd)
                        .map(|(m, s)| {
                            (m + s * crate::tissue::truncated_normal(&mut rng, 1.0)).clamp(0.0, top)
                        })
                        .collect();
                    let j = eval(env, &c);
                    (c, j)
                })
                .collect();
            gen.push(local.clone());
            gen.sort_by(|a, b| key(&a.1, &b.1));
            if key(&gen[0].1, &local.1).is_lt() {
                local = gen[0].clone();
            }
            let e = &gen[..elites];
            for k in 0..phases {
                let m = e.iter().map(|c| c.0[k]).sum::<f64>() / elites as f64;
                let v = e.iter().map(|c| (c.0[k] - m).powi(2)).sum::<f64>() / elites as f64;
                mean[k] = m;
                sd[k] = (0.7 * v.sqrt() + 0.3 * sd[k]).max(0.02 * top);
            }
        }
        restarts_j_s.push(local.1 .0);
        if best.as_ref().is_none_or(|b| key(&local.1, &b.1).is_lt()) {
            best = Some(local);
        }
    }
    let (targets_m, (j_s, _)) = best.expect("at least one restart");
    OracleResult {
        schedule: Schedule {
            switches_s,
            targets_m,
            shortfall_mm_s: 0.0,
        },
        j_s,
        restarts_j_s,
        evaluations,
    }
}
