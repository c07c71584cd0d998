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

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::tissue::{Tissue, PA_PER_MMHG};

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

/// Weights of the predecessor's cost functional (seed Table 1).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CostWeights {
    /// Force term weight `lambda_F`, N^-2. Default 1.
    pub lambda_f: f64,
    /// Position error weight `lambda_err`, m^-2. Default 1e-4.
    pub lambda_err: f64,
    /// Speed weight `lambda_v`, s^2 m^-2. Default 1e-3.
    pub lambda_v: f64,
}

impl Default for CostWeights {
    fn default() -> Self {
        Self {
            lambda_f: 1.0,
            lambda_err: 1e-4,
            lambda_v: 1e-3,
        }
    }
}

impl CostWeights {
    /// Running cost `g = lambda_F e^2 F^2 + lambda_err e^2`, with `e` in m and `F` in N.
    #[inline]
    pub fn g(&self, error_m: f64, force_n: f64) -> f64 {
        let e2 = error_m * error_m;
        self.lambda_f * e2 * force_n * force_n + self.lambda_err * e2
    }

    /// The Eq. 1 speed at error `e` and force `F`, m/s (0 past the target).
    #[inline]
    pub fn eq1_speed_m_s(&self, error_m: f64, force_n: f64) -> f64 {
        if error_m <= 0.0 {
            return 0.0;
        }
        (self.g(error_m, force_n) / (2.0 * self.lambda_v)).sqrt()
    }
}

/// The seed's reward, Eq. 6, with its Algorithm 1 constants.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaperReward {
    /// `lambda_1`: force and error weight. Seed: 0.9.
    pub l1: f64,
    /// `lambda_2`: speed weight. Seed: 0.2.
    pub l2: f64,
    /// `lambda_3`: error weight. Seed: 0.2.
    pub l3: f64,
    /// Reward added on termination. Seed: -15.
    pub penalty: f64,
    /// The length unit the seed's numbers are read in, m. Its Algorithm 1
    /// gives `x_desired = 0.1` and `dx = 0.01` beside a 20 mm deformation
    /// limit; we read them in decimetres (0.1 m), so the paper task opens
    /// the fold to 10 mm, like `variational`. Eq. 6 is evaluated in these
    /// units (`e` and `v` divided by it); `F` stays in N.
    pub length_unit_m: f64,
}

impl Default for PaperReward {
    fn default() -> Self {
        Self {
            l1: 0.9,
            l2: 0.2,
            l3: 0.2,
            penalty: -15.0,
            length_unit_m: 0.1,
        }
    }
}

impl PaperReward {
    /// Eq. 6 at post-step error `e` (m), force `F` (N), speed `v` (m/s).
    pub fn value(&self, error_m: f64, force_n: f64, speed_m_s: f64, terminated: bool) -> f64 {
        let e = error_m / self.length_unit_m;
        let v = speed_m_s / self.length_unit_m;
        let e2 = e * e;
        let r = -((self.l1 * e2 * force_n * force_n + self.l1 * self.l3 * e2) / (v + 1e-4)
            + self.l2 * v);
        if terminated {
            r + self.penalty
        } else {
            r
        }
    }
}

/// The variational reward: the predecessor's cost, with its end condition
/// `x(T) = x_d` made visible to a discounting learner by potential-based
/// shaping (Ng, Harada & Russell 1999).
///
/// Per step: `r = -(c_t - (1 + K) (V(x_t) - V(x_{t+1}))) / J*`, where `c_t`
/// is the step's cost, `V` the cost-to-go of the Eq. 1 law on the nominal
/// tissue ([`CostToGo`]), `J* = V(0)` and `K = end_weight`. The shaping is
/// `Phi(s') - Phi(s)` with `Phi = -(1 + K) V / J*`, so the undiscounted
/// return telescopes to `1 + K - J/J* - (1 + K) V(x_T)/J*`: the cost, and
/// `(1 + K)` times the optimal cost of the retraction still undone (the end
/// condition). Every policy that finishes earns the same bonus, so among
/// them the ranking is by `J` alone and Eq. 1 is the best; one that stands
/// still forfeits `K + 1`, step by step as it fails to progress rather than
/// at the (discounted) end. With `K = 0` (the default) the per-step reward
/// is `-Ts 2 lambda_v (v - v_eq1(x))^2 / J*` up to discretisation (because
/// `V` solves the Hamilton-Jacobi equation): minus Eq. 1's advantage, about
/// zero along Eq. 1 and negative elsewhere, and standing still loses
/// `g(x) Ts / J*` for every step it stands. Undiscounted, Eq. 1 is the
/// optimum; at the learner's `gamma` = 0.99 (and 0.98) it is still the best
/// of a family of perturbed policies (a test), while at `gamma` = 0.9 a
/// policy that stops short wins the discounted score, because the small
/// discretisation terms then outweigh the heavily discounted cost of the
/// unfinished retraction. `K > 0` pays extra for progress, which a
/// discounting learner takes early: it biases the discounted optimum to
/// speeds about `1 + (1 - gamma) K t_mean / Ts` times Eq. 1's (`t_mean` ~
/// 0.3 s). Measured with DDPG (tuned settings): `K` = 0.5 rushes the start
/// and plateaus at `J/J_eq1` 1.03, `K` = 0.05 at 1.024, `K` = 0 reaches
/// 1.002-1.010 over five seeds.
/// Termination adds `penalty`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VariationalReward {
    /// Reward added on termination, in units of `J*`. Default -2: an
    /// overshoot costs as much as two optimal retractions.
    pub penalty: f64,
    /// End-condition weight `K`: finishing earns `K J*` beyond its cost.
    /// Default 0.
    pub end_weight: f64,
}

impl Default for VariationalReward {
    fn default() -> Self {
        Self {
            penalty: -2.0,
            end_weight: 0.0,
        }
    }
}

/// Which reward the learner sees.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum RewardMode {
    /// Seed Eq. 6 with Algorithm 4's penalty.
    Paper(PaperReward),
    /// The variational cost, shaped (default).
    Variational(VariationalReward),
    /// The clinical cost ([`ClinicalSpec`]): minus each step's share of `J`,
    /// over the required working time.
    Clinical,
}

/// The clinical retraction: open the fold to a working exposure, hold it for
/// the surgeon's working time, release when it pays, and score lost time and
/// ischaemic harm. The episode ends when the working time is done.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClinicalSpec {
    /// Working exposure, m: the surgeon works while the blade is at least
    /// `exposure_m - exposure_tolerance_m` open. Default 10 mm.
    pub exposure_m: f64,
    /// How far under the exposure still counts as working, m. Default 0.5 mm.
    pub exposure_tolerance_m: f64,
    /// Working time the surgeon needs at the exposure, s. Default 900
    /// (15 min, the retraction time of Rosenorn & Diemer's experiments).
    pub hold_s: f64,
    /// Weight of the ischaemic harm, s of working time per unit of infarct
    /// probability. Default 3600: a certain infarct costs as much as an hour
    /// of lost working time (a modelling choice; sweep it with `--config`).
    pub harm_weight_s: f64,
    /// The model of what pressure over time does to the tissue.
    pub ischaemia: crate::ischaemia::IschaemiaParams,
}

impl ClinicalSpec {
    /// Whether the surgeon can work with the blade at `x_m`, m: at least
    /// `exposure_m - exposure_tolerance_m` open.
    #[inline]
    pub fn working(&self, x_m: f64) -> bool {
        x_m >= self.exposure_m - self.exposure_tolerance_m
    }
}

impl Default for ClinicalSpec {
    fn default() -> Self {
        Self {
            exposure_m: 0.010,
            exposure_tolerance_m: 5e-4,
            hold_s: 900.0,
            harm_weight_s: 3600.0,
            ischaemia: crate::ischaemia::IschaemiaParams::default(),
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
}

/// How a learner's normalised action `a` in `[0, 1]` becomes a blade speed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionScaling {
    /// `v = a v_max` (the seed's, MATLAB's action bounds).
    Range,
    /// `v = a min(v_max, (x_d - x)+ / Ts)`: a fraction of the admissible
    /// speed, the one that does not carry the blade past the target within
    /// one control period (the sampled-data guard Eq. 1 also applies, see
    /// [`crate::control::Eq1`]). Every policy of this form stops at `x_d`
    /// by construction, so a learner spends its capacity on the speed
    /// profile rather than on learning to output an exact zero at a
    /// target-dependent place; Eq. 1 itself is of this form.
    TargetFraction,
    /// `v = (2 a - 1) v_max`: advance or release at up to `v_max`.
    Signed,
    /// The action is a blade position, a fraction of the target:
    /// `v = clamp((a x_d - x) / Ts, -v_max, v_max)`. A constant action holds
    /// a position, a lower one releases; the shield rides the limit while
    /// opening. On a clinical task ([`Task::speed_of_action`]) the upper half
    /// of the action range spans the working window `[x_e - tol, x_e]` and
    /// the lower half the positions below it. The clinical presets' choice:
    /// holding a velocity of exactly zero for 15 min is what a learner finds
    /// hardest.
    Position,
}

impl ActionScaling {
    /// The blade speed, m/s, of normalised action `a` at the measured
    /// displacement `x_m` with target `x_d_m`.
    #[inline]
    pub fn speed_m_s(self, a: f64, x_m: f64, x_d_m: f64, ts_s: f64, v_max_m_s: f64) -> f64 {
        match self {
            ActionScaling::Range => a * v_max_m_s,
            ActionScaling::TargetFraction => a * v_max_m_s.min((x_d_m - x_m).max(0.0) / ts_s),
            ActionScaling::Signed => (2.0 * a - 1.0) * v_max_m_s,
            ActionScaling::Position => ((a * x_d_m - x_m) / ts_s).clamp(-v_max_m_s, v_max_m_s),
        }
    }
}

/// The named tasks other code relies on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Preset {
    /// The seed's setup: Eq. 6, Algorithm 1 constants.
    Paper,
    /// The predecessor's cost, `x_d` = 10 mm (default).
    Variational,
    /// As `variational`, `x_d` drawn from [5, 15] mm, given to the policy.
    Goal,
    /// As `goal`, on a randomised tissue and noisy sensors every episode.
    Robust,
    /// The clinical task: compressed, minutes-relaxing tissue, a 15-min
    /// hold, releases, ischaemia ([`ClinicalSpec`]).
    Clinical,
    /// As `clinical`, with stiffness, relaxation times, mean arterial
    /// pressure and sensor noise drawn per episode.
    #[serde(rename = "clinical-robust", alias = "clinical_robust")]
    ClinicalRobust,
}

impl std::str::FromStr for Preset {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "paper" => Ok(Preset::Paper),
            "variational" => Ok(Preset::Variational),
            "goal" => Ok(Preset::Goal),
            "robust" => Ok(Preset::Robust),
            "clinical" => Ok(Preset::Clinical),
            "clinical-robust" | "clinical_robust" => Ok(Preset::ClinicalRobust),
            _ => Err(Error::UnknownPreset { name: s.into() }),
        }
    }
}

impl Preset {
    /// The preset's name as on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Preset::Paper => "paper",
            Preset::Variational => "variational",
            Preset::Goal => "goal",
            Preset::Robust => "robust",
            Preset::Clinical => "clinical",
            Preset::ClinicalRobust => "clinical-robust",
        }
    }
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

    /// Check every field; the core trusts a validated task.
    pub fn validate(&self) -> Result<()> {
        let positive = |field: &str, v: f64| -> Result<()> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(Error::Invalid {
                    field: field.into(),
                    value: v.to_string(),
                    reason: "must be a positive finite number".into(),
                })
            }
        };
        positive("task.ts_s", self.ts_s)?;
        positive("task.v_max_m_s", self.v_max_m_s)?;
        positive("task.overshoot_tolerance_m", self.overshoot_tolerance_m)?;
        positive("task.success_tolerance_m", self.success_tolerance_m)?;
        positive("task.pressure_limit_pa", self.pressure_limit_pa)?;
        positive("task.deformation_limit_m", self.deformation_limit_m)?;
        positive("task.weights.lambda_v", self.weights.lambda_v)?;
        for (field, v) in [
            ("task.weights.lambda_f", self.weights.lambda_f),
            ("task.weights.lambda_err", self.weights.lambda_err),
            ("task.closing_tolerance_m", self.closing_tolerance_m),
            ("task.position_resolution_m", self.position_resolution_m),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::Invalid {
                    field: field.into(),
                    value: v.to_string(),
                    reason: "must be a non-negative finite number".into(),
                });
            }
        }
        if self.horizon_steps == 0 || self.horizon_steps > MAX_HORIZON_STEPS {
            return Err(Error::Invalid {
                field: "task.horizon_steps".into(),
                value: self.horizon_steps.to_string(),
                reason: format!(
                    "must be from 1 to {MAX_HORIZON_STEPS} (an episode's steps are recorded)"
                ),
            });
        }
        let (lo, hi, field) = match self.target {
            Target::Fixed { x_d_m } => (x_d_m, x_d_m, "task.target.fixed.x_d_m"),
            Target::Uniform { min_m, max_m } => (min_m, max_m, "task.target.uniform"),
        };
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi) {
            return Err(Error::Invalid {
                field: field.into(),
                value: format!("{lo}..{hi}"),
                reason: "target must be positive (and min <= max)".into(),
            });
        }
        if hi + self.overshoot_tolerance_m > self.deformation_limit_m {
            return Err(Error::Invalid {
                field: field.into(),
                value: format!("{hi} m"),
                reason: format!(
                    "x_d + dx = {} m is beyond the deformation limit {} m",
                    hi + self.overshoot_tolerance_m,
                    self.deformation_limit_m
                ),
            });
        }
        if let Some(c) = &self.clinical {
            positive("task.clinical.exposure_m", c.exposure_m)?;
            positive("task.clinical.exposure_tolerance_m", c.exposure_tolerance_m)?;
            positive("task.clinical.hold_s", c.hold_s)?;
            if !(c.harm_weight_s.is_finite() && c.harm_weight_s >= 0.0) {
                return Err(Error::Invalid {
                    field: "task.clinical.harm_weight_s".into(),
                    value: c.harm_weight_s.to_string(),
                    reason: "must be a non-negative finite number".into(),
                });
            }
            c.ischaemia.validate().map_err(|e| match e {
                Error::Invalid {
                    field,
                    value,
                    reason,
                } => Error::Invalid {
                    field: format!("task.clinical.{field}"),
                    value,
                    reason,
                },
                e => e,
            })?;
        }
        if matches!(self.reward, RewardMode::Clinical) != self.clinical.is_some() {
            return Err(Error::Invalid {
                field: "task.reward".into(),
                value: format!("{:?}", self.reward),
                reason: "the clinical reward and a [task.clinical] table go together".into(),
            });
        }
        match self.reward {
            RewardMode::Clinical => {}
            RewardMode::Paper(p) => positive("task.reward.paper.length_unit_m", p.length_unit_m)?,
            RewardMode::Variational(v) => {
                if !(v.end_weight.is_finite() && v.end_weight >= 0.0) {
                    return Err(Error::Invalid {
                        field: "task.reward.variational.end_weight".into(),
                        value: v.end_weight.to_string(),
                        reason: "must be a non-negative finite number".into(),
                    });
                }
                if !v.penalty.is_finite() {
                    return Err(Error::Invalid {
                        field: "task.reward.variational.penalty".into(),
                        value: v.penalty.to_string(),
                        reason: "must be finite".into(),
                    });
                }
            }
        }
        Ok(())
    }

    /// The targets an episode can draw, m: `(min, max)`.
    pub fn target_range_m(&self) -> (f64, f64) {
        match self.target {
            Target::Fixed { x_d_m } => (x_d_m, x_d_m),
            Target::Uniform { min_m, max_m } => (min_m, max_m),
        }
    }

    /// Draw an episode's target, m.
    pub fn draw_target<R: Rng>(&self, rng: &mut R) -> f64 {
        match self.target {
            Target::Fixed { x_d_m } => x_d_m,
            Target::Uniform { min_m, max_m } => min_m + (max_m - min_m) * rng.random::<f64>(),
        }
    }

    /// The target of the episode seeded `seed`, m: the draw every
    /// environment's `reset(seed)` makes.
    pub fn target_for_seed(&self, seed: u64) -> f64 {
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
    pub fn step_cost(&self, x_d_m: f64, x_next_m: f64, force_next_n: f64, v_m_s: f64) -> f64 {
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

/// The cost-to-go of the Eq. 1 law on a tissue, for any target:
/// `V(x; x_d) = 2 sqrt(2 lambda_v) |integral_x^x_d sqrt(g(s)) ds|`,
/// with `sqrt(g) = |x_d - s| q(s)`, `q = sqrt(lambda_F F^2 + lambda_err)`.
/// Along Eq. 1, `g = 2 lambda_v v^2`, so `J = integral 2 g / v dx`, which is
/// this integral. Tabulated once per tissue as running integrals of `q` and
/// `s q`, so each query is O(1) whatever the target.
#[derive(Clone, Debug)]
pub struct CostToGo {
    step_m: f64,
    /// Running integral of `q`.
    q0: Vec<f64>,
    /// Running integral of `s q`.
    q1: Vec<f64>,
    scale: f64,
}

impl CostToGo {
    /// Tabulate for `tissue` (elastic response) and `weights` up to `x_max_m`.
    pub fn new(tissue: &Tissue, weights: &CostWeights, x_max_m: f64) -> Self {
        const N: usize = 4096;
        let step_m = x_max_m / N as f64;
        let q = |s: f64| {
            let f = tissue.elastic_force_n(s);
            (weights.lambda_f * f * f + weights.lambda_err).sqrt()
        };
        let mut q0 = vec![0.0; N + 1];
        let mut q1 = vec![0.0; N + 1];
        for i in 0..N {
            // Simpson on each cell.
            let (a, b) = (i as f64 * step_m, (i + 1) as f64 * step_m);
            let m = 0.5 * (a + b);
            let (qa, qm, qb) = (q(a), q(m), q(b));
            q0[i + 1] = q0[i] + step_m / 6.0 * (qa + 4.0 * qm + qb);
            q1[i + 1] = q1[i] + step_m / 6.0 * (a * qa + 4.0 * m * qm + b * qb);
        }
        Self {
            step_m,
            q0,
            q1,
            scale: 2.0 * (2.0 * weights.lambda_v).sqrt(),
        }
    }

    #[inline]
    fn lookup(table: &[f64], step_m: f64, x_m: f64) -> f64 {
        let u = (x_m / step_m).clamp(0.0, (table.len() - 1) as f64);
        let i = (u as usize).min(table.len() - 2);
        let w = u - i as f64;
        table[i] + w * (table[i + 1] - table[i])
    }

    /// `V(x; x_d)`, the Eq. 1 cost from `x` to `x_d` (J units, the same as `J`).
    /// Past the target it is the cost of the same path mirrored, so it grows
    /// with overshoot.
    #[inline]
    pub fn value(&self, x_m: f64, x_d_m: f64) -> f64 {
        let x = x_m.max(0.0);
        let dq0 =
            Self::lookup(&self.q0, self.step_m, x_d_m) - Self::lookup(&self.q0, self.step_m, x);
        let dq1 =
            Self::lookup(&self.q1, self.step_m, x_d_m) - Self::lookup(&self.q1, self.step_m, x);
        self.scale * (x_d_m * dq0 - dq1).abs()
    }

    /// `J* = V(0; x_d)`: the continuous-time optimum of the task.
    pub fn optimum(&self, x_d_m: f64) -> f64 {
        self.value(0.0, x_d_m)
    }
}
