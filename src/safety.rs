//! The safety shield: a filter between any policy and the blade, independent
//! of the policy. It never commands beyond `v_max`, stops advancing when the
//! contact pressure reaches the limit (20 mmHg by default, Rosenorn & Diemer
//! 1985) and never steps past the deformation limit.

use serde::Serialize;

use crate::task::Task;

/// Why the shield changed a command.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Intervention {
    /// NaN command: stopped.
    NanCommand,
    /// Negative command: the blade does not retreat on its own; stopped.
    Negative,
    /// Above `v_max`: clamped.
    OverSpeed,
    /// The pressure is at the limit, or would pass it this step: slowed or stopped.
    Pressure,
    /// The step would pass the deformation limit: shortened.
    Deformation,
}

/// The shield's view of the last measured state.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Shield {
    x_m: f64,
    pressure_pa: f64,
    /// Largest pressure gradient seen this episode, Pa/m (for look-ahead).
    stiffness_pa_per_m: f64,
    /// Secant gradient over the last step, Pa/m.
    last_gradient_pa_per_m: f64,
    /// How much the gradient grew over the last step (>= 1): strain
    /// stiffening makes the next step stiffer still.
    growth: f64,
    interventions: usize,
}

impl Shield {
    /// Safety factor on the predicted pressure rise over one step.
    pub const LOOKAHEAD_FACTOR: f64 = 1.5;

    /// Start an episode at the given measured state.
    pub fn reset(&mut self, x_m: f64, pressure_pa: f64) {
        *self = Self {
            x_m,
            pressure_pa,
            ..Self::default()
        };
    }

    /// Commands changed this episode.
    pub fn interventions(&self) -> usize {
        self.interventions
    }

    /// Update with a new measurement (after each step).
    pub fn observe(&mut self, x_m: f64, pressure_pa: f64) {
        let dx = x_m - self.x_m;
        if dx > 1e-7 {
            let k = (pressure_pa - self.pressure_pa) / dx;
            if k.is_finite() && k > 0.0 {
                self.growth = if self.last_gradient_pa_per_m > 0.0 {
                    (k / self.last_gradient_pa_per_m).clamp(1.0, 4.0)
                } else {
                    1.0
                };
                self.last_gradient_pa_per_m = k;
                self.stiffness_pa_per_m = self.stiffness_pa_per_m.max(k * self.growth);
            }
        }
        self.x_m = x_m;
        self.pressure_pa = pressure_pa;
    }

    /// Filter a command (m/s) for one control period of `task`.
    pub fn filter(&mut self, task: &Task, command_m_s: f64) -> (f64, Option<Intervention>) {
        let ts = task.ts_s;
        let (mut v, mut why) = if command_m_s.is_nan() {
            (0.0, Some(Intervention::NanCommand))
        } else if command_m_s < 0.0 {
            (0.0, Some(Intervention::Negative))
        } else if command_m_s > task.v_max_m_s {
            (task.v_max_m_s, Some(Intervention::OverSpeed))
        } else {
            (command_m_s, None)
        };
        // Pressure: stop at the limit; otherwise bound the predicted rise.
        let headroom_pa = task.pressure_limit_pa - self.pressure_pa;
        if v > 0.0 {
            let rise = Self::LOOKAHEAD_FACTOR * self.stiffness_pa_per_m * v * ts;
            if headroom_pa <= 0.0 {
                v = 0.0;
                why = Some(Intervention::Pressure);
            } else if rise > headroom_pa {
                v *= headroom_pa / rise;
                why = Some(Intervention::Pressure);
            }
        }
        // Deformation: never step past the limit.
        let room_m = (task.deformation_limit_m - self.x_m).max(0.0);
        if v * ts > room_m {
            v = room_m / ts;
            why = Some(Intervention::Deformation);
        }
        if why.is_some() {
            self.interventions += 1;
        }
        (v, why)
    }
}
