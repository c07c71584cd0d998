//! Controllers that map an observation to a blade speed, the rollout that
//! measures them, and the dynamic-programming optimum they are judged by.

pub mod adversary;
mod clinical;
mod dp;
pub mod map_watch;
pub mod peak_search;
pub mod shield_search;

pub use adversary::Sequence;

pub use clinical::{
    clinical_optimum, ClinicalGeometry, ClinicalOptimum, PressureRegulator, Release, Schedule,
    ScheduleParams, INADMISSIBLE_PENALTY_S,
};
pub use dp::{optimum, DpGrid, DpSolution};

use serde::Serialize;

use crate::env::{Env, Obs};
use crate::task::{CostWeights, Task, Termination};

/// A feedback law: observation in, blade speed (m/s) out.
pub trait Controller {
    /// The commanded speed, m/s (the environment clamps it to `[0, v_max]`).
    fn act(&mut self, obs: &Obs) -> f64;
    /// Forget any internal state before an episode.
    fn reset(&mut self) {}
    /// The blade's tilt about its width for this step, rad, for a task
    /// with the tilt control ([`crate::task::Task::tilt_max_rad`]); None
    /// (the default, every displacement controller) keeps the blade as it
    /// is, square unless tilted.
    fn tilt_rad(&mut self, obs: &Obs) -> Option<f64> {
        let _ = obs;
        None
    }
}

impl<C: Controller + ?Sized> Controller for Box<C> {
    fn act(&mut self, obs: &Obs) -> f64 {
        (**self).act(obs)
    }
    fn reset(&mut self) {
        (**self).reset()
    }
    fn tilt_rad(&mut self, obs: &Obs) -> Option<f64> {
        (**self).tilt_rad(obs)
    }
}

/// A displacement controller with the blade's tilt evened out: integral
/// action on the blade's end-row imbalance `(tip - heel) / (tip + heel)`,
/// the observation's last feature on a task with the tilt control. The
/// tilt turns at `-gain_rad_s` times the imbalance (rad/s), so a tip
/// loaded more lifts the tip, until the two ends press alike. With
/// `gain_rad_s` 0 it holds `start_rad` (an oracle that knows the fold's
/// incline holds minus it). Out of contact the imbalance is 0 and the tilt
/// stays.
#[derive(Clone, Debug)]
pub struct TiltEvener<C> {
    /// The displacement controller.
    pub inner: C,
    /// Tilt rate per unit imbalance, rad/s.
    pub gain_rad_s: f64,
    /// The control period, s.
    pub ts_s: f64,
    /// Tilt at the start of an episode, rad.
    pub start_rad: f64,
    /// Largest tilt, rad (the task's).
    pub max_rad: f64,
    tilt_rad: f64,
}

impl<C: Controller> TiltEvener<C> {
    /// `inner` with the tilt evened at `gain_rad_s` (rad/s) per unit
    /// imbalance, on `task` (its control period and tilt range).
    pub fn new(inner: C, gain_rad_s: f64, task: &crate::task::Task) -> Self {
        Self {
            inner,
            gain_rad_s,
            ts_s: task.ts_s,
            start_rad: 0.0,
            max_rad: task.tilt_max_rad().unwrap_or(0.0),
            tilt_rad: 0.0,
        }
    }

    /// `inner` with the blade held at `tilt_rad` throughout, on `task`.
    pub fn holding(inner: C, tilt_rad: f64, task: &crate::task::Task) -> Self {
        let max_rad = task.tilt_max_rad().unwrap_or(0.0);
        Self {
            inner,
            gain_rad_s: 0.0,
            ts_s: task.ts_s,
            start_rad: tilt_rad.clamp(-max_rad, max_rad),
            max_rad,
            tilt_rad: tilt_rad.clamp(-max_rad, max_rad),
        }
    }
}

impl<C: Controller> Controller for TiltEvener<C> {
    fn act(&mut self, obs: &Obs) -> f64 {
        self.inner.act(obs)
    }
    fn reset(&mut self) {
        self.tilt_rad = self.start_rad;
        self.inner.reset();
    }
    fn tilt_rad(&mut self, obs: &Obs) -> Option<f64> {
        let imbalance = if obs.dim > 0 {
            obs.features[obs.dim - 1]
        } else {
            0.0
        };
        if imbalance.is_finite() {
            self.tilt_rad = (self.tilt_rad - self.gain_rad_s * self.ts_s * imbalance)
                .clamp(-self.max_rad, self.max_rad);
        }
        Some(self.tilt_rad)
    }
}

/// The predecessor's optimal speed law, seed Eq. 1, fed the measured force,
/// so it adapts to whatever tissue it pushes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Eq1 {
    /// The cost weights the law was derived for.
    pub weights: CostWeights,
    /// Sampled-data guard: with a control period `Ts` (s), never command a
    /// step past the target (`v <= e / Ts`). The continuous law knows no
    /// `Ts`; on stiff tissue (Budday's cortex, `alpha` = -43.6) its speed
    /// near the target exceeds `e / Ts` and the sampled law overshoots. On
    /// the default tissue the guard never binds.
    pub ts_s: Option<f64>,
}

impl Eq1 {
    /// The continuous law for `weights`, without the sampled-data guard.
    pub fn new(weights: CostWeights) -> Self {
        Self {
            weights,
            ts_s: None,
        }
    }

    /// The law as run on a task: its weights, guarded by its `Ts`.
    pub fn for_task(task: &Task) -> Self {
        Self {
            weights: task.weights,
            ts_s: Some(task.ts_s),
        }
    }
}

impl Controller for Eq1 {
    #[inline]
    fn act(&mut self, obs: &Obs) -> f64 {
        let e = obs.x_d_m - obs.x_m;
        let v = self.weights.eq1_speed_m_s(e, obs.force_n);
        match self.ts_s {
            Some(ts) => v.min(e.max(0.0) / ts),
            None => v,
        }
    }
}

/// Constant speed until the target, then stop: the "full speed, then stop"
/// reference the seed's agent learned (with `speed = v_max`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConstantSpeed {
    /// The speed, m/s.
    pub speed_m_s: f64,
    /// Control period, s (to stop exactly on the target).
    pub ts_s: f64,
}

impl Controller for ConstantSpeed {
    fn act(&mut self, obs: &Obs) -> f64 {
        let remaining = (obs.x_d_m - obs.x_m).max(0.0);
        self.speed_m_s.min(remaining / self.ts_s)
    }
}

/// A constant normalised action `a` in `[0, 1]` of the task's action space
/// ([`crate::task::Task::speed_of_action`]): what a policy that outputs one
/// number throughout does (the best constant action of a task is this
/// controller with `a` tuned). On the seed's tasks it is a fraction of the
/// admissible speed, on the clinical and surgery tasks a hold position; the
/// blade's tilt is left as it is.
#[derive(Clone, Debug, PartialEq)]
pub struct ConstantAction {
    /// The normalised action, in `[0, 1]`.
    pub action: f64,
    /// The task whose action space `action` is in.
    pub task: Task,
}

impl Controller for ConstantAction {
    fn act(&mut self, obs: &Obs) -> f64 {
        self.task.speed_of_action(self.action, obs.x_m, obs.x_d_m)
    }
}

/// One recorded control step.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct StepRecord {
    /// Time at the end of the step, s.
    pub t_s: f64,
    /// Displacement after the step, m.
    pub x_m: f64,
    /// Force after the step, N.
    pub force_n: f64,
    /// Displacement the sensors read after the step, m (what the
    /// controller and the shield were given; the truth without sensor
    /// noise).
    pub sensed_x_m: f64,
    /// Force the sensors read after the step, N (with the task's noise and
    /// drift, if any).
    pub sensed_force_n: f64,
    /// The sensed displacement's change over the step over the control
    /// period, m/s.
    pub sensed_v_m_s: f64,
    /// Pressure after the step, Pa.
    pub pressure_pa: f64,
    /// Largest true pressure during the step, Pa (the arm's substeps).
    pub peak_pressure_pa: f64,
    /// Commanded (clamped) speed, m/s.
    pub v_cmd_m_s: f64,
    /// Measured speed over the step, m/s.
    pub v_m_s: f64,
    /// The Eq. 1 law's speed at the state the command was chosen in, m/s.
    pub v_eq1_m_s: f64,
    /// Reward.
    pub reward: f64,
    /// The blade's tilt about its width after the step, rad (0 without the
    /// task's tilt control; not written then).
    #[serde(skip_serializing_if = "is_zero")]
    pub tilt_rad: f64,
    /// With the task's tilt control: the contact map's peak cell after the
    /// step, Pa, and the end rows' imbalance the controller observes.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub peak_cell_pa: Option<f64>,
    /// The end rows' imbalance `(tip - heel) / (tip + heel)` in the
    /// observation after the step (tilt control only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub end_imbalance: Option<f64>,
    /// On the surgery benchmark: what the operating room showed when the
    /// command was chosen (demand, blood pressure, exposure, flow); not
    /// serialised.
    #[serde(skip)]
    pub room: Option<crate::env::SurgeryNow>,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

impl StepRecord {
    /// The record of `step`, which ended at `t_s` (s), its command chosen
    /// on the observation `before` with the Eq. 1 law's speed `v_eq1_m_s`
    /// (m/s) at that state; `ts_s` is the control period, s.
    pub fn of(t_s: f64, step: &crate::env::Step, v_eq1_m_s: f64, before: &Obs, ts_s: f64) -> Self {
        let i = &step.info;
        Self {
            t_s,
            x_m: i.x_m,
            force_n: i.force_n,
            sensed_x_m: i.sensed_x_m,
            sensed_force_n: i.sensed_force_n,
            sensed_v_m_s: (i.sensed_x_m - before.x_m) / ts_s,
            pressure_pa: i.pressure_pa,
            peak_pressure_pa: i.peak_pressure_pa,
            v_cmd_m_s: i.v_cmd_m_s,
            v_m_s: i.v_m_s,
            v_eq1_m_s,
            reward: step.reward,
            tilt_rad: i.tilt_rad,
            peak_cell_pa: i.peak_cell_pa,
            end_imbalance: i
                .peak_cell_pa
                .map(|_| step.obs.features[step.obs.dim.saturating_sub(1)]),
            room: before.surgery,
        }
    }
}

/// The outcome of one episode.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Rollout {
    /// Target, m.
    pub x_d_m: f64,
    /// Every step.
    pub steps: Vec<StepRecord>,
    /// The episode's cost `J` (raw, not normalised).
    pub j: f64,
    /// Undiscounted return.
    pub episode_return: f64,
    /// Final displacement, m.
    pub x_end_m: f64,
    /// Ended within the success tolerance without termination.
    pub success: bool,
    /// Why it terminated, if it did.
    pub termination: Option<Termination>,
    /// Largest force, N.
    pub peak_force_n: f64,
    /// Largest true contact pressure, Pa (in the arm, over every physics substep).
    pub peak_pressure_pa: f64,
    /// NaN actions replaced by a stop.
    pub nan_actions: usize,
    /// Commands the safety shield changed.
    pub interventions: usize,
    /// Steps in which the shield backed the blade off.
    pub shield_retreats: usize,
    /// Steps (kinematic) or physics substeps (arm) whose true contact
    /// pressure was over the task's limit.
    pub limit_breaches: u64,
    /// The episode ended on a physics fault.
    pub faulted: bool,
    /// What a clinical episode did to the surgeon's time and the tissue.
    pub clinical: Option<crate::env::ClinicalOutcome>,
    /// The surgery benchmark's procedure the episode ran (demand, blood
    /// pressure, the patient's hidden criterion), for the recorder; not
    /// serialised.
    #[serde(skip)]
    pub procedure: Option<crate::task::Procedure>,
}

/// One episode's running books: the cost, the return, the peaks, the
/// shield's and the faults' counts and, once the episode is over, its
/// success. [`rollout`] and the Python core keep them with the same rules.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EpisodeTally {
    /// The episode's cost `J` so far (raw).
    pub j: f64,
    /// Undiscounted return so far.
    pub episode_return: f64,
    /// Steps taken.
    pub steps: usize,
    /// Largest force, N.
    pub peak_force_n: f64,
    /// Largest true contact pressure, Pa (in the arm, over the substeps).
    pub peak_pressure_pa: f64,
    /// NaN actions replaced by a stop.
    pub nan_actions: usize,
    /// Commands the safety shield changed.
    pub interventions: usize,
    /// Steps in which the shield backed the blade off.
    pub shield_retreats: usize,
    /// Kinematic steps or arm substeps over the pressure limit.
    pub limit_breaches: u64,
    /// The episode ended on a physics fault.
    pub faulted: bool,
    /// Displacement after the last step, m.
    pub x_end_m: f64,
    /// Why it terminated, if it did.
    pub termination: Option<Termination>,
    /// The episode is over (terminated or truncated).
    pub done: bool,
    /// Over, and a success: within the task's tolerance without
    /// termination; clinical: the working time done, no breach, no injury
    /// (surgery: no infarct by the human criterion).
    pub success: bool,
    /// What a clinical episode did to the surgeon's time and the tissue,
    /// once it is over.
    pub clinical: Option<crate::env::ClinicalOutcome>,
}

impl EpisodeTally {
    /// The episode these books kept, aimed at `x_d_m` (m), as a
    /// [`Rollout`] with its `steps` and the surgery benchmark's
    /// `procedure` (if any).
    pub(crate) fn into_rollout(
        self,
        x_d_m: f64,
        steps: Vec<StepRecord>,
        procedure: Option<crate::task::Procedure>,
    ) -> Rollout {
        Rollout {
            x_d_m,
            steps,
            j: self.j,
            episode_return: self.episode_return,
            x_end_m: self.x_end_m,
            success: self.success,
            termination: self.termination,
            peak_force_n: self.peak_force_n,
            peak_pressure_pa: self.peak_pressure_pa,
            nan_actions: self.nan_actions,
            interventions: self.interventions,
            shield_retreats: self.shield_retreats,
            limit_breaches: self.limit_breaches,
            faulted: self.faulted,
            clinical: self.clinical,
            procedure,
        }
    }

    /// Fresh books for an episode starting at displacement `x_m`.
    pub fn new(x_m: f64) -> Self {
        Self {
            x_end_m: x_m,
            ..Self::default()
        }
    }

    /// Add one step of `env` aimed at `x_d_m` (m), the step `env` just took.
    pub fn add_step<E: Env + ?Sized>(&mut self, env: &E, x_d_m: f64, step: &crate::env::Step) {
        let i = &step.info;
        self.j += i.cost_j;
        self.episode_return += step.reward;
        self.steps += 1;
        self.peak_force_n = self.peak_force_n.max(i.force_n);
        self.peak_pressure_pa = self.peak_pressure_pa.max(i.peak_pressure_pa);
        self.interventions += usize::from(i.intervention.is_some());
        self.shield_retreats +=
            usize::from(i.intervention == Some(crate::safety::Intervention::Retreat));
        self.limit_breaches += u64::from(i.limit_breaches);
        match &i.fault {
            Some(crate::env::Fault::NanAction) => self.nan_actions += 1,
            Some(f) if f.ends_episode() => self.faulted = true,
            Some(_) | None => {}
        }
        self.x_end_m = i.x_m;
        self.termination = i.termination;
        if step.done() {
            self.done = true;
            self.clinical = env.core().clinical_outcome();
            // The surgery benchmark's harm is the human criterion (the dose
            // model's injury is reported beside it); the clinical tasks'
            // is the dose model's.
            let surgery = env.core().procedure().is_some();
            self.success = match &self.clinical {
                Some(c) => {
                    let harmed = if surgery {
                        c.infarct_criterion > 0.0
                    } else {
                        c.injury
                    };
                    c.completed && !harmed && self.limit_breaches == 0
                }
                None => env.task().success(x_d_m, self.x_end_m, step.terminated),
            };
        }
    }
}

/// Run `controller` for one episode of `env` from `reset(seed)`.
pub fn rollout<E: Env + ?Sized, C: Controller + ?Sized>(
    env: &mut E,
    controller: &mut C,
    seed: u64,
) -> Rollout {
    let driven = rollout_driven(env, seed, |_, obs, last| {
        if last.is_none() {
            controller.reset();
        }
        Ok::<_, std::convert::Infallible>((controller.act(obs), controller.tilt_rad(obs)))
    });
    match driven {
        Ok((r, _)) => r,
        Err(never) => match never.why {},
    }
}

/// An episode that `drive` ended early ([`rollout_driven`]): why, and the
/// steps it ran before (its books as they stood: not `done`, so neither
/// `success` nor a termination).
#[derive(Debug)]
pub struct Interrupted<X> {
    /// `drive`'s error.
    pub why: X,
    /// The episode up to the step before the error (boxed: an episode's
    /// books are large beside the usual `Ok`).
    pub partial: Box<Rollout>,
}

/// The one episode loop: one episode of `env` from `reset(seed)`, each
/// step's command (m/s) and tilt (rad, or None) from `drive`, which sees
/// the environment, the observation and the step that led to it (None at
/// the first call, right after the environment's reset: where a
/// controller resets). Returns the episode and its last step. An error of
/// `drive` ends the episode early and is returned with the steps run so
/// far (a command that never came).
pub fn rollout_driven<E, F, X>(
    env: &mut E,
    seed: u64,
    mut drive: F,
) -> Result<(Rollout, crate::env::Step), Interrupted<X>>
where
    E: Env + ?Sized,
    F: FnMut(&mut E, &Obs, Option<&crate::env::Step>) -> Result<(f64, Option<f64>), X>,
{
    let mut obs = env.reset(seed);
    let task = env.task().clone();
    let x_d_m = obs.x_d_m;
    let mut books = EpisodeTally::new(obs.x_m);
    let mut steps = Vec::with_capacity(task.horizon_steps);
    let mut last: Option<crate::env::Step> = None;
    loop {
        let v_eq1 = task
            .weights
            .eq1_speed_m_s(obs.x_d_m - obs.x_m, obs.force_n)
            .min(task.v_max_m_s);
        let (action, tilt) = match drive(env, &obs, last.as_ref()) {
            Ok(command) => command,
            Err(why) => {
                let procedure = env.core().procedure().cloned();
                let partial = Box::new(books.into_rollout(x_d_m, steps, procedure));
                return Err(Interrupted { why, partial });
            }
        };
        let step = match tilt {
            Some(tilt) => env.step_tilted(action, tilt),
            None => env.step(action),
        };
        books.add_step(env, x_d_m, &step);
        let t_s = steps.len() as f64 * task.ts_s + task.ts_s;
        steps.push(StepRecord::of(t_s, &step, v_eq1, &obs, task.ts_s));
        obs = step.obs;
        if books.done {
            let procedure = env.core().procedure().cloned();
            return Ok((books.into_rollout(x_d_m, steps, procedure), step));
        }
        last = Some(step);
    }
}
