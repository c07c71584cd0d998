//! Residual learning on a yardstick: an environment whose action is a
//! correction to a base controller's (Johannink et al. 2019, "Residual
//! reinforcement learning for robot control"; Silver et al. 2018). The base
//! (the MPC estimator, say) chooses its target position each step; the
//! learner's action shifts that target by up to `range_m` either way. A
//! policy that outputs the middle of its range is the base controller
//! exactly, so the learner starts where the base is and is scored by what
//! it adds.

use crate::env::{Env, EpisodeCore, Obs, Step};
use crate::task::{ActionScaling, Task};
use crate::tissue::Tissue;

use super::{surgery_obs, SurgeryController};

/// The surgery environment `E` with its action a correction to `base`:
/// the learner's normalised action `a` in `[0, 1]` moves the base's target
/// position by `(2 a - 1) range_m`. The task it shows a learner maps `a` to
/// `(2 a - 1) v_max` ([`ActionScaling::Signed`]); [`Env::step`] reads that
/// speed as the shift `speed / v_max * range_m`. Everything else (the
/// books, the shield, the observation) is the wrapped environment's.
pub struct Residual<E: Env, C: SurgeryController> {
    env: E,
    base: C,
    task: Task,
    range_m: f64,
    sensed: (f64, f64),
}

impl<E: Env, C: SurgeryController> Residual<E, C> {
    /// `env` (a surgery task) with its action a shift of `base`'s target by
    /// at most `range_m` (m, positive).
    pub fn new(env: E, base: C, range_m: f64) -> Self {
        let task = Task {
            action_scaling: ActionScaling::Signed,
            ..env.task().clone()
        };
        Self {
            env,
            base,
            task,
            range_m,
            sensed: (0.0, 0.0),
        }
    }

    /// The largest shift of the base's target, m.
    pub fn range_m(&self) -> f64 {
        self.range_m
    }

    /// The base controller.
    pub fn base(&self) -> &C {
        &self.base
    }
}

impl<E: Env, C: SurgeryController> Env for Residual<E, C> {
    fn task(&self) -> &Task {
        &self.task
    }
    fn obs_dim(&self) -> usize {
        self.env.obs_dim()
    }
    fn action_bounds_m_s(&self) -> (f64, f64) {
        (-self.task.v_max_m_s, self.task.v_max_m_s)
    }
    fn reset_to(&mut self, x_d_m: f64, seed: u64) -> Obs {
        self.base.reset();
        self.sensed = (0.0, 0.0);
        self.env.reset_to(x_d_m, seed)
    }
    fn step(&mut self, action_m_s: f64) -> Step {
        self.step_tilted(action_m_s, f64::NAN)
    }
    fn step_tilted(&mut self, action_m_s: f64, tilt_rad: f64) -> Step {
        let (x, p) = self.sensed;
        let o = surgery_obs(&self.env, x, p);
        let v_base = self.base.act(&o);
        let v_max = self.task.v_max_m_s;
        let shift = if action_m_s.is_nan() {
            action_m_s
        } else {
            (action_m_s / v_max).clamp(-1.0, 1.0) * self.range_m
        };
        let target = x + v_base * o.ts_s + shift;
        let step = self
            .env
            .step_tilted(((target - x) / o.ts_s).clamp(-v_max, v_max), tilt_rad);
        self.sensed = (
            step.info.sensed_x_m,
            self.env
                .core()
                .nominal_tissue()
                .pressure_pa(step.info.sensed_force_n),
        );
        step
    }
    fn x_d_m(&self) -> f64 {
        self.env.x_d_m()
    }
    fn core(&self) -> &EpisodeCore {
        self.env.core()
    }
    fn tissue(&self) -> Option<&Tissue> {
        self.env.tissue()
    }
}
