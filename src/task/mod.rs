//! What a retraction is, independent of how it is simulated: the target, the
//! limits, the cost `J`, the reward and the terminal conditions.
//!
//! Equations (seed numbering):
//! - Eq. 1, the predecessor's optimal speed law:
//!   `v(x) = sqrt((lambda_F e^2 F^2 + lambda_err e^2) / (2 lambda_v))`, `e = x_d - x`.
//! - Eq. 2, the kinematic model: `dx/dt = v`.
//! - Eq. 6, the seed's reward:
//!   `R = -((l1 e^2 F^2 + l1 l3 e^2) / (v + 1e-4) + l2 v) + Penalty`.
//! - The variational cost: `J = sum_t Ts (g(x_{t+1}) + 2 lambda_v v_t^2)`,
//!   `g = lambda_F e^2 F^2 + lambda_err e^2`, on the post-step state.

mod action;
mod clinical;
mod cost;
mod literature;
mod preset;
mod reward;
mod shield;
mod surgery;
mod tilt;
mod validate;

pub use action::ActionScaling;
pub use clinical::ClinicalSpec;
pub use cost::{CostToGo, CostWeights};
pub use literature::{LiteratureDraw, LiteratureSpec};
pub use preset::Preset;
pub use reward::{PaperReward, RewardMode, VariationalReward};
pub use shield::ShieldSpec;
pub use surgery::{Hypotension, Procedure, SurgerySpec, MAX_DURATION_S, MAX_PHASES};
pub use tilt::{TiltSpec, MAX_TILT_RAD};

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::tissue::PA_PER_MMHG;

/// Where the retraction should end.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Target {
    /// The same target every episode.
    Fixed {
        /// Target displacement `x_d`, m.
        x_d_m: f64,
    },
    /// A target drawn uniformly per episode.
    Uniform {
        /// Smallest target, m.
        min_m: f64,
        /// Largest target, m.
        max_m: f64,
    },
}

impl Target {
    /// The target's nominal (mid-range) value, m.
    pub fn nominal_m(&self) -> f64 {
        match *self {
            Target::Fixed { x_d_m } => x_d_m,
            Target::Uniform { min_m, max_m } => 0.5 * (min_m + max_m),
        }
    }

    /// The largest target this can produce, m.
    pub fn max_m(&self) -> f64 {
        match *self {
            Target::Fixed { x_d_m } => x_d_m,
            Target::Uniform { max_m, .. } => max_m,
        }
    }
}

/// Why an episode ended early (seed Algorithm 4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Termination {
    /// Opened past `x_d + dx`.
    Overshoot,
    /// Negative displacement.
    Negative,
    /// Closed again before reaching the target.
    Closing,
}

impl Termination {
    /// Every termination, in code order (code `k + 1`; 0 is none).
    pub const ALL: [Termination; 3] = [Self::Overshoot, Self::Negative, Self::Closing];

    /// Its name, as serialised.
    pub fn name(self) -> &'static str {
        match self {
            Self::Overshoot => "overshoot",
            Self::Negative => "negative",
            Self::Closing => "closing",
        }
    }

    /// The code of an optional termination: 0 for none, else its position
    /// in [`Termination::ALL`] plus 1.
    pub fn code(t: Option<Self>) -> u8 {
        t.map_or(0, |t| {
            Self::ALL.iter().position(|&a| a == t).unwrap_or(0) as u8 + 1
        })
    }
}

/// Longest episode a task may ask for, control steps (10^7: about 4 months
/// at the clinical 1 s period).
pub const MAX_HORIZON_STEPS: usize = 10_000_000;

/// A retraction task.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Task {
    /// The target displacement.
    pub target: Target,
    /// Overshoot tolerance `dx`: past `x_d + dx` the episode terminates, m. Default 1 mm.
    pub overshoot_tolerance_m: f64,
    /// Success: the episode ends within this distance of `x_d` without termination, m. Default 0.1 mm.
    pub success_tolerance_m: f64,
    /// Control period `Ts`, s. Default 0.02.
    pub ts_s: f64,
    /// Steps per episode. Default 200 (4 s).
    pub horizon_steps: usize,
    /// Largest blade speed, m/s. Default 0.05.
    pub v_max_m_s: f64,
    /// Cost weights (seed Table 1).
    pub weights: CostWeights,
    /// The reward the learner sees.
    pub reward: RewardMode,
    /// Contact pressure limit, Pa. Default 20 mmHg (Rosenorn & Diemer 1985).
    pub pressure_limit_pa: f64,
    /// Tissue deformation limit, m. Default 20 mm (seed, Section 1).
    pub deformation_limit_m: f64,
    /// Give the target to the policy as a third observation (`goal` preset).
    pub target_in_observation: bool,
    /// Closing by more than this terminates (Algorithm 4's third condition), m.
    /// 0 applies the seed literally; a sensed position may need a little slack.
    pub closing_tolerance_m: f64,
    /// How a learned policy's normalised action maps to a speed. Default
    /// `target_fraction`; the `paper` preset uses the seed's `range`.
    pub action_scaling: ActionScaling,
    /// The controller may move the blade back (release the tissue) at up to
    /// `v_max`; Algorithm 4's "closing again" then does not apply. Default
    /// false (the seed's tasks: a negative command is a stop).
    #[serde(default)]
    pub releases_allowed: bool,
    /// Sensing resolution of the displacement, m: a sensed position above
    /// `-position_resolution_m` is not "negative" (Algorithm 4's second
    /// condition). Default 0 (the kinematic model reads exactly); the arm
    /// environment sets its own (`ArmParams::position_resolution_m`).
    #[serde(default)]
    pub position_resolution_m: f64,
    /// The clinical task (preset `clinical`): exposure, working time,
    /// ischaemia, and the cost that scores them. None on the seed's tasks.
    #[serde(default)]
    pub clinical: Option<ClinicalSpec>,
    /// What the shield certifies (`[task.shield]`). Default: the blade's
    /// mean pressure.
    #[serde(default, skip_serializing_if = "ShieldSpec::is_default")]
    pub shield: ShieldSpec,
    /// The blade's tilt as a second control, and the fold's incline
    /// (`[task.tilt]`). None (default): the blade is held square and the
    /// action is its speed alone.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tilt: Option<TiltSpec>,
}

impl Default for Task {
    /// The `variational` task.
    fn default() -> Self {
        Self {
            target: Target::Fixed { x_d_m: 0.010 },
            overshoot_tolerance_m: 0.001,
            success_tolerance_m: 1e-4,
            ts_s: 0.02,
            horizon_steps: 200,
            v_max_m_s: 0.05,
            weights: CostWeights::default(),
            reward: RewardMode::Variational(VariationalReward::default()),
            pressure_limit_pa: 20.0 * PA_PER_MMHG,
            deformation_limit_m: 0.020,
            target_in_observation: false,
            closing_tolerance_m: 0.0,
            action_scaling: ActionScaling::TargetFraction,
            releases_allowed: false,
            position_resolution_m: 0.0,
            clinical: None,
            shield: ShieldSpec::default(),
            tilt: None,
        }
    }
}

impl Task {
    /// The task of a preset (all three share the Miller-Chinzei tissue, see
    /// [`crate::tissue::Tissue::default`]).
    pub fn preset(preset: Preset) -> Self {
        match preset {
            Preset::Variational => Self::default(),
            Preset::Goal | Preset::Robust => Self {
                target: Target::Uniform {
                    min_m: 0.005,
                    max_m: 0.015,
                },
                target_in_observation: true,
                ..Self::default()
            },
            Preset::Clinical | Preset::ClinicalRobust => {
                let spec = ClinicalSpec::default();
                Self {
                    target: Target::Fixed {
                        x_d_m: spec.exposure_m,
                    },
                    // Past 2 mm beyond the exposure is an error, not work.
                    overshoot_tolerance_m: 0.002,
                    ts_s: 1.0,
                    // 40 min: the working time and 25 min to spare.
                    horizon_steps: 2400,
                    // Retraction is slow: 2 mm/s at most (a modelling choice).
                    v_max_m_s: 0.002,
                    reward: RewardMode::Clinical,
                    action_scaling: ActionScaling::Position,
                    releases_allowed: true,
                    clinical: Some(spec),
                    ..Self::default()
                }
            }
            Preset::Surgery => Self::surgery(SurgerySpec::default()),
            Preset::Paper => {
                let reward = PaperReward::default();
                let u = reward.length_unit_m;
                Self {
                    // Algorithm 1: x_desired = 0.1, dx = 0.01, in seed units.
                    target: Target::Fixed { x_d_m: 0.1 * u },
                    overshoot_tolerance_m: 0.01 * u,
                    reward: RewardMode::Paper(reward),
                    action_scaling: ActionScaling::Range,
                    ..Self::default()
                }
            }
        }
    }

    /// The surgery benchmark's task for `surgery`: the clinical task with the
    /// procedure's length as its horizon and working time, the deepest
    /// exposure as its target and the ceiling as its pressure limit.
    pub fn surgery(surgery: SurgerySpec) -> Self {
        let base = Self::preset(Preset::Clinical);
        let spec = ClinicalSpec {
            // The procedure ends on the clock: the "working time" scales the
            // reward and the time feature.
            hold_s: surgery.duration_s,
            surgery: Some(surgery),
            ..ClinicalSpec::default()
        };
        Self {
            // The deepest exposure a phase may ask for; the overshoot limit
            // sits 2 mm past it.
            target: Target::Fixed {
                x_d_m: surgery.exposure_m[1],
            },
            horizon_steps: (surgery.duration_s / base.ts_s).ceil() as usize,
            pressure_limit_pa: surgery.ceiling_pa,
            clinical: Some(spec),
            ..base
        }
    }

    /// The working time the clinical rewards divide their cost by, s (the
    /// hold, or on the surgery benchmark the procedure); 1 on the other
    /// tasks.
    pub(crate) fn clinical_reward_scale_s(&self) -> f64 {
        self.clinical.map_or(1.0, |c| c.hold_s)
    }

    /// Number of observation features the environments give for this
    /// task ([`crate::env::Obs`]): 6 surgery (7 with the literature's
    /// flow monitor), 5 clinical, 3 with the target observed, else 2.
    pub fn obs_dim(&self) -> usize {
        let base = if let Some(s) = self.clinical.and_then(|c| c.surgery) {
            6 + usize::from(s.literature.is_some_and(|l| l.flow_sample_s > 0.0))
        } else if self.clinical.is_some() {
            5
        } else if self.target_in_observation {
            3
        } else {
            2
        };
        base + if self.tilt.is_some() { 2 } else { 0 }
    }

    /// The largest blade tilt, rad, with the tilt control
    /// ([`TiltSpec::max_rad`]); None without it.
    pub fn tilt_max_rad(&self) -> Option<f64> {
        self.tilt.map(|t| t.max_rad)
    }

    /// The fold surface's fixed incline, rad (0 unless set; see
    /// [`TiltSpec::surface_incline_range_rad`] for a drawn one).
    pub fn incline_rad(&self) -> f64 {
        self.tilt.map_or(0.0, |t| t.incline_rad())
    }

    /// The largest incline an episode can have, rad (in size).
    pub(crate) fn max_incline_rad(&self) -> f64 {
        self.tilt.map_or(0.0, |t| t.max_incline_rad())
    }

    /// The episode's incline, rad: the fixed one, or the draw of episode
    /// `seed` from [`TiltSpec::surface_incline_range_rad`].
    pub fn incline_for_seed(&self, seed: u64) -> f64 {
        self.tilt.map_or(0.0, |t| t.incline_for_seed(seed))
    }

    /// Actions a learner sets per step: 2 (the speed, then the tilt) with
    /// the tilt control, else 1.
    pub fn action_dim(&self) -> usize {
        1 + usize::from(self.tilt.is_some())
    }

    /// The blade tilt, rad, of a learner's normalised action `a` in `[0,
    /// 1]` ([`TiltSpec::tilt_of_action`]; 0 without the tilt control).
    pub fn tilt_of_action(&self, a: f64) -> f64 {
        self.tilt.map_or(0.0, |t| t.tilt_of_action(a))
    }

    /// The blade speed, m/s, of a learner's normalised action `a` at the
    /// measured displacement `x_m` ([`ActionScaling`]).
    #[inline]
    pub fn speed_of_action(&self, a: f64, x_m: f64, x_d_m: f64) -> f64 {
        if let (ActionScaling::Position, Some(c)) = (self.action_scaling, &self.clinical) {
            // Half the action range addresses the working window
            // [x_e - tol, x_e], the other half everything below it (the
            // releases): where to hold inside the window is a wide band of
            // actions, not a hair's breadth.
            let edge = (x_d_m - c.exposure_tolerance_m).max(0.0);
            let target = if a >= 0.5 {
                edge + (a - 0.5) * 2.0 * (x_d_m - edge)
            } else {
                2.0 * a * edge
            };
            return ((target - x_m) / self.ts_s).clamp(-self.v_max_m_s, self.v_max_m_s);
        }
        self.action_scaling
            .speed_m_s(a, x_m, x_d_m, self.ts_s, self.v_max_m_s)
    }

    /// The targets an episode can draw, m: `(min, max)`.
    pub fn target_range_m(&self) -> (f64, f64) {
        match self.target {
            Target::Fixed { x_d_m } => (x_d_m, x_d_m),
            Target::Uniform { min_m, max_m } => (min_m, max_m),
        }
    }

    /// Draw an episode's target, m.
    pub(crate) fn draw_target<R: Rng>(&self, rng: &mut R) -> f64 {
        match self.target {
            Target::Fixed { x_d_m } => x_d_m,
            Target::Uniform { min_m, max_m } => min_m + (max_m - min_m) * rng.random::<f64>(),
        }
    }

    /// The target of the episode seeded `seed`, m: the draw every
    /// environment's `reset(seed)` makes.
    pub(crate) fn target_for_seed(&self, seed: u64) -> f64 {
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(seed);
        self.draw_target(&mut rng)
    }

    /// Seed Algorithm 4 on the step from `x_prev` to `x` (both m).
    pub fn terminal(&self, x_d_m: f64, x_prev_m: f64, x_m: f64) -> Option<Termination> {
        if x_m > x_d_m + self.overshoot_tolerance_m {
            Some(Termination::Overshoot)
        } else if x_m < -self.position_resolution_m && !self.releases_allowed {
            Some(Termination::Negative)
        } else if !self.releases_allowed && x_m - x_prev_m < -self.closing_tolerance_m {
            Some(Termination::Closing)
        } else {
            None
        }
    }

    /// The step's contribution to `J`: `Ts (g(x') + 2 lambda_v v^2)`.
    #[inline]
    pub(crate) fn step_cost(
        &self,
        x_d_m: f64,
        x_next_m: f64,
        force_next_n: f64,
        v_m_s: f64,
    ) -> f64 {
        self.ts_s
            * (self.weights.g(x_d_m - x_next_m, force_next_n)
                + 2.0 * self.weights.lambda_v * v_m_s * v_m_s)
    }

    /// Whether an episode that ended at `x_end_m` succeeded.
    ///
    /// Under the seed's reward (`paper`) success is the seed's own: the
    /// episode ends in `[x_d, x_d + dx]` without termination.
    pub fn success(&self, x_d_m: f64, x_end_m: f64, terminated: bool) -> bool {
        !terminated
            && match self.reward {
                RewardMode::Paper(_) => {
                    x_end_m >= x_d_m - 1e-12 && x_end_m <= x_d_m + self.overshoot_tolerance_m
                }
                RewardMode::Variational(_) => (x_end_m - x_d_m).abs() <= self.success_tolerance_m,
                // The working time decides: see `EpisodeCore::clinical_outcome`.
                RewardMode::Clinical => false,
            }
    }
}
