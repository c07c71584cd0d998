//! Training settings: the seed's Table 3 plus what a modern loop needs,
//! the presets' tuned values and their validation.

use serde::{Deserialize, Serialize};

use crate::agent::{
    ActorArch, ActorOutput, AdamConfig, CriticArch, DdpgConfig, NoiseConfig, NoiseKind,
};
use crate::task::Preset;

/// Training settings (the seed's Table 3 plus what a modern loop needs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Table 3 "Maximum Episodes". Default 5000.
    pub max_episodes: usize,
    /// Table 3 "Maximum Steps Per Episode" (the task's horizon also ends an
    /// episode). Default 200.
    pub max_steps_per_episode: usize,
    /// Table 3 "Score Averaging Window Length", episodes. Default 250.
    pub score_window: usize,
    /// Table 3 stop criterion: stop when the windowed average episode reward
    /// is at least this. Default `None` (the seed's: -1e-3).
    pub stop_average_reward: Option<f64>,
    /// Table 3 save criterion: keep the agent of an episode whose reward is at
    /// least this (the best such). Default `None` (the seed's: -0.3605).
    pub save_episode_reward: Option<f64>,
    /// Uniformly random actions for this many first environment steps. Default 1000.
    pub warmup_steps: usize,
    /// During the warm-up, act with the (resumed) agent plus noise instead of
    /// uniformly random actions: fills the replay with the agent's own
    /// experience before any update (fine-tuning in a new environment).
    /// Default false.
    pub warmup_with_policy: bool,
    /// Gradient steps per environment step (once the buffer holds a batch). Default 1.
    pub updates_per_step: usize,
    /// Replay capacity, transitions. Default 100 000.
    pub replay_capacity: usize,
    /// Greedy evaluation on the true `J` every this many episodes (0: never). Default 10.
    pub eval_every_episodes: usize,
    /// Evaluation targets, m; empty evaluates one episode of the task's own
    /// target draw (seed 0). Default empty.
    pub eval_targets_m: Vec<f64>,
    /// Episode seeds per evaluation target (tissue draws when randomised).
    /// Default 1.
    pub eval_seeds: u64,
    /// Stop once an evaluation succeeds everywhere with mean `J/J_eq1` at most
    /// this. Default `None`.
    pub stop_eval_j_ratio: Option<f64>,
    /// Stop once this many evaluations in a row bring no new best (the kept
    /// agent is the best so far either way). Default `None`.
    pub stop_after_stale_evals: Option<usize>,
    /// Stop after this many environment steps. Default `None`.
    pub max_env_steps: Option<u64>,
    /// Hand the agent to the observer's checkpoint hook every this many
    /// episodes (0: never). Default 25.
    pub checkpoint_every_episodes: usize,
    /// Exploration noise, in action ranges.
    pub noise: NoiseConfig,
    /// The agent.
    pub agent: DdpgConfig,
    /// Score the agent as initialised before training, as a resumed one
    /// is: the kept agent is then never worse on the evaluation episodes
    /// than the start (an actor started at a controller: residual
    /// learning). Default false.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub eval_initial: bool,
    /// Judge evaluations by their mean `J` over the mean Eq. 1 `J` (a ratio
    /// of means, the same order as the mean `J`) instead of the mean of
    /// per-episode ratios, which the episodes with the smallest Eq. 1 `J`
    /// dominate (on the surgery benchmark, patients whose Eq. 1 `J` is a
    /// few seconds). Default false.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub eval_ratio_of_means: bool,
    /// Returns over this many steps in the critic's target (`n`-step
    /// returns: `r_t + ... + gamma^(n-1) r_(t+n-1) + gamma^n Q'(s_(t+n))`),
    /// cut at the episode's end. 1 (default) is the one-step target.
    /// At most [`crate::train::MAX_N_STEP`].
    #[serde(skip_serializing_if = "is_one")]
    pub n_step: usize,
    /// Factor on every reward the learner stores (the logged episode reward
    /// and the evaluations' `J` are unscaled). The clinical rewards are
    /// costs over the task's working time, 1 s lost = -1/3600 on the
    /// surgery benchmark; a larger factor lifts the critic's targets off its
    /// initial noise. 1 (default) keeps them.
    #[serde(skip_serializing_if = "crate::agent::is_unit")]
    pub reward_scale: f64,
    /// Surgery: a penalty on time with the perfusion pressure under the human
    /// criterion's threshold, added to the training reward only (the
    /// episode's `J`, the evaluations and the kept agent are unchanged).
    /// Off by default.
    #[serde(skip_serializing_if = "PerfusionPenalty::is_off")]
    pub perfusion_penalty: PerfusionPenalty,
    /// Draw each training episode's seed (its patient) uniformly from
    /// `0..N`, a suite's training patients (`surgery-v2`: 400), instead of
    /// from every 64-bit seed. At most the held-out patients' first seed
    /// (1000000), so that no training episode is a held-out patient.
    /// Default `None`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub episode_seeds: Option<u64>,
}

/// A fixed Lagrange multiplier on the surgery criterion's precursor: every
/// second that the true perfusion pressure has stayed under the threshold for
/// longer than `grace_s` costs the learner `weight_s_per_s` seconds of
/// working time in its reward. The criterion's infarct comes after the
/// patient's hidden 6-8 min of such a stretch, once, as a one-off cost; this
/// spreads its warning over the stretch, where the actions that cause it are.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PerfusionPenalty {
    /// Seconds of working time per second of perfusion past the grace,
    /// at least 0. Default 0 (off).
    pub weight_s_per_s: f64,
    /// Length of a stretch under the threshold that costs nothing, s, at
    /// least 0. Default 0.
    pub grace_s: f64,
}

impl Default for PerfusionPenalty {
    fn default() -> Self {
        Self {
            weight_s_per_s: 0.0,
            grace_s: 0.0,
        }
    }
}

impl PerfusionPenalty {
    /// Whether the penalty is off (weight 0).
    pub(crate) fn is_off(&self) -> bool {
        self.weight_s_per_s == 0.0
    }

    /// The penalty of a step of `ts_s` (s) that ended with a stretch of
    /// `low_perfusion_s` (s) under the threshold, in seconds of working time.
    pub fn cost_s(&self, low_perfusion_s: f64, ts_s: f64) -> f64 {
        if self.is_off() || low_perfusion_s <= self.grace_s {
            0.0
        } else {
            self.weight_s_per_s * ts_s.min(low_perfusion_s - self.grace_s)
        }
    }
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            max_episodes: 5000,
            max_steps_per_episode: 200,
            score_window: 250,
            stop_average_reward: None,
            save_episode_reward: None,
            warmup_steps: 1000,
            warmup_with_policy: false,
            updates_per_step: 1,
            replay_capacity: 100_000,
            eval_every_episodes: 10,
            eval_targets_m: Vec::new(),
            eval_seeds: 1,
            stop_eval_j_ratio: None,
            max_env_steps: None,
            stop_after_stale_evals: None,
            checkpoint_every_episodes: 25,
            noise: NoiseConfig::default(),
            agent: DdpgConfig::default(),
            eval_initial: false,
            eval_ratio_of_means: false,
            n_step: 1,
            reward_scale: 1.0,
            perfusion_penalty: PerfusionPenalty::default(),
            episode_seeds: None,
        }
    }
}

impl TrainConfig {
    /// The tuned settings of a preset. `paper` is the seed's setup (Table 3
    /// criteria, its networks, MATLAB's OU noise and discount); `variational`,
    /// `goal` and `robust` use the settings measured to reach the Eq. 1 cost
    /// fastest (see the crate README).
    pub fn preset(preset: Preset) -> Self {
        match preset {
            Preset::Paper => Self {
                stop_average_reward: Some(-1e-3),
                save_episode_reward: Some(-0.3605),
                warmup_steps: 0,
                replay_capacity: 10_000,
                eval_every_episodes: 10,
                noise: NoiseConfig {
                    kind: NoiseKind::OrnsteinUhlenbeck,
                    sigma: 0.3,
                    theta: 0.15,
                    ..NoiseConfig::default()
                },
                agent: DdpgConfig {
                    actor_adam: AdamConfig {
                        lr: 1e-3,
                        ..AdamConfig::default()
                    },
                    critic_adam: AdamConfig {
                        lr: 1e-3,
                        ..AdamConfig::default()
                    },
                    gamma: 0.99,
                    tau: 1e-3,
                    ..DdpgConfig::default()
                },
                ..Self::default()
            },
            // Trained on past Eq. 1 (the sampled-data optimum lies 0.2%
            // below it): stopped at the first greedy evaluation at or
            // below 0.999 x J_eq1, not at the 1.01 that `goal` keeps.
            Preset::Variational => Self {
                stop_eval_j_ratio: Some(0.999),
                ..Self::tuned()
            },
            Preset::Goal => Self {
                eval_targets_m: vec![0.005, 0.0075, 0.010, 0.0125, 0.015],
                ..Self::tuned()
            },
            // 40-minute episodes of 1 s steps: fewer, longer episodes; the
            // kept agent is the best greedy evaluation on the clinical `J`.
            Preset::Clinical => Self::clinical(),
            // Each evaluation over four patients.
            Preset::ClinicalRobust => Self {
                eval_seeds: 4,
                ..Self::clinical()
            },
            // 60-minute procedures of 1 s steps (whole: the clinical
            // settings' 2400 steps would cut every training procedure at
            // 40 min), each evaluation over four patients.
            // EvaluatedEpisode at the task's own target (the deepest exposure a
            // phase may ask for): the clinical 10 mm would put the overshoot
            // limit at 12 mm on the deep variant, whose phases ask for 14.
            Preset::Surgery => Self {
                eval_seeds: 4,
                eval_targets_m: Vec::new(),
                max_steps_per_episode: 3600,
                ..Self::clinical()
            },
            // Every evaluation over four tissue draws per depth, and more
            // patience: the kept agent must do well on tissues, not one.
            Preset::Robust => Self {
                max_episodes: 2000,
                eval_every_episodes: 10,
                eval_targets_m: vec![0.005, 0.010, 0.015],
                eval_seeds: 4,
                stop_after_stale_evals: Some(60),
                ..Self::tuned()
            },
        }
    }

    /// Check every setting; errors name the `[train]` key and its value.
    pub fn validate(&self) -> crate::Result<()> {
        let bad = |field: &str, value: String, reason: &str| {
            Err(crate::Error::Invalid {
                field: format!("train.{field}"),
                value,
                reason: reason.into(),
            })
        };
        let a = &self.agent;
        for (field, v) in [
            ("max_episodes", self.max_episodes),
            ("max_steps_per_episode", self.max_steps_per_episode),
            ("score_window", self.score_window),
            ("updates_per_step", self.updates_per_step),
            ("replay_capacity", self.replay_capacity),
            ("agent.batch_size", a.batch_size),
            ("agent.policy_delay", a.policy_delay),
            ("agent.critic.hidden", a.critic.hidden),
            ("agent.history.stride", a.history.stride),
        ] {
            if v == 0 {
                return bad(field, "0".into(), "must be at least 1");
            }
        }
        // Upper bounds: what a run on one machine can hold in memory (the
        // replay buffer, the networks, the score window are allocated up
        // front), far above any useful value.
        for (field, v, max) in [
            ("max_episodes", self.max_episodes, 10_000_000),
            (
                "max_steps_per_episode",
                self.max_steps_per_episode,
                10_000_000,
            ),
            ("score_window", self.score_window, 1_000_000),
            ("updates_per_step", self.updates_per_step, 1_000),
            ("replay_capacity", self.replay_capacity, 10_000_000),
            ("agent.batch_size", a.batch_size, 100_000),
            ("agent.policy_delay", a.policy_delay, 1_000),
            ("agent.critic.hidden", a.critic.hidden, MAX_HIDDEN_UNITS),
            (
                "agent.history.steps",
                a.history.steps,
                crate::agent::MAX_HISTORY_STEPS,
            ),
            (
                "agent.history.stride",
                a.history.stride,
                crate::agent::MAX_HISTORY_STRIDE,
            ),
        ] {
            if v > max {
                return bad(field, v.to_string(), &format!("must be at most {max}"));
            }
        }
        if a.actor.hidden.iter().any(|&h| h > MAX_HIDDEN_UNITS) {
            return bad(
                "agent.actor.hidden",
                format!("{:?}", a.actor.hidden),
                &format!("every layer at most {MAX_HIDDEN_UNITS} units"),
            );
        }
        if self.eval_seeds == 0 {
            return bad("eval_seeds", "0".into(), "must be at least 1");
        }
        if let Some(n) = self.episode_seeds {
            let first = crate::bench::HELD_OUT_FIRST_SEED;
            if !(1..=first).contains(&n) {
                return bad(
                    "episode_seeds",
                    n.to_string(),
                    &format!(
                        "must be from 1 to {first} (the held-out patients' first seed: no \
                         training episode may be a held-out patient)"
                    ),
                );
            }
        }
        if a.batch_size > self.replay_capacity {
            return bad(
                "agent.batch_size",
                a.batch_size.to_string(),
                &format!(
                    "exceeds replay_capacity = {}: no batch could ever be drawn",
                    self.replay_capacity
                ),
            );
        }
        if a.actor.hidden.contains(&0) {
            return bad(
                "agent.actor.hidden",
                format!("{:?}", a.actor.hidden),
                "every layer needs at least one unit",
            );
        }
        if !(a.gamma.is_finite() && a.gamma > 0.0 && a.gamma <= 1.0) {
            return bad("agent.gamma", a.gamma.to_string(), "must be in (0, 1]");
        }
        if !(a.tau.is_finite() && a.tau > 0.0 && a.tau <= 1.0) {
            return bad("agent.tau", a.tau.to_string(), "must be in (0, 1]");
        }
        if !(0.0..=1.0).contains(&a.init_output_scale) {
            return bad(
                "agent.init_output_scale",
                a.init_output_scale.to_string(),
                "must be in [0, 1]",
            );
        }
        for (field, v) in [
            ("agent.target_noise", a.target_noise),
            ("agent.target_noise_clip", a.target_noise_clip),
            ("noise.sigma", self.noise.sigma),
            ("noise.theta", self.noise.theta),
            (
                "noise.sigma_decay_per_step",
                self.noise.sigma_decay_per_step,
            ),
            ("noise.sigma_min", self.noise.sigma_min),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(field, v.to_string(), "must be a non-negative finite number");
            }
        }
        if !self.noise.mean.is_finite() {
            return bad("noise.mean", self.noise.mean.to_string(), "must be finite");
        }
        for (name, adam) in [
            ("agent.actor_adam", &a.actor_adam),
            ("agent.critic_adam", &a.critic_adam),
        ] {
            if !(adam.lr.is_finite() && adam.lr > 0.0) {
                return bad(
                    &format!("{name}.lr"),
                    adam.lr.to_string(),
                    "must be a positive finite number",
                );
            }
            for (k, v) in [("beta1", adam.beta1), ("beta2", adam.beta2)] {
                if !(v.is_finite() && (0.0..1.0).contains(&v)) {
                    return bad(&format!("{name}.{k}"), v.to_string(), "must be in [0, 1)");
                }
            }
            if !(adam.eps.is_finite() && adam.eps > 0.0) {
                return bad(
                    &format!("{name}.eps"),
                    adam.eps.to_string(),
                    "must be a positive finite number",
                );
            }
            if !(adam.l2.is_finite() && adam.l2 >= 0.0) {
                return bad(
                    &format!("{name}.l2"),
                    adam.l2.to_string(),
                    "must be a non-negative finite number",
                );
            }
            if let Some(c) = adam.grad_clip_norm {
                if !(c.is_finite() && c > 0.0) {
                    return bad(
                        &format!("{name}.grad_clip_norm"),
                        c.to_string(),
                        "must be a positive finite number",
                    );
                }
            }
        }
        for (field, v) in [
            ("stop_average_reward", self.stop_average_reward),
            ("save_episode_reward", self.save_episode_reward),
            ("stop_eval_j_ratio", self.stop_eval_j_ratio),
        ] {
            if let Some(v) = v.filter(|v| !v.is_finite()) {
                return bad(field, v.to_string(), "must be finite");
            }
        }
        if !(1..=MAX_N_STEP).contains(&self.n_step) {
            return bad(
                "n_step",
                self.n_step.to_string(),
                &format!("must be 1 to {MAX_N_STEP} steps"),
            );
        }
        if !(self.reward_scale.is_finite() && self.reward_scale > 0.0) {
            return bad(
                "reward_scale",
                self.reward_scale.to_string(),
                "must be a positive finite number",
            );
        }
        for (k, v) in [
            ("weight_s_per_s", self.perfusion_penalty.weight_s_per_s),
            ("grace_s", self.perfusion_penalty.grace_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(
                    &format!("perfusion_penalty.{k}"),
                    v.to_string(),
                    "must be a non-negative finite number",
                );
            }
        }
        if self
            .eval_targets_m
            .iter()
            .any(|x| !(x.is_finite() && *x > 0.0))
        {
            return bad(
                "eval_targets_m",
                format!("{:?}", self.eval_targets_m),
                "every target must be a positive length in m",
            );
        }
        Ok(())
    }

    fn clinical() -> Self {
        let tuned = Self::tuned();
        Self {
            agent: DdpgConfig {
                init_active_at_reset: true,
                ..tuned.agent.clone()
            },
            max_steps_per_episode: 2400,
            max_episodes: 300,
            warmup_steps: 5000,
            eval_every_episodes: 5,
            eval_targets_m: vec![0.010],
            stop_eval_j_ratio: None,
            stop_after_stale_evals: Some(20),
            ..tuned
        }
    }

    fn tuned() -> Self {
        Self {
            max_episodes: 1000,
            warmup_steps: 1000,
            eval_every_episodes: 5,
            stop_eval_j_ratio: Some(1.01),
            stop_after_stale_evals: Some(40),
            noise: NoiseConfig {
                kind: NoiseKind::Gaussian,
                sigma: 0.1,
                ..NoiseConfig::default()
            },
            agent: DdpgConfig {
                actor: ActorArch {
                    hidden: vec![32, 32],
                    output: ActorOutput::TanhScaled,
                },
                actor_adam: AdamConfig {
                    lr: 3e-4,
                    ..AdamConfig::default()
                },
                critic: CriticArch { hidden: 32 },
                gamma: 0.99,
                tau: 0.01,
                ..DdpgConfig::default()
            },
            ..Self::default()
        }
    }
}

fn is_one(n: &usize) -> bool {
    *n == 1
}

/// Longest `n`-step return a `[train]` table may ask for.
pub const MAX_N_STEP: usize = 3600;

/// Widest hidden layer a `[train]` table may ask for.
pub const MAX_HIDDEN_UNITS: usize = 4096;
