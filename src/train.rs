//! The training loop: collect, store, sample, critic update, actor update,
//! soft target update, log; with the seed's Table 3 options (episodes, steps,
//! averaging window, stop and save criteria) and periodic greedy evaluation
//! on the true cost `J`, keeping the best agent. Everything random is drawn
//! from one seed. Logging and checkpoints stay outside: the loop reports to
//! an [`Observer`].

use std::collections::VecDeque;
use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::agent::{
    ActorArch, ActorOutput, AdamConfig, Batch, CriticArch, Ddpg, DdpgConfig, Noise, NoiseConfig,
    NoiseKind, Policy, ReplayBuffer,
};
use crate::control::{rollout, Eq1};
use crate::env::{Env, FixedTarget};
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
            Preset::Variational => Self::tuned(),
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

/// One finished training episode, as the observer sees it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EpisodeLog {
    /// Episode index, from 0.
    pub episode: usize,
    /// Environment steps so far.
    pub env_steps: u64,
    /// This episode's (exploring) undiscounted reward.
    pub reward: f64,
    /// Mean reward over the last `score_window` episodes.
    pub average_reward: f64,
    /// Steps in this episode.
    pub steps: usize,
    /// Mean critic loss over this episode's gradient steps, if any.
    pub critic_loss: Option<f64>,
    /// Mean actor loss `-mean Q(s, pi(s))` over this episode's actor steps, if any.
    pub actor_loss: Option<f64>,
    /// Mean critic value of the actor's own actions over the same batches
    /// (`-actor_loss`), if any.
    pub mean_q: Option<f64>,
    /// Gradient steps so far.
    pub gradient_steps: u64,
    /// Wall time since training started, s.
    pub wall_s: f64,
}

/// One greedy evaluation on the true cost.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EvalLog {
    /// Episode after which it ran.
    pub episode: usize,
    /// Environment steps so far.
    pub env_steps: u64,
    /// Mean `J` over the evaluation targets.
    #[serde(rename = "J")]
    pub j: f64,
    /// Mean `J` of the Eq. 1 law on the same episodes.
    #[serde(rename = "J_eq1")]
    pub j_eq1: f64,
    /// Mean of the per-episode ratios `J / J_eq1`.
    #[serde(rename = "J_ratio")]
    pub j_ratio: f64,
    /// Every evaluation episode succeeded.
    pub success: bool,
    /// Final displacement of the first evaluation episode, m.
    pub x_end: f64,
    /// Wall time since training started, s.
    pub wall_s: f64,
    /// This evaluation is the best so far (kept).
    pub best: bool,
}

/// Hooks the loop calls; the default methods do nothing.
pub trait Observer {
    /// After every episode.
    fn on_episode(&mut self, _log: &EpisodeLog) {}
    /// After every evaluation.
    fn on_eval(&mut self, _log: &EvalLog) {}
    /// A new best agent by evaluation (the one `Outcome::kept` returns).
    fn on_best(&mut self, _agent: &Ddpg, _log: &EvalLog) {}
    /// Every `checkpoint_every_episodes` episodes (unless training stops
    /// there): the whole loop state, which [`train_resumed`] continues
    /// exactly.
    fn on_checkpoint(&mut self, _state: &TrainState) {}
}

impl<T: Observer + ?Sized> Observer for &mut T {
    fn on_episode(&mut self, log: &EpisodeLog) {
        (**self).on_episode(log);
    }
    fn on_eval(&mut self, log: &EvalLog) {
        (**self).on_eval(log);
    }
    fn on_best(&mut self, agent: &Ddpg, log: &EvalLog) {
        (**self).on_best(agent, log);
    }
    fn on_checkpoint(&mut self, state: &TrainState) {
        (**self).on_checkpoint(state);
    }
}

/// Collects the training curve (`training/*` in a recording, the training
/// figure): one point per episode, the evaluation's `J/J_eq1` on the
/// episode after which it ran; `offset` shifts the episode numbers (a
/// second training phase continues the first's).
#[derive(Clone, Debug, Default)]
pub struct TrainingCurve {
    /// Added to every episode index.
    pub offset: u64,
    /// The points so far.
    pub points: Vec<crate::record::TrainingPoint>,
}

impl Observer for TrainingCurve {
    fn on_episode(&mut self, log: &EpisodeLog) {
        self.points.push(crate::record::TrainingPoint {
            episode: self.offset + log.episode as u64,
            episode_reward: log.reward,
            average_reward: log.average_reward,
            eval_j_ratio: None,
            critic_loss: log.critic_loss,
        });
    }
    fn on_eval(&mut self, log: &EvalLog) {
        if let Some(p) = self.points.last_mut() {
            p.eval_j_ratio = Some(log.j_ratio);
        }
    }
}

/// An observer that ignores everything.
#[derive(Clone, Copy, Debug, Default)]
pub struct Quiet;

impl Observer for Quiet {}

impl<A: Observer, B: Observer> Observer for (A, B) {
    fn on_episode(&mut self, log: &EpisodeLog) {
        self.0.on_episode(log);
        self.1.on_episode(log);
    }
    fn on_eval(&mut self, log: &EvalLog) {
        self.0.on_eval(log);
        self.1.on_eval(log);
    }
    fn on_best(&mut self, agent: &Ddpg, log: &EvalLog) {
        self.0.on_best(agent, log);
        self.1.on_best(agent, log);
    }
    fn on_checkpoint(&mut self, state: &TrainState) {
        self.0.on_checkpoint(state);
        self.1.on_checkpoint(state);
    }
}

/// An `indicatif` progress bar (episode, average reward, best `J/J_eq1`); it
/// draws nothing when stderr is not a terminal.
pub struct Progress {
    bar: indicatif::ProgressBar,
    best: Option<f64>,
}

impl Progress {
    /// A bar over `max_episodes`.
    pub fn new(max_episodes: usize) -> Self {
        let bar = indicatif::ProgressBar::new(max_episodes as u64);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{elapsed_precise} [{bar:30}] ep {pos}/{len} {msg}",
            )
            .expect("valid template"),
        );
        Self { bar, best: None }
    }
}

impl Observer for Progress {
    fn on_episode(&mut self, log: &EpisodeLog) {
        self.bar.set_position(log.episode as u64 + 1);
        let best = self.best.map_or("-".into(), |b| format!("{b:.4}"));
        self.bar.set_message(format!(
            "avg reward {:.4}  best J/J_eq1 {best}",
            log.average_reward
        ));
    }
    fn on_eval(&mut self, log: &EvalLog) {
        if log.success {
            self.best = Some(self.best.map_or(log.j_ratio, |b: f64| b.min(log.j_ratio)));
        }
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        self.bar.finish_and_clear();
    }
}

/// Why training stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// `max_episodes` reached.
    MaxEpisodes,
    /// `max_env_steps` reached.
    MaxEnvSteps,
    /// Table 3's average-reward criterion met.
    AverageReward,
    /// The evaluation `J/J_eq1` criterion met.
    EvalJRatio,
    /// `stop_after_stale_evals` evaluations without a new best.
    StaleEvals,
}

/// Counters and results of a run (`summary.json`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Summary {
    /// Episodes run.
    pub episodes: usize,
    /// Environment steps taken.
    pub env_steps: u64,
    /// Gradient steps taken.
    pub gradient_steps: u64,
    /// Wall time, s.
    pub wall_s: f64,
    /// Environment steps per second of wall time (updates included).
    pub env_steps_per_s: f64,
    /// Best exploring episode reward.
    pub best_episode_reward: f64,
    /// Episode of the best episode reward.
    pub best_episode: usize,
    /// Last windowed average reward.
    pub final_average_reward: f64,
    /// Why it stopped.
    pub stopped_by: StopReason,
    /// The kept agent's evaluation (best by evaluation), if any ran.
    pub eval: Option<EvalLog>,
    /// Wall time to the first evaluation that met `stop_eval_j_ratio`, s.
    pub wall_s_to_target: Option<f64>,
    /// Episode reward of the agent kept by the save criterion, if it fired.
    pub saved_episode_reward: Option<f64>,
    /// Episodes the watchdog ended with a physics fault: their last
    /// transition is not stored and their reward is not averaged.
    pub faulted_episodes: usize,
}

/// What training produced.
#[derive(Clone, Debug)]
pub struct Outcome {
    /// The agent at the end.
    pub last: Ddpg,
    /// The agent of the best evaluation (successful, lowest `J/J_eq1`).
    pub best: Option<Ddpg>,
    /// The agent of the best episode meeting the save criterion.
    pub saved: Option<Ddpg>,
    /// Counters and results.
    pub summary: Summary,
}

impl Outcome {
    /// The agent to keep: best by evaluation, else the saved one, else the last.
    pub fn kept(&self) -> &Ddpg {
        self.best
            .as_ref()
            .or(self.saved.as_ref())
            .unwrap_or(&self.last)
    }
}

/// The evaluation episodes of `controller`: for each seed in `0..seeds`
/// (the tissue draw and sensor noise of a randomised environment), one
/// episode per target in `targets_m`, or one of the task's own target draw
/// when there are none.
fn eval_rollouts<E: Env + ?Sized>(
    env: &mut E,
    controller: &mut dyn crate::control::Controller,
    targets_m: &[f64],
    seeds: u64,
) -> Vec<crate::control::Rollout> {
    let mut runs = Vec::new();
    for seed in 0..seeds.max(1) {
        if targets_m.is_empty() {
            runs.push(rollout(env, controller, seed));
        }
        for &x_d in targets_m {
            runs.push(rollout(
                &mut FixedTarget::new(&mut *env, x_d),
                controller,
                seed,
            ));
        }
    }
    runs
}

/// The Eq. 1 law's rollouts on the evaluation episodes. Every reset
/// rebuilds the environment from its seed, so they are the same at every
/// evaluation of a run: compute them once.
pub fn eq1_reference<E: Env + ?Sized>(
    env: &mut E,
    targets_m: &[f64],
    seeds: u64,
) -> Vec<crate::control::Rollout> {
    let mut eq1 = Eq1::for_task(env.task());
    eval_rollouts(env, &mut eq1, targets_m, seeds)
}

/// Greedy evaluation of `agent` on `targets_m` (or the task's own draw),
/// seeds `0..seeds`, against Eq. 1 on the same episodes.
pub fn evaluate<E: Env + ?Sized>(
    env: &mut E,
    agent: &Ddpg,
    targets_m: &[f64],
    seeds: u64,
) -> (f64, f64, f64, bool, f64) {
    let reference = eq1_reference(env, targets_m, seeds);
    evaluate_against(env, agent, targets_m, seeds, &reference)
}

/// [`evaluate`] with the Eq. 1 rollouts of [`eq1_reference`] given.
pub fn evaluate_against<E: Env + ?Sized>(
    env: &mut E,
    agent: &Ddpg,
    targets_m: &[f64],
    seeds: u64,
    eq1: &[crate::control::Rollout],
) -> (f64, f64, f64, bool, f64) {
    let mut policy = Policy::new(agent.actor.clone(), env.task());
    let runs = eval_rollouts(env, &mut policy, targets_m, seeds);
    let n = runs.len() as f64;
    let j = runs.iter().map(|r| r.j).sum::<f64>() / n;
    let j_eq1 = eq1.iter().map(|e| e.j).sum::<f64>() / n;
    let ratio = runs.iter().zip(eq1).map(|(r, e)| r.j / e.j).sum::<f64>() / n;
    let success = runs.iter().all(|r| r.success);
    (j, j_eq1, ratio, success, runs[0].x_end_m)
}

/// A greedy evaluation of `agent` on the run's evaluation episodes as the
/// log records it (wall time 0: the caller's clock), `best` as `is_best`
/// judges its success and `J/J_eq1`.
fn eval_log<E: Env + ?Sized>(
    env: &mut E,
    cfg: &TrainConfig,
    agent: &Ddpg,
    eq1: &[crate::control::Rollout],
    episode: usize,
    env_steps: u64,
    is_best: impl Fn(bool, f64) -> bool,
) -> EvalLog {
    let (j, j_eq1, j_ratio, success, x_end) =
        evaluate_against(env, agent, &cfg.eval_targets_m, cfg.eval_seeds, eq1);
    EvalLog {
        episode,
        env_steps,
        j,
        j_eq1,
        j_ratio,
        success,
        x_end,
        wall_s: 0.0,
        best: is_best(success, j_ratio),
    }
}

/// Widest hidden layer a `[train]` table may ask for.
pub const MAX_HIDDEN_UNITS: usize = 4096;

/// Everything the training loop's future depends on, between two
/// episodes: the agent with its optimiser moments, the replay buffer, the
/// noise process, the random stream, the counters and the best agents so
/// far. A run resumed from a saved state ([`train_resumed`]) ends
/// bit-identical to the uninterrupted run, wall times aside
/// (`crate::train_state` writes and reads it).
#[derive(Clone, Debug)]
pub struct TrainState {
    /// The agent being trained.
    pub agent: Ddpg,
    /// Stored transitions.
    pub replay: ReplayBuffer,
    /// Exploration noise with its state.
    pub noise: Noise,
    /// The one random stream: episode seeds, warm-up actions, noise, batches.
    pub rng: ChaCha8Rng,
    /// The last `score_window` episode rewards.
    pub window: VecDeque<f64>,
    /// Episodes finished.
    pub episodes: usize,
    /// Environment steps taken.
    pub env_steps: u64,
    /// Best exploring episode reward, and its episode.
    pub best_reward: f64,
    /// Episode of `best_reward`.
    pub best_episode: usize,
    /// The agent of the best successful evaluation.
    pub best: Option<Ddpg>,
    /// Its `J/J_eq1` (infinite before one).
    pub best_ratio: f64,
    /// Its evaluation.
    pub best_eval: Option<EvalLog>,
    /// The agent kept by the save criterion, and its episode reward.
    pub saved: Option<Ddpg>,
    /// Episode reward of `saved`.
    pub saved_reward: Option<f64>,
    /// Wall time to the first evaluation that met `stop_eval_j_ratio`, s.
    pub wall_s_to_target: Option<f64>,
    /// Last windowed average reward.
    pub average: f64,
    /// Episodes ended by a physics fault.
    pub faulted_episodes: usize,
    /// Evaluations in a row without a new best.
    pub stale_evals: usize,
    /// Wall time spent training before this state, s.
    pub wall_s: f64,
}

impl TrainState {
    /// The state before the first episode: a fresh agent drawn from `seed`
    /// (or `agent`, continued), an empty buffer.
    pub fn new(obs_dim: usize, cfg: &TrainConfig, seed: u64, agent: Option<Ddpg>) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let agent = agent.unwrap_or_else(|| Ddpg::new(obs_dim, cfg.agent.clone(), &mut rng));
        Self {
            agent,
            replay: ReplayBuffer::new(cfg.replay_capacity, obs_dim),
            noise: Noise::new(cfg.noise.clone()),
            rng,
            window: VecDeque::with_capacity(cfg.score_window.max(1)),
            episodes: 0,
            env_steps: 0,
            best_reward: f64::NEG_INFINITY,
            best_episode: 0,
            best: None,
            best_ratio: f64::INFINITY,
            best_eval: None,
            saved: None,
            saved_reward: None,
            wall_s_to_target: None,
            average: f64::NEG_INFINITY,
            faulted_episodes: 0,
            stale_evals: 0,
            wall_s: 0.0,
        }
    }
}

/// Train a fresh agent (or continue `resume`'s weights, scored first) on
/// `env`, all randomness from `seed`.
pub fn train<E: Env + ?Sized>(
    env: &mut E,
    cfg: &TrainConfig,
    seed: u64,
    resume: Option<Ddpg>,
    observer: &mut dyn Observer,
) -> Outcome {
    let resumed = resume.is_some();
    let mut state = TrainState::new(env.obs_dim(), cfg, seed, resume);
    if !resumed && cfg.agent.init_active_at_reset {
        // Every reset starts at the same observation (up to sensor noise).
        let o = env.reset(0);
        state.agent.activate_at(o.features());
    }
    let start = Instant::now();
    // A resumed agent is scored first: training keeps it unless it beats
    // it, so `--resume` never replaces an agent by a worse one.
    if resumed && cfg.eval_every_episodes > 0 {
        let reference = eq1_reference(&mut *env, &cfg.eval_targets_m, cfg.eval_seeds);
        let log = eval_log(env, cfg, &state.agent, &reference, 0, 0, |success, _| {
            success
        });
        if log.best {
            state.best_ratio = log.j_ratio;
            state.best = Some(state.agent.clone());
            state.best_eval = Some(EvalLog {
                wall_s: start.elapsed().as_secs_f64(),
                ..log
            });
        }
    }
    state.wall_s = start.elapsed().as_secs_f64();
    train_resumed(env, cfg, state, observer)
}

/// Continue training from `state` (a fresh one, or one the observer's
/// [`Observer::on_checkpoint`] was handed) until a stop criterion.
pub fn train_resumed<E: Env + ?Sized>(
    env: &mut E,
    cfg: &TrainConfig,
    state: TrainState,
    observer: &mut dyn Observer,
) -> Outcome {
    let start = Instant::now();
    let mut s = state;
    let wall0 = s.wall_s;
    let elapsed = |start: &Instant| wall0 + start.elapsed().as_secs_f64();
    let task = env.task().clone();
    let ts = task.ts_s;
    let mut batch = Batch::new(cfg.agent.batch_size, env.obs_dim());
    // Eq. 1 on the evaluation episodes, from the first evaluation on.
    let mut eq1_runs: Option<Vec<crate::control::Rollout>> = None;
    let mut stopped_by = StopReason::MaxEpisodes;
    'episodes: for episode in s.episodes..cfg.max_episodes {
        let mut obs = env.reset(s.rng.random());
        s.noise.reset();
        let (mut ep_reward, mut steps, mut loss_sum, mut n_updates) = (0.0, 0, 0.0, 0);
        let (mut actor_loss_sum, mut n_actor) = (0.0, 0);
        let mut faulted = false;
        for _ in 0..cfg.max_steps_per_episode {
            // Collect: random during warm-up, then the actor plus noise.
            let a = if (s.env_steps as usize) < cfg.warmup_steps && !cfg.warmup_with_policy {
                s.rng.random::<f64>()
            } else {
                (s.agent.act(obs.features()) + s.noise.sample(&mut s.rng, ts)).clamp(0.0, 1.0)
            };
            let step = env.step(task.speed_of_action(a, obs.x_m, obs.x_d_m));
            if step
                .info
                .fault
                .as_ref()
                .is_some_and(crate::env::Fault::ends_episode)
            {
                faulted = true;
                s.env_steps += 1;
                break;
            }
            // Store; only termination masks the bootstrap.
            s.replay.push(
                obs.features(),
                a,
                step.reward,
                step.obs.features(),
                step.terminated,
            );
            s.env_steps += 1;
            steps += 1;
            ep_reward += step.reward;
            // Sample and update: critic, (delayed) actor, soft targets.
            if s.replay.len() >= cfg.agent.batch_size && s.env_steps as usize >= cfg.warmup_steps {
                for _ in 0..cfg.updates_per_step {
                    s.replay.sample_into(&mut s.rng, &mut batch);
                    let stats = s.agent.update(&batch, &mut s.rng);
                    loss_sum += stats.critic_loss;
                    n_updates += 1;
                    if let Some(a) = stats.actor_loss {
                        actor_loss_sum += a;
                        n_actor += 1;
                    }
                }
            }
            obs = step.obs;
            if step.terminated || step.truncated {
                break;
            }
        }
        s.episodes = episode + 1;
        if faulted {
            s.faulted_episodes += 1;
        } else {
            // Log: Table 3's windowed average, save criterion.
            if s.window.len() == cfg.score_window.max(1) {
                s.window.pop_front();
            }
            s.window.push_back(ep_reward);
            s.average = s.window.iter().sum::<f64>() / s.window.len() as f64;
            if ep_reward > s.best_reward {
                (s.best_reward, s.best_episode) = (ep_reward, episode);
            }
            if let Some(threshold) = cfg.save_episode_reward {
                if ep_reward >= threshold && s.saved_reward.is_none_or(|r| ep_reward > r) {
                    s.saved = Some(s.agent.clone());
                    s.saved_reward = Some(ep_reward);
                }
            }
            observer.on_episode(&EpisodeLog {
                episode,
                env_steps: s.env_steps,
                reward: ep_reward,
                average_reward: s.average,
                steps,
                critic_loss: (n_updates > 0).then(|| loss_sum / n_updates as f64),
                actor_loss: (n_actor > 0).then(|| actor_loss_sum / n_actor as f64),
                mean_q: (n_actor > 0).then(|| -actor_loss_sum / n_actor as f64),
                gradient_steps: s.agent.gradient_steps,
                wall_s: elapsed(&start),
            });

            // Evaluate greedily on the true cost; keep the best agent.
            let mut target_met = false;
            if cfg.eval_every_episodes > 0 && (episode + 1) % cfg.eval_every_episodes == 0 {
                let reference = eq1_runs.get_or_insert_with(|| {
                    eq1_reference(&mut *env, &cfg.eval_targets_m, cfg.eval_seeds)
                });
                let best_ratio = s.best_ratio;
                let mut log = eval_log(
                    env,
                    cfg,
                    &s.agent,
                    reference,
                    episode,
                    s.env_steps,
                    |success, ratio| success && ratio < best_ratio,
                );
                log.wall_s = elapsed(&start);
                let (is_best, j_ratio, success) = (log.best, log.j_ratio, log.success);
                observer.on_eval(&log);
                s.stale_evals = if is_best { 0 } else { s.stale_evals + 1 };
                if is_best {
                    observer.on_best(&s.agent, &log);
                    s.best_ratio = j_ratio;
                    s.best = Some(s.agent.clone());
                    s.best_eval = Some(log.clone());
                }
                target_met = success && cfg.stop_eval_j_ratio.is_some_and(|t| j_ratio <= t);
                if target_met && s.wall_s_to_target.is_none() {
                    s.wall_s_to_target = Some(log.wall_s);
                }
            }

            // Stop criteria.
            let stop = if target_met {
                Some(StopReason::EvalJRatio)
            } else if cfg.stop_average_reward.is_some_and(|t| s.average >= t) {
                Some(StopReason::AverageReward)
            } else if s.best.is_some()
                && cfg
                    .stop_after_stale_evals
                    .is_some_and(|n| s.stale_evals >= n)
            {
                Some(StopReason::StaleEvals)
            } else {
                None
            };
            if let Some(reason) = stop {
                stopped_by = reason;
                break 'episodes;
            }
        }
        if cfg.max_env_steps.is_some_and(|m| s.env_steps >= m) {
            stopped_by = StopReason::MaxEnvSteps;
            break 'episodes;
        }
        // A checkpoint is a state training goes on from: after the stop
        // criteria, so a resumed run never re-runs a finished one.
        if cfg.checkpoint_every_episodes > 0
            && s.episodes.is_multiple_of(cfg.checkpoint_every_episodes)
            && s.episodes < cfg.max_episodes
        {
            s.wall_s = elapsed(&start);
            observer.on_checkpoint(&s);
        }
    }

    let wall_s = elapsed(&start);
    let summary = Summary {
        episodes: s.episodes,
        env_steps: s.env_steps,
        gradient_steps: s.agent.gradient_steps,
        wall_s,
        env_steps_per_s: s.env_steps as f64 / wall_s.max(1e-9),
        best_episode_reward: s.best_reward,
        best_episode: s.best_episode,
        final_average_reward: s.average,
        stopped_by,
        eval: s.best_eval,
        wall_s_to_target: s.wall_s_to_target,
        saved_episode_reward: s.saved_reward,
        faulted_episodes: s.faulted_episodes,
    };
    Outcome {
        last: s.agent,
        best: s.best,
        saved: s.saved,
        summary,
    }
}
