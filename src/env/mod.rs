//! Gymnasium-style environments (`reset`, `step`, `terminated` vs `truncated`)
//! sharing one task and one tissue. [`EpisodeCore`] is the per-step
//! bookkeeping every environment shares, so observations, rewards and
//! terminal conditions are computed identically from the measured state.

mod arm;
mod kinematic;

pub use arm::{ArmEnv, ArmEpisodeStats, FoldTissue};
pub use kinematic::KinematicEnv;

use serde::Serialize;

use crate::safety::{Intervention, NoiseBound, SafetyEnvelope, Shield};
use crate::task::{CostToGo, RewardMode, Task, Termination};
use crate::tissue::{Randomization, Tissue};

/// Most observation features any preset uses.
pub const MAX_OBS: usize = 5;

/// Time scale of the clinical observation's "time since the last release",
/// s: the 5 min of accepted practice.
pub const RELEASE_TIME_REF_S: f64 = 300.0;

/// Centre of the goal observation's target feature, m: the feature is
/// `(x_d - X_D_REF_M) / X_D_HALF_RANGE_M`, -1 to 1 over the `goal` range.
pub const X_D_REF_M: f64 = 0.010;

/// Half-width of the goal presets' target range (5-15 mm), m.
pub const X_D_HALF_RANGE_M: f64 = 0.005;

/// A ratio `r` that starts at 0 (and reaches about 1 at the target) as a
/// centred feature, `2 r - 1` in `[-1, 1]` over the working range: a
/// first-layer ReLU unit of a network with zero biases is then active on
/// part of every observation range (with `r >= 0` features a unit whose
/// weights are all negative never activates, a quarter of them with two
/// inputs, and at reset every unit outputs exactly 0).
#[inline]
pub fn centred(r: f64) -> f64 {
    2.0 * r - 1.0
}

/// What the controller sees after a reset or a step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Obs {
    /// Measured blade displacement along the retraction axis, m.
    pub x_m: f64,
    /// Measured tissue force on the blade, N.
    pub force_n: f64,
    /// This episode's target, m.
    pub x_d_m: f64,
    /// Normalised policy input: `x / x_d` and `F / F(x_d)` (nominal tissue)
    /// centred ([`centred`]: -1 at the start, 1 at the target); with a
    /// target in the observation `(x_d - 10 mm) / 5 mm` (-1 to 1 over the
    /// `goal` range); in the clinical task also `t / hold`, the time since
    /// the last release over 5 min and the dose estimate over its 50%
    /// infarct load, uncentred (0 at the start; unbounded, so centring them
    /// would not make them symmetric). Only `..dim` is used.
    pub features: [f64; MAX_OBS],
    /// Number of features in use.
    pub dim: usize,
}

impl Obs {
    /// The policy input.
    #[inline]
    pub fn features(&self) -> &[f64] {
        &self.features[..self.dim]
    }
}

/// A fault the environment handled instead of propagating.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Fault {
    /// The action was NaN: the blade was stopped for this step.
    NanAction,
    /// The physics diverged (NaN or runaway velocity); the episode ended.
    PhysicsBlowUp(String),
    /// A link other than the blade reached the skull or the fold; the
    /// episode ended.
    Collision(String),
    /// The arm's controller held a joint at its position limit while the
    /// blade's task needed it to go on; the episode ended.
    JointLimit(String),
}

impl Fault {
    /// Whether the fault ends the episode (training skips and counts it).
    pub fn ends_episode(&self) -> bool {
        matches!(
            self,
            Fault::PhysicsBlowUp(_) | Fault::Collision(_) | Fault::JointLimit(_)
        )
    }
}

/// Diagnostics of one step, in SI units. Position and force are the true
/// (simulated) values, which the cost `J` uses; the observation carries the
/// sensed ones, which the controller uses.
#[derive(Clone, Debug, PartialEq)]
pub struct StepInfo {
    /// Displacement after the step, m.
    pub x_m: f64,
    /// Force after the step, N.
    pub force_n: f64,
    /// Sensed displacement after the step, m.
    pub sensed_x_m: f64,
    /// Sensed force after the step, N.
    pub sensed_force_n: f64,
    /// Contact pressure after the step, Pa.
    pub pressure_pa: f64,
    /// Commanded speed after clamping to `[0, v_max]`, m/s.
    pub v_cmd_m_s: f64,
    /// Measured mean speed over the step, `(x' - x) / Ts`, m/s.
    pub v_m_s: f64,
    /// This step's contribution to `J`.
    pub cost_j: f64,
    /// Why the episode terminated, if it did.
    pub termination: Option<Termination>,
    /// A fault handled during the step.
    pub fault: Option<Fault>,
    /// The safety shield changed the command.
    pub intervention: Option<Intervention>,
    /// Largest true contact pressure during the step, Pa (in the arm, over
    /// its physics substeps; in the kinematic model, the end of the step).
    pub peak_pressure_pa: f64,
    /// Physics substeps (arm) or steps (kinematic) whose true pressure was
    /// over the task's limit.
    pub limit_breaches: u32,
}

/// A measured (or true) state: displacement and force.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Measurement {
    /// Blade displacement along the retraction axis, m.
    pub x_m: f64,
    /// Tissue force on the blade, N.
    pub force_n: f64,
}

/// The random draws of an episode, the same in every environment: one
/// stream seeded from the episode seed, from which a randomised tissue and
/// sensor noise are drawn at the start and the noisy readings as it runs.
/// For the same seed, every environment gets the same tissue.
#[derive(Clone, Debug)]
pub(crate) struct EpisodeDraws {
    nominal: Tissue,
    randomization: Option<crate::tissue::Randomization>,
    noise: crate::tissue::SensorNoise,
    map_mmhg: Option<f64>,
    rng: rand_chacha::ChaCha8Rng,
}

impl EpisodeDraws {
    /// Draws around `nominal`, none until randomised.
    pub(crate) fn new(nominal: Tissue) -> Self {
        Self {
            nominal,
            randomization: None,
            noise: crate::tissue::SensorNoise::default(),
            map_mmhg: None,
            rng: rand::SeedableRng::seed_from_u64(0),
        }
    }

    /// Draw a tissue and sensor noise every episode when `r.enabled`.
    pub(crate) fn randomize(&mut self, r: crate::tissue::Randomization) {
        self.randomization = r.enabled.then_some(r);
    }

    /// Seed the stream for the episode `seed`; the tissue to use, when
    /// randomised.
    pub(crate) fn begin(&mut self, seed: u64) -> Option<Tissue> {
        self.rng = rand::SeedableRng::seed_from_u64(seed ^ 0x5eed_5eed);
        let r = self.randomization.as_ref()?;
        let (tissue, noise) = r.draw(&mut self.rng, &self.nominal);
        self.noise = noise;
        self.map_mmhg = r.draw_map_mmhg(&mut self.rng);
        Some(tissue)
    }

    /// This episode's drawn mean arterial pressure, mmHg, if drawn.
    pub(crate) fn map_mmhg(&self) -> Option<f64> {
        self.map_mmhg
    }

    /// A reading of `truth` through this episode's sensors.
    #[inline]
    pub(crate) fn sense(&mut self, truth: Measurement) -> Measurement {
        truth.sensed(&self.noise, &mut self.rng)
    }
}

impl Measurement {
    /// This state as read through noisy sensors (itself, exactly, when
    /// `noise` is zero: no random draw is made then).
    pub fn sensed<R: rand::Rng>(self, noise: &crate::tissue::SensorNoise, rng: &mut R) -> Self {
        if *noise == crate::tissue::SensorNoise::default() {
            self
        } else {
            let (x_m, force_n) = noise.sense(rng, self.x_m, self.force_n);
            Self { x_m, force_n }
        }
    }
}

/// A command after the safety shield.
#[derive(Clone, Debug, PartialEq)]
pub struct Command {
    /// The speed to apply, m/s, in `[0, v_max]` (`[-v_max, v_max]` when the
    /// task allows releases or the shield retreats).
    pub v_m_s: f64,
    /// A NaN command (stopped instead).
    pub fault: Option<Fault>,
    /// What the shield changed.
    pub intervention: Option<Intervention>,
}

/// The result of one step (Gymnasium semantics).
#[must_use]
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    /// Observation after the step.
    pub obs: Obs,
    /// Reward for the step.
    pub reward: f64,
    /// The task ended (overshoot, invalid state, fault): do not bootstrap.
    pub terminated: bool,
    /// The time limit was reached: bootstrap through it.
    pub truncated: bool,
    /// Diagnostics.
    pub info: StepInfo,
}

impl Step {
    /// Whether the episode is over either way.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// A retraction environment.
pub trait Env {
    /// The task being solved.
    fn task(&self) -> &Task;
    /// Number of observation features.
    fn obs_dim(&self) -> usize {
        if self.task().clinical.is_some() {
            5
        } else if self.task().target_in_observation {
            3
        } else {
            2
        }
    }
    /// Action bounds, m/s: `[0, v_max]`.
    fn action_bounds_m_s(&self) -> (f64, f64) {
        (0.0, self.task().v_max_m_s)
    }
    /// Start an episode aimed at `x_d_m`, m; `seed` fixes every other draw
    /// (a randomised tissue, sensor noise).
    fn reset_to(&mut self, x_d_m: f64, seed: u64) -> Obs;
    /// Start an episode; `seed` fixes the target draw (the task's) and every
    /// other draw, as [`Env::reset_to`] does.
    fn reset(&mut self, seed: u64) -> Obs {
        let x_d_m = self.task().target_for_seed(seed);
        self.reset_to(x_d_m, seed)
    }
    /// Apply a blade speed (m/s) for one control period `Ts`.
    fn step(&mut self, action_m_s: f64) -> Step;
    /// This episode's target, m.
    fn x_d_m(&self) -> f64;
    /// The shared bookkeeping (cost-to-go, normalisation).
    fn core(&self) -> &EpisodeCore;
    /// The tissue of the current episode, where the environment has one law
    /// for it (used for the DP gap).
    fn tissue(&self) -> Option<&Tissue> {
        None
    }
    /// How faithfully an arm carried out this episode's commands (arm
    /// environments only).
    fn arm_stats(&self) -> Option<ArmEpisodeStats> {
        None
    }

    /// The rapier arm co-simulation itself, when this is one (to film it).
    fn as_arm_mut(&mut self) -> Option<&mut ArmEnv> {
        None
    }
}

/// An environment built around another one: every [`Env`] method forwards
/// to [`Wrapper::inner`] (and [`Wrapper::inner_mut`]) unless the wrapper
/// overrides it here, so a wrapper names only what it changes and never
/// drops what it does not (the arm's statistics, the arm itself).
pub trait Wrapper {
    /// The wrapped environment.
    type Inner: Env + ?Sized;
    /// The wrapped environment.
    fn inner(&self) -> &Self::Inner;
    /// The wrapped environment, mutably.
    fn inner_mut(&mut self) -> &mut Self::Inner;
    /// [`Env::reset_to`]; forwards by default.
    fn reset_to(&mut self, x_d_m: f64, seed: u64) -> Obs {
        self.inner_mut().reset_to(x_d_m, seed)
    }
    /// [`Env::reset`]; forwards by default.
    fn reset(&mut self, seed: u64) -> Obs {
        self.inner_mut().reset(seed)
    }
    /// [`Env::step`]; forwards by default.
    fn step(&mut self, action_m_s: f64) -> Step {
        self.inner_mut().step(action_m_s)
    }
}

impl<W: Wrapper> Env for W {
    fn task(&self) -> &Task {
        self.inner().task()
    }
    fn obs_dim(&self) -> usize {
        self.inner().obs_dim()
    }
    fn action_bounds_m_s(&self) -> (f64, f64) {
        self.inner().action_bounds_m_s()
    }
    fn reset_to(&mut self, x_d_m: f64, seed: u64) -> Obs {
        Wrapper::reset_to(self, x_d_m, seed)
    }
    fn reset(&mut self, seed: u64) -> Obs {
        Wrapper::reset(self, seed)
    }
    fn step(&mut self, action_m_s: f64) -> Step {
        Wrapper::step(self, action_m_s)
    }
    fn x_d_m(&self) -> f64 {
        self.inner().x_d_m()
    }
    fn core(&self) -> &EpisodeCore {
        self.inner().core()
    }
    fn tissue(&self) -> Option<&Tissue> {
        self.inner().tissue()
    }
    fn arm_stats(&self) -> Option<ArmEpisodeStats> {
        self.inner().arm_stats()
    }
    fn as_arm_mut(&mut self) -> Option<&mut ArmEnv> {
        self.inner_mut().as_arm_mut()
    }
}

/// An environment whose every episode aims at one target: `reset(seed)` is
/// the wrapped environment's `reset_to(x_d_m, seed)` (evaluating a `goal`
/// agent at fixed depths).
pub struct FixedTarget<'a, E: Env + ?Sized> {
    env: &'a mut E,
    x_d_m: f64,
}

impl<'a, E: Env + ?Sized> FixedTarget<'a, E> {
    /// `env` with every episode aimed at `x_d_m`, m.
    pub fn new(env: &'a mut E, x_d_m: f64) -> Self {
        Self { env, x_d_m }
    }
}

impl<E: Env + ?Sized> Wrapper for FixedTarget<'_, E> {
    type Inner = E;
    fn inner(&self) -> &E {
        self.env
    }
    fn inner_mut(&mut self) -> &mut E {
        self.env
    }
    fn reset(&mut self, seed: u64) -> Obs {
        self.env.reset_to(self.x_d_m, seed)
    }
}

/// Per-episode bookkeeping shared by every environment.
#[derive(Clone, Debug)]
pub struct EpisodeCore {
    task: Task,
    nominal: Tissue,
    cost_to_go: CostToGo,
    x_d_m: f64,
    j_star: f64,
    force_ref_n: f64,
    x_prev_m: f64,
    steps: usize,
    shield: Shield,
    /// What the shield's envelope covers beyond the nominal tissue.
    covered: Vec<Tissue>,
    covered_randomization: Option<Randomization>,
    covered_noise: NoiseBound,
    clinical: Option<ClinicalBook>,
}

/// The clinical task's books: time, working time, releases, and the
/// ischaemia of the tissue under the blade (the truth for the cost, and the
/// controller's own estimate from the sensed pressure for its observation).
#[derive(Clone, Debug, PartialEq)]
struct ClinicalBook {
    spec: crate::task::ClinicalSpec,
    truth: crate::ischaemia::IschaemiaState,
    estimate: crate::ischaemia::IschaemiaState,
    time_s: f64,
    work_s: f64,
    since_release_s: f64,
    releases: usize,
    working: bool,
    probability: f64,
}

impl ClinicalBook {
    fn new(spec: crate::task::ClinicalSpec) -> Self {
        Self {
            spec,
            truth: crate::ischaemia::IschaemiaState::new(),
            estimate: crate::ischaemia::IschaemiaState::new(),
            time_s: 0.0,
            work_s: 0.0,
            since_release_s: 0.0,
            releases: 0,
            working: false,
            probability: 0.0,
        }
    }

    /// Advance one step to true displacement `x_m` and pressures (true and
    /// sensed, Pa); the step's cost: lost time plus the harm's increment.
    fn advance(&mut self, x_m: f64, true_pa: f64, sensed_pa: f64, ts_s: f64) -> f64 {
        let p = &self.spec.ischaemia;
        self.truth.advance(p, true_pa, ts_s);
        self.estimate.advance(p, sensed_pa, ts_s);
        self.time_s += ts_s;
        let working = self.spec.working(x_m);
        if self.working && !working {
            self.releases += 1;
            self.since_release_s = 0.0;
        } else {
            self.since_release_s += ts_s;
        }
        self.working = working;
        if working {
            self.work_s += ts_s;
        }
        let probability = self.truth.infarct_probability(p);
        let harm = self.spec.harm_weight_s * (probability - self.probability);
        self.probability = probability;
        if working {
            harm
        } else {
            ts_s + harm
        }
    }

    fn done(&self) -> bool {
        self.work_s >= self.spec.hold_s - 1e-9
    }

    fn outcome(&self) -> ClinicalOutcome {
        let p = &self.spec.ischaemia;
        ClinicalOutcome {
            completed: self.done(),
            work_s: self.work_s,
            lost_time_s: self.time_s - self.work_s,
            releases: self.releases,
            ischaemic_dose_min: self.truth.dose(),
            peak_load_min: self.truth.peak_load(),
            infarct_probability: self.probability,
            injury: self.truth.injury(p),
        }
    }
}

/// What a clinical episode did to the surgeon's time and to the tissue.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ClinicalOutcome {
    /// The required working time was reached.
    pub completed: bool,
    /// Working time at the exposure, s.
    pub work_s: f64,
    /// Time not working (before the first exposure and during releases), s.
    pub lost_time_s: f64,
    /// Times the blade left the exposure after working there.
    pub releases: usize,
    /// Cumulative ischaemic dose, min of complete-ischaemia equivalent
    /// ([`crate::ischaemia::IschaemiaState::dose`]).
    pub ischaemic_dose_min: f64,
    /// Largest ischaemic load, min ([`crate::ischaemia::IschaemiaState::peak_load`]).
    pub peak_load_min: f64,
    /// Infarct probability of the peak load.
    pub infarct_probability: f64,
    /// An infarct is more likely than not.
    pub injury: bool,
}

impl EpisodeCore {
    /// Bookkeeping for `task` with the `nominal` tissue (the one the reward's
    /// shaping and the observation's normalisation assume).
    pub fn new(task: Task, nominal: Tissue) -> Self {
        let cost_to_go = CostToGo::new(&nominal, &task.weights, task.deformation_limit_m);
        let shield = Shield::new(SafetyEnvelope::new(
            &task,
            &[&nominal],
            None,
            NoiseBound::default(),
        ));
        let x_d_m = task.target.nominal_m();
        let mut core = Self {
            task,
            nominal,
            cost_to_go,
            x_d_m,
            j_star: 1.0,
            force_ref_n: 1.0,
            x_prev_m: 0.0,
            steps: 0,
            shield,
            covered: Vec::new(),
            covered_randomization: None,
            covered_noise: NoiseBound::default(),
            clinical: None,
        };
        core.clinical = core.task.clinical.map(ClinicalBook::new);
        core.set_target(x_d_m);
        core
    }

    fn rebuild_shield(&mut self) {
        let mut tissues = vec![&self.nominal];
        tissues.extend(self.covered.iter());
        let envelope = SafetyEnvelope::new(
            &self.task,
            &tissues,
            self.covered_randomization.as_ref(),
            self.covered_noise,
        );
        self.shield = Shield::new(envelope);
    }

    /// Widen the shield's envelope to an actual tissue besides the nominal one.
    pub fn cover_tissue(&mut self, tissue: &Tissue) {
        if *tissue != self.nominal && !self.covered.contains(tissue) {
            self.covered.push(tissue.clone());
            self.rebuild_shield();
        }
    }

    /// Widen the shield's envelope to a randomisation range and its sensors.
    pub fn cover_randomization(&mut self, randomization: &Randomization) {
        self.covered_randomization = Some(randomization.clone());
        self.rebuild_shield();
    }

    /// Widen the shield's sensor bound (the arm's own sensors).
    pub fn cover_noise(&mut self, noise: NoiseBound) {
        self.covered_noise = self.covered_noise.max(noise);
        self.rebuild_shield();
    }

    /// The shield (its envelope, counters).
    pub fn shield(&self) -> &Shield {
        &self.shield
    }

    /// The clinical books of this episode so far (clinical tasks only).
    pub fn clinical_outcome(&self) -> Option<ClinicalOutcome> {
        self.clinical.as_ref().map(ClinicalBook::outcome)
    }

    /// This episode's patient has mean arterial pressure `map_mmhg` (a
    /// randomised draw); call after `begin`.
    pub(crate) fn set_map_mmhg(&mut self, map_mmhg: Option<f64>) {
        if let (Some(b), Some(m)) = (&mut self.clinical, map_mmhg) {
            b.spec.ischaemia.map_mmhg = m;
        }
    }

    /// The task.
    pub fn task(&self) -> &Task {
        &self.task
    }

    /// The nominal tissue.
    pub fn nominal_tissue(&self) -> &Tissue {
        &self.nominal
    }

    /// The Eq. 1 cost-to-go on the nominal tissue.
    pub fn cost_to_go(&self) -> &CostToGo {
        &self.cost_to_go
    }

    /// This episode's target, m.
    pub fn x_d_m(&self) -> f64 {
        self.x_d_m
    }

    /// `J*` of this episode's target (the reward's scale).
    pub fn j_star(&self) -> f64 {
        self.j_star
    }

    /// Steps taken this episode.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Shield interventions this episode.
    pub fn interventions(&self) -> usize {
        self.shield.interventions()
    }

    /// Shield retreats this episode.
    pub fn retreats(&self) -> usize {
        self.shield.retreats()
    }

    /// Begin an episode aimed at `x_d_m` from a true and a sensed state.
    pub fn begin(&mut self, x_d_m: f64, truth: Measurement, sensed: Measurement) -> Obs {
        self.set_target(x_d_m);
        self.x_prev_m = truth.x_m;
        self.steps = 0;
        self.clinical = self.task.clinical.map(ClinicalBook::new);
        self.shield
            .reset(sensed.x_m, self.nominal.pressure_pa(sensed.force_n));
        self.observe(sensed.x_m, sensed.force_n)
    }

    fn set_target(&mut self, x_d_m: f64) {
        self.x_d_m = x_d_m;
        self.j_star = self.cost_to_go.optimum(x_d_m).max(f64::MIN_POSITIVE);
        self.force_ref_n = self.nominal.elastic_force_n(x_d_m).max(1e-9);
    }

    /// The observation of a measured state.
    #[inline]
    pub fn observe(&self, x_m: f64, force_n: f64) -> Obs {
        let mut features = [0.0; MAX_OBS];
        features[0] = centred(x_m / self.x_d_m);
        features[1] = centred(force_n / self.force_ref_n);
        let dim = if let Some(b) = &self.clinical {
            features[2] = b.time_s / b.spec.hold_s;
            features[3] = b.since_release_s / RELEASE_TIME_REF_S;
            features[4] = b.estimate.load() / b.spec.ischaemia.load_50_min;
            5
        } else if self.task.target_in_observation {
            features[2] = (self.x_d_m - X_D_REF_M) / X_D_HALF_RANGE_M;
            3
        } else {
            2
        };
        Obs {
            x_m,
            force_n,
            x_d_m: self.x_d_m,
            features,
            dim,
        }
    }

    /// Pass an action through the safety shield: within `[0, v_max]`, no
    /// step past the pressure or deformation limit; NaN becomes a stop and a
    /// fault.
    #[inline]
    pub fn command(&mut self, action_m_s: f64) -> Command {
        self.command_with_carry(action_m_s, 0.0, f64::INFINITY)
    }

    /// [`EpisodeCore::command`] for a blade that may travel `carry_m` (m)
    /// past the commanded advance and stops at `decel_m_s2`
    /// ([`Shield::filter_with_carry`]).
    #[inline]
    pub fn command_with_carry(
        &mut self,
        action_m_s: f64,
        carry_m: f64,
        decel_m_s2: f64,
    ) -> Command {
        let (v_m_s, intervention) = self
            .shield
            .filter_with_carry(&self.task, action_m_s, carry_m, decel_m_s2);
        Command {
            v_m_s,
            fault: action_m_s.is_nan().then_some(Fault::NanAction),
            intervention,
        }
    }

    /// Close a step given the true and sensed post-step states: cost,
    /// reward and terminal conditions from the truth, the observation from
    /// the sensors. `peak_pressure_pa` and `limit_breaches` are the step's
    /// true peak pressure and breaches when the environment resolves the
    /// step finer than its end point (the arm's substeps); `None` takes the
    /// end point.
    pub fn finish_step(
        &mut self,
        truth: Measurement,
        sensed: Measurement,
        command: Command,
        fault: Option<Fault>,
        substeps: Option<(f64, u32)>,
    ) -> Step {
        let Measurement { x_m, force_n } = truth;
        let v_cmd_m_s = command.v_m_s;
        let fault = fault.or(command.fault.clone());
        // The shield reads the largest contact pressure of the step: in the
        // arm the 1 kHz force sensor sees the fold's dynamics, and the end
        // point alone can catch the contact between two swings.
        let sensed_pa = self.nominal.pressure_pa(sensed.force_n);
        let step_peak_pa = substeps.map_or(sensed_pa, |(peak, _)| peak.max(sensed_pa));
        self.shield.observe(sensed.x_m, step_peak_pa, v_cmd_m_s);
        let task = &self.task;
        let x_prev = self.x_prev_m;
        let v_m_s = (x_m - x_prev) / task.ts_s;
        let pressure_true_pa = self.nominal.pressure_pa(force_n);
        let (mut cost_j, clinical_done) = match &mut self.clinical {
            Some(b) => {
                let c = b.advance(x_m, pressure_true_pa, sensed_pa, task.ts_s);
                (c, b.done())
            }
            None => (task.step_cost(self.x_d_m, x_m, force_n, v_m_s), false),
        };
        let retreat = command.intervention == Some(Intervention::Retreat);
        // A retreat by the shield is not the policy closing the fold.
        let termination = task
            .terminal(self.x_d_m, x_prev, x_m)
            .filter(|t| !(retreat && *t == Termination::Closing));
        let pressure_pa = self.nominal.pressure_pa(force_n);
        let (peak_pressure_pa, limit_breaches) =
            substeps.unwrap_or((pressure_pa, u32::from(pressure_pa > task.pressure_limit_pa)));
        let blow_up = fault.as_ref().is_some_and(Fault::ends_episode);
        let terminated = termination.is_some() || blow_up || clinical_done;
        if self.clinical.is_some() && (termination.is_some() || blow_up) {
            // An overshoot or a fault ends the retraction: the rest of the
            // horizon is lost working time.
            cost_j += task.horizon_steps.saturating_sub(self.steps + 1) as f64 * task.ts_s;
        }
        let reward = match task.reward {
            RewardMode::Clinical => -cost_j / task.clinical.map_or(1.0, |c| c.hold_s),
            RewardMode::Paper(p) => p.value(self.x_d_m - x_m, force_n, v_m_s, terminated),
            RewardMode::Variational(r) => {
                let shaping = self.cost_to_go.value(x_prev, self.x_d_m)
                    - self.cost_to_go.value(x_m, self.x_d_m);
                let base = -(cost_j - (1.0 + r.end_weight) * shaping) / self.j_star;
                if terminated {
                    base + r.penalty
                } else {
                    base
                }
            }
        };
        self.steps += 1;
        self.x_prev_m = x_m;
        let truncated = !terminated && self.steps >= task.horizon_steps;
        Step {
            obs: self.observe(sensed.x_m, sensed.force_n),
            reward,
            terminated,
            truncated,
            info: StepInfo {
                x_m,
                force_n,
                sensed_x_m: sensed.x_m,
                sensed_force_n: sensed.force_n,
                pressure_pa,
                v_cmd_m_s,
                v_m_s,
                cost_j,
                termination,
                fault,
                intervention: command.intervention,
                peak_pressure_pa,
                limit_breaches,
            },
        }
    }
}
