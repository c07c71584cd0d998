//! The per-step bookkeeping every environment shares ([`EpisodeCore`]).

use super::clinical::{ClinicalBook, ClinicalOutcome};
use super::maps::{peak_ratio, HarmMaps, TiltMaps};
use super::step::{centred, Command, Fault, Measurement, Obs, Step, StepInfo};
use super::{MAX_OBS, RELEASE_TIME_REF_S, X_D_HALF_RANGE_M, X_D_REF_M};
use crate::safety::{Intervention, NoiseBound, PeakRatio, SafetyEnvelope, Shield};
use crate::task::{CostToGo, RewardMode, Task, Termination};
use crate::tissue::{Randomization, Tissue};

/// Centre of the surgery observation's blood-pressure feature, mmHg.
pub const MEAN_ARTERIAL_REF_MMHG: f64 = 85.0;

/// Half-range of the surgery observation's blood-pressure feature, mmHg
/// (-1 at 50, +1 at 120).
pub const MEAN_ARTERIAL_HALF_RANGE_MMHG: f64 = 35.0;

/// What the operating room shows now on the surgery benchmark.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurgeryNow {
    /// Time since the start, s.
    pub t_s: f64,
    /// The surgeon needs the exposure.
    pub demand: bool,
    /// Mean arterial pressure, mmHg.
    pub mean_arterial_mmhg: f64,
    /// The exposure needed (or last needed, in a pause), m.
    pub exposure_m: f64,
    /// The flow monitor's last reading, the tissue's flow under the blade
    /// over its normal (the literature's hidden state with a monitor: a
    /// reading every `flow_sample_s`, noisy); None without one.
    pub flow_fraction: Option<f64>,
}

/// Per-episode bookkeeping shared by every environment.
#[derive(Clone, Debug)]
pub struct EpisodeCore {
    pub(super) task: Task,
    pub(super) nominal: Tissue,
    pub(super) cost_to_go: CostToGo,
    pub(super) x_d_m: f64,
    pub(super) j_star: f64,
    pub(super) force_ref_n: f64,
    pub(super) x_prev_m: f64,
    pub(super) steps: usize,
    pub(super) shield: Shield,
    /// What the shield's envelope covers beyond the nominal tissue.
    pub(super) covered: Vec<Tissue>,
    pub(super) covered_randomization: Option<Randomization>,
    pub(super) covered_noise: NoiseBound,
    /// The peak cell's ratio over the covered tissues when the task has the
    /// shield certify it, else the unit ratio (kept while only the sensors
    /// widen).
    pub(super) peak: PeakRatio,
    pub(super) clinical: Option<ClinicalBook>,
    /// The worst region's harm ([`crate::task::ClinicalSpec::harm_cell_m`]).
    pub(super) harm: Option<HarmMaps>,
    /// The blade's tilt about its width now, rad ([`Task::tilt_max_rad`]).
    pub(super) tilt_rad: f64,
    /// The tilt table of the episode's tissue, with the task's tilt control.
    pub(super) tilt: Option<TiltMaps>,
    /// The fold's incline this episode, rad ([`Task::incline_for_seed`]).
    pub(super) incline_rad: f64,
}

impl EpisodeCore {
    /// Bookkeeping for `task` with the `nominal` tissue (the one the reward's
    /// shaping and the observation's normalisation assume).
    pub fn new(task: Task, nominal: Tissue) -> Self {
        let cost_to_go = CostToGo::new(&nominal, &task.weights, task.deformation_limit_m);
        let peak = peak_ratio(&task, &[&nominal], None);
        let shield = Shield::new(SafetyEnvelope::new(
            &task,
            &[&nominal],
            None,
            NoiseBound::default(),
        ))
        .with_peak_ratio(peak.clone());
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
            peak,
            clinical: None,
            harm: None,
            tilt_rad: 0.0,
            tilt: None,
            incline_rad: 0.0,
        };
        core.clinical = core.task.clinical.map(ClinicalBook::new);
        if core.literature().is_some() {
            // The shield's sensor bound covers the drifting force sensor.
            core.rebuild_shield(false);
        }
        core.incline_rad = core.task.incline_rad();
        let nominal = core.nominal.clone();
        core.set_harm_tissue(&nominal);
        core.set_target(x_d_m);
        core
    }

    /// The blade's tilt about its width now, rad.
    pub fn tilt_rad(&self) -> f64 {
        self.tilt_rad
    }

    /// The blade's tilt relative to the fold's surface, rad (positive: the
    /// tip pressed deeper).
    pub(crate) fn relative_tilt_rad(&self) -> f64 {
        self.tilt_rad + self.incline_rad
    }

    /// The fold's incline this episode, rad (hidden from the controller).
    pub fn incline_rad(&self) -> f64 {
        self.incline_rad
    }

    /// The blade's tilt for the step being closed, rad: the command in the
    /// kinematic model, the pose in the arm. Environments call it before
    /// [`EpisodeCore::finish_step`].
    pub(crate) fn set_tilt_rad(&mut self, tilt_rad: f64) {
        self.tilt_rad = tilt_rad;
    }

    /// A tilt command held to the task's range, rad (0 without the tilt
    /// control; NaN holds the present tilt).
    pub(crate) fn clamp_tilt_rad(&self, tilt_rad: f64) -> f64 {
        match self.task.tilt_max_rad() {
            None => 0.0,
            Some(_) if tilt_rad.is_nan() => self.tilt_rad,
            Some(m) => tilt_rad.clamp(-m, m),
        }
    }

    /// The shield (its envelope, counters).
    pub fn shield(&self) -> &Shield {
        &self.shield
    }

    /// The clinical books of this episode so far (clinical tasks only).
    pub fn clinical_outcome(&self) -> Option<ClinicalOutcome> {
        self.clinical.as_ref().map(ClinicalBook::outcome)
    }

    /// The clinical books' true ischaemia parameters this episode (the
    /// patient's drawn mean arterial pressure, and on the surgery benchmark
    /// the patient's recovery time; there the pressure moves with
    /// [`crate::task::Procedure::mean_arterial_mmhg`]). None off the clinical tasks.
    pub fn ischaemia_params(&self) -> Option<crate::ischaemia::IschaemiaParams> {
        self.clinical.as_ref().map(|b| b.spec.ischaemia)
    }

    /// This episode's patient has mean arterial pressure `mean_arterial_mmhg` (a
    /// randomised draw); call after `begin`.
    pub(crate) fn set_mean_arterial_mmhg(&mut self, mean_arterial_mmhg: Option<f64>) {
        if let (Some(b), Some(m)) = (&mut self.clinical, mean_arterial_mmhg) {
            b.spec.ischaemia.mean_arterial_mmhg = m;
        }
    }

    /// Draw this episode's procedure on the surgery benchmark (`seed` is
    /// the episode seed); call after `begin`. Nothing on other tasks.
    pub(crate) fn set_episode_seed(&mut self, seed: u64) {
        self.incline_rad = self.task.incline_for_seed(seed);
        if let Some(b) = &mut self.clinical {
            b.draw_procedure(seed);
        }
    }

    /// The surgery benchmark's procedure this episode (hidden from the
    /// controller's observation but for what it shows now: see
    /// `EpisodeCore::surgery_now`).
    pub fn procedure(&self) -> Option<&crate::task::Procedure> {
        self.clinical
            .as_ref()
            .and_then(|b| b.surgery.as_ref())
            .map(|s| &s.procedure)
    }

    /// The literature's hidden state of the task, if it has it
    /// ([`crate::task::LiteratureSpec`], the `surgery-v2` suite).
    pub fn literature(&self) -> Option<crate::task::LiteratureSpec> {
        self.task.clinical?.surgery?.literature
    }

    /// How far the fold's rest position has moved away from the blade now,
    /// m: the literature's drift (brain shift, CSF drainage); 0 otherwise.
    /// The kinematic model compresses the tissue by the blade's position
    /// less this.
    pub fn rest_offset_m(&self) -> f64 {
        let Some(b) = self.clinical.as_ref() else {
            return 0.0;
        };
        b.surgery
            .as_ref()
            .map_or(0.0, |s| s.procedure.rest_offset_m(b.time_s))
    }

    /// The factor on the tissue's relaxation time constants now: on the
    /// surgery benchmark the patient's hidden factor per re-retraction to
    /// the power of the re-retractions so far (re-openings after the blade
    /// came back past half the exposure: Hongo 1987); 1 otherwise. The
    /// environments apply it to the tissue before each step.
    pub fn relaxation_slowdown(&self) -> f64 {
        self.clinical
            .as_ref()
            .and_then(|b| b.surgery.as_ref())
            .map_or(1.0, |s| s.procedure.relaxation_slowdown(s.re_retractions))
    }

    /// What the operating room shows now on the surgery benchmark: whether
    /// the surgeon needs the exposure, the mean arterial pressure (mmHg) and
    /// the exposure needed (m), with the time (s).
    pub(crate) fn surgery_now(&self) -> Option<SurgeryNow> {
        let b = self.clinical.as_ref()?;
        let s = b.surgery.as_ref()?;
        let (demand, mean_arterial_mmhg, exposure_m) = s.now(b.time_s);
        Some(SurgeryNow {
            t_s: b.time_s,
            demand,
            mean_arterial_mmhg,
            exposure_m,
            flow_fraction: s
                .literature
                .as_ref()
                .filter(|_| s.spec.literature.is_some_and(|l| l.flow_sample_s > 0.0))
                .map(|l| l.flow_reading),
        })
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
        self.tilt_rad = 0.0;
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
        let dim = if let Some(now) = self.surgery_now() {
            // What the operating room shows: the demand as it happens, the
            // arterial line, the time since the last release.
            let b = self.clinical.as_ref().expect("surgery is clinical");
            features[0] = centred(x_m / now.exposure_m);
            features[2] = if now.demand { 1.0 } else { -1.0 };
            features[3] =
                (now.mean_arterial_mmhg - MEAN_ARTERIAL_REF_MMHG) / MEAN_ARTERIAL_HALF_RANGE_MMHG;
            features[4] = b.since_release_s / RELEASE_TIME_REF_S;
            // The exposure the surgeon asks for, over the deepest a phase
            // may ask for (the task's target): the yardsticks read it, and
            // with `x / exposure` alone a policy whose action is a blade
            // position cannot tell where the window is.
            features[5] = centred(now.exposure_m / self.x_d_m);
            match now.flow_fraction {
                Some(f) => {
                    // The flow monitor's reading (1: normal flow).
                    features[6] = centred(f);
                    7
                }
                None => 6,
            }
        } else if let Some(b) = &self.clinical {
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
        let dim = match (self.task.tilt_max_rad(), &self.tilt) {
            (Some(max), Some(t)) => {
                // The tilt, and what sensors along the blade's two ends
                // read of the map (the truth's map at the sensed depth).
                features[dim] = self.tilt_rad / max;
                features[dim + 1] = t.table.at(x_m, self.relative_tilt_rad()).imbalance();
                dim + 2
            }
            _ => dim,
        };
        Obs {
            x_m,
            force_n,
            x_d_m: self.x_d_m,
            features,
            dim,
            surgery: self.surgery_now(),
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
    pub(crate) fn command_with_carry(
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
    pub(crate) fn finish_step(
        &mut self,
        truth: Measurement,
        sensed: Measurement,
        command: Command,
        fault: Option<Fault>,
        substeps: Option<(f64, u32)>,
    ) -> Step {
        let fault = fault.or(command.fault.clone());
        // 0. The literature's force sensor: its drift and noise.
        let sensed = self.sensor_model(truth, sensed);
        // 1. The shield reads what the sensors saw.
        let sensed_pa = self.shield_reads(sensed, command.v_m_s, substeps);
        // 2. The tissue: the step's true pressures.
        let pressures = self.pressures(truth, substeps);
        // 3. The books: the step's cost (on a clinical task, its harm and
        //    lost time).
        let v_m_s = (truth.x_m - self.x_prev_m) / self.task.ts_s;
        let (cost_j, clinical_done) = self.book(truth, sensed, sensed_pa, &pressures, v_m_s);
        // 4. The end of the episode, and what an early end costs.
        let (termination, terminated, cost_j) =
            self.episode_end(truth.x_m, &command, fault.as_ref(), clinical_done, cost_j);
        // 5. The reward.
        let reward = self.reward(truth, v_m_s, cost_j, terminated);
        // 6. The clock, and the observation from the sensors.
        self.steps += 1;
        self.x_prev_m = truth.x_m;
        let truncated = !terminated && self.steps >= self.task.horizon_steps;
        Step {
            obs: self.observe(sensed.x_m, sensed.force_n),
            reward,
            terminated,
            truncated,
            info: StepInfo {
                x_m: truth.x_m,
                force_n: truth.force_n,
                sensed_x_m: sensed.x_m,
                sensed_force_n: sensed.force_n,
                pressure_pa: pressures.true_pa,
                v_cmd_m_s: command.v_m_s,
                v_m_s,
                cost_j,
                termination,
                fault,
                intervention: command.intervention,
                peak_pressure_pa: pressures.peak_pa,
                limit_breaches: pressures.limit_breaches,
                low_perfusion_s: self
                    .clinical
                    .as_ref()
                    .and_then(|b| b.surgery.as_ref())
                    .map_or(0.0, |s| s.low.current_s),
                tilt_rad: self.tilt_rad,
                peak_cell_pa: pressures.peak_cell_pa,
            },
        }
    }

    /// Stage 0 of a step: the literature's force sensor adds its drift
    /// (re-zeroed when the blade is free) and noise to the sensed force;
    /// nothing without it.
    fn sensor_model(&mut self, truth: Measurement, mut sensed: Measurement) -> Measurement {
        let ts_s = self.task.ts_s;
        if let Some(l) = self
            .clinical
            .as_mut()
            .and_then(|b| b.surgery.as_mut())
            .and_then(|s| s.literature.as_mut())
        {
            sensed.force_n += l.force_error_n(truth.force_n, ts_s);
        }
        sensed
    }

    /// Stage 1 of a step: the shield reads the sensed state and the step's
    /// largest sensed pressure (in the arm the 1 kHz force sensor sees the
    /// fold's dynamics, and the end point alone can miss the contact
    /// between two swings). Returns the sensed end-point pressure, Pa.
    fn shield_reads(
        &mut self,
        sensed: Measurement,
        v_cmd_m_s: f64,
        substeps: Option<(f64, u32)>,
    ) -> f64 {
        let sensed_pa = self.nominal.pressure_pa(sensed.force_n);
        let step_peak_pa = substeps.map_or(sensed_pa, |(peak, _)| peak.max(sensed_pa));
        self.shield.observe(sensed.x_m, step_peak_pa, v_cmd_m_s);
        sensed_pa
    }

    /// Stage 2 of a step: its true pressures. `substeps` are the arm's peak
    /// and breaches over its physics substeps; `None` takes the end point.
    fn pressures(&self, truth: Measurement, substeps: Option<(f64, u32)>) -> StepPressures {
        let true_pa = self.nominal.pressure_pa(truth.force_n);
        let rel_tilt = self.relative_tilt_rad();
        let peak_cell_pa = self
            .tilt
            .as_ref()
            .map(|t| t.table.peak_cell_pa(truth.x_m, rel_tilt, true_pa));
        let (peak_pa, limit_breaches) =
            substeps.unwrap_or((true_pa, u32::from(true_pa > self.task.pressure_limit_pa)));
        StepPressures {
            true_pa,
            peak_cell_pa,
            peak_pa,
            limit_breaches,
        }
    }

    /// Stage 3 of a step: its cost, and whether the clinical books say the
    /// episode is over. On a clinical task the books score the harm on the
    /// contact map's worst cell when the task has one (at the blade's tilt
    /// with the tilt control), else on the blade's mean.
    fn book(
        &mut self,
        truth: Measurement,
        sensed: Measurement,
        sensed_pa: f64,
        pressures: &StepPressures,
        v_m_s: f64,
    ) -> (f64, bool) {
        let task = &self.task;
        match &mut self.clinical {
            Some(b) => {
                let (harm_true_pa, harm_sensed_pa) = match &self.harm {
                    Some(h) => (
                        pressures
                            .peak_cell_pa
                            .unwrap_or_else(|| h.actual.peak_cell_pa(truth.x_m, pressures.true_pa)),
                        h.nominal.peak_cell_pa(sensed.x_m, sensed_pa),
                    ),
                    None => (pressures.true_pa, sensed_pa),
                };
                let c = b.advance(truth.x_m, harm_true_pa, harm_sensed_pa, task.ts_s);
                (c, b.done())
            }
            None => (
                task.step_cost(self.x_d_m, truth.x_m, truth.force_n, v_m_s),
                false,
            ),
        }
    }

    /// Stage 4 of a step: the termination (a retreat by the shield is not
    /// the policy closing the fold), whether the episode ends, and the cost
    /// with what an early end loses (an overshoot or a fault ends the
    /// retraction: the rest of the horizon, in surgery of the demand, is
    /// lost working time).
    fn episode_end(
        &self,
        x_m: f64,
        command: &Command,
        fault: Option<&Fault>,
        clinical_done: bool,
        mut cost_j: f64,
    ) -> (Option<Termination>, bool, f64) {
        let task = &self.task;
        let retreat = command.intervention == Some(Intervention::Retreat);
        let termination = task
            .terminal(self.x_d_m, self.x_prev_m, x_m)
            .filter(|t| !(retreat && *t == Termination::Closing));
        let blow_up = fault.is_some_and(Fault::ends_episode);
        let terminated = termination.is_some() || blow_up || clinical_done;
        if let (Some(b), true) = (&self.clinical, termination.is_some() || blow_up) {
            cost_j += b.loss_if_ended(task.horizon_steps.saturating_sub(self.steps + 1), task.ts_s);
        }
        (termination, terminated, cost_j)
    }

    /// Stage 5 of a step: the reward of the task's reward mode.
    fn reward(&self, truth: Measurement, v_m_s: f64, cost_j: f64, terminated: bool) -> f64 {
        let task = &self.task;
        let x_m = truth.x_m;
        match task.reward {
            RewardMode::Clinical => -cost_j / task.clinical_reward_scale_s(),
            RewardMode::Paper(p) => p.value(self.x_d_m - x_m, truth.force_n, v_m_s, terminated),
            RewardMode::Variational(r) => {
                let shaping = self.cost_to_go.value(self.x_prev_m, self.x_d_m)
                    - self.cost_to_go.value(x_m, self.x_d_m);
                let base = -(cost_j - (1.0 + r.end_weight) * shaping) / self.j_star;
                if terminated {
                    base + r.penalty
                } else {
                    base
                }
            }
        }
    }
}

/// A step's true pressures (stage 2 of [`EpisodeCore::finish_step`]).
#[derive(Clone, Copy, Debug)]
struct StepPressures {
    /// The blade's mean contact pressure at the step's end, Pa.
    true_pa: f64,
    /// The contact map's peak cell at the blade's tilt, Pa (the tilt
    /// control only).
    peak_cell_pa: Option<f64>,
    /// The step's largest mean pressure, Pa (the arm: over its substeps).
    peak_pa: f64,
    /// Substeps over the limit (the end point's 0 or 1 without substeps).
    limit_breaches: u32,
}
