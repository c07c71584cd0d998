//! The `[train]` reference: every key a config file's `[train]` table may
//! set (the learner's loop, its exploration noise and its agent), with its
//! unit, meaning and the range the loader enforces, as data, in the form of
//! the task's reference ([`crate::config::reference`]). The table in
//! `docs/configuration.md` is generated from it ([`markdown`]), with each
//! preset's training settings, and `tests/spec/config_reference.rs` holds
//! it to the code: its keys are exactly those of every preset's
//! [`TrainConfig`] (and of [`example_configs`], which set what no preset
//! does), and every range is probed through the loader (`[train]` patched
//! onto a preset, then validated) at and beyond each end.

use crate::agent::{MAX_HISTORY_STEPS, MAX_HISTORY_STRIDE};
use crate::config::reference::{
    key, End, Interval, Key, Range, FINITE, NON_NEGATIVE, POSITIVE, PROBABILITY,
};
use crate::task::Preset;
use crate::train::{PerfusionPenalty, TrainConfig, MAX_HIDDEN_UNITS, MAX_N_STEP};

/// A whole number of at least `min`, with no upper bound but the type's.
const fn at_least(min: i64) -> Range {
    Range::Integer { min, max: i64::MAX }
}

/// `(0, 1]`.
const UNIT_OPEN_BELOW: Interval = Interval {
    lo: Some(End::Open(0.0)),
    hi: Some(End::Closed(1.0)),
};
/// `[0, 1)`.
const UNIT_OPEN_ABOVE: Interval = Interval {
    lo: Some(End::Closed(0.0)),
    hi: Some(End::Open(1.0)),
};

const fn num(i: Interval) -> Range {
    Range::Number(i)
}

const HIDDEN: i64 = MAX_HIDDEN_UNITS as i64;

/// A key whose range another key's value can also refuse.
const fn tied(k: Key, also: &'static str) -> Key {
    Key { also, ..k }
}

/// One network's Adam keys under `prefix` (`train.agent.actor_adam`).
macro_rules! adam_keys {
    ($prefix:literal, $net:literal) => {
        [
            key(concat!($prefix, ".lr"), "1", num(POSITIVE), concat!("The ", $net, "'s Adam learning rate (step size).")),
            key(concat!($prefix, ".beta1"), "1", num(UNIT_OPEN_ABOVE), "Decay of Adam's first-moment average."),
            key(concat!($prefix, ".beta2"), "1", num(UNIT_OPEN_ABOVE), "Decay of Adam's second-moment average."),
            key(concat!($prefix, ".eps"), "1", num(POSITIVE), "Adam's denominator guard."),
            key(concat!($prefix, ".l2"), "1", num(NON_NEGATIVE), "L2 regularisation factor added to the gradient as `l2 * param` (MATLAB's `L2RegularizationFactor`)."),
            key(concat!($prefix, ".grad_clip_norm"), "1", num(POSITIVE), "Clip the gradient to this global L2 norm before the step (MATLAB's `GradientThreshold`; absent: off)."),
        ]
    };
}

const ACTOR_ADAM: [Key; 6] = adam_keys!("train.agent.actor_adam", "actor");
const CRITIC_ADAM: [Key; 6] = adam_keys!("train.agent.critic_adam", "critic");

const LOOP: &[Key] = &[
    key("train.max_episodes", "episodes", Range::Integer { min: 1, max: 10_000_000 }, "Seed Table 3 \"Maximum Episodes\"."),
    key("train.max_steps_per_episode", "steps", Range::Integer { min: 1, max: 10_000_000 }, "Seed Table 3 \"Maximum Steps Per Episode\" (the task's horizon also ends an episode)."),
    key("train.score_window", "episodes", Range::Integer { min: 1, max: 1_000_000 }, "Seed Table 3 \"Score Averaging Window Length\"."),
    key("train.stop_average_reward", "1", num(FINITE), "Seed Table 3 stop criterion: stop when the windowed average episode reward is at least this (absent: never; the seed's -1e-3)."),
    key("train.save_episode_reward", "1", num(FINITE), "Seed Table 3 save criterion: keep the agent of an episode whose reward is at least this, the best such (absent: off; the seed's -0.3605)."),
    key("train.warmup_steps", "steps", at_least(0), "Uniformly random actions for this many first environment steps."),
    key("train.warmup_with_policy", "-", Range::Bool, "During the warm-up, act with the (resumed) agent plus noise instead of uniformly random actions (fine-tuning in a new environment)."),
    key("train.updates_per_step", "1", Range::Integer { min: 1, max: 1_000 }, "Gradient steps per environment step, once the buffer holds a batch."),
    tied(key("train.replay_capacity", "transitions", Range::Integer { min: 1, max: 10_000_000 }, "Replay buffer capacity."), "at least `train.agent.batch_size`"),
    key("train.eval_every_episodes", "episodes", at_least(0), "Greedy evaluation on the true `J` every this many episodes (0: never)."),
    key("train.eval_targets_m", "m", Range::ListOrEmpty(POSITIVE), "Evaluation targets; empty evaluates one episode of the task's own target draw (seed 0)."),
    key("train.eval_seeds", "1", at_least(1), "Episode seeds per evaluation target (tissue draws when randomised)."),
    key("train.stop_eval_j_ratio", "1", num(FINITE), "Stop once an evaluation succeeds everywhere with mean `J/J_eq1` at most this (absent: never)."),
    key("train.stop_after_stale_evals", "evaluations", at_least(0), "Stop once this many evaluations in a row bring no new best (absent: never); the kept agent is the best so far either way."),
    key("train.max_env_steps", "steps", at_least(0), "Stop after this many environment steps (absent: no limit)."),
    key("train.checkpoint_every_episodes", "episodes", at_least(0), "Write a checkpoint every this many episodes (0: never)."),
    key("train.eval_initial", "-", Range::Bool, "Score the agent as initialised before training, so the kept agent is never worse on the evaluation episodes than the start (residual learning)."),
    key("train.eval_ratio_of_means", "-", Range::Bool, "Judge evaluations by their mean `J` over the mean Eq. 1 `J` instead of the mean of per-episode ratios."),
    key("train.n_step", "steps", Range::Integer { min: 1, max: MAX_N_STEP as i64 }, "Returns over this many steps in the critic's target, cut at the episode's end (1: the one-step target)."),
    key("train.reward_scale", "1", num(POSITIVE), "Factor on every reward the learner stores (the logged reward and the evaluations' `J` are unscaled)."),
    key("train.perfusion_penalty.weight_s_per_s", "s/s", num(NON_NEGATIVE), "Surgery: seconds of working time per second of perfusion under the criterion's threshold past the grace, in the training reward only (0: off)."),
    key("train.perfusion_penalty.grace_s", "s", num(NON_NEGATIVE), "Surgery: length of a stretch under the threshold that costs nothing."),
    key("train.episode_seeds", "1", Range::Integer { min: 1, max: crate::bench::HELD_OUT_FIRST_SEED as i64 }, "Draw each training episode's seed (its patient) from `0..N`, a suite's training patients, so that no training episode is a held-out patient (absent: any seed)."),
];

const NOISE: &[Key] = &[
    key("train.noise.kind", "-", Range::OneOf(&["ornstein_uhlenbeck", "gaussian", "none"]), "Exploration noise process: MATLAB's Ornstein-Uhlenbeck, independent Gaussian, or none (greedy)."),
    key("train.noise.sigma", "1", num(NON_NEGATIVE), "Noise standard deviation, in action ranges (Ornstein-Uhlenbeck: per square-root second)."),
    key("train.noise.theta", "1/s", num(NON_NEGATIVE), "Ornstein-Uhlenbeck mean attraction constant."),
    key("train.noise.mean", "1", num(FINITE), "Ornstein-Uhlenbeck mean, in action ranges."),
    key("train.noise.sigma_decay_per_step", "1", num(NON_NEGATIVE), "Multiplicative decay of `sigma` per step, `sigma <- sigma (1 - decay)` (MATLAB's `StandardDeviationDecayRate`)."),
    key("train.noise.sigma_min", "1", num(NON_NEGATIVE), "Floor of the decayed `sigma`."),
];

const AGENT: &[Key] = &[
    key("train.agent.actor.hidden", "units", Range::IntegerList { min: 1, max: HIDDEN }, "The actor's hidden layer widths, each followed by a ReLU (the seed's: `[10, 10, 10]`)."),
    key("train.agent.actor.output", "-", Range::OneOf(&["relu_clamp", "tanh_scaled"]), "The actor's output squashing to `[0, 1]`: the seed's ReLU clamped at 1, or `(tanh + 1) / 2`."),
    key("train.agent.critic.hidden", "units", Range::Integer { min: 1, max: HIDDEN }, "Width of every hidden layer of the critic (the seed's shape; the seed's width 10)."),
    key("train.agent.gamma", "1", num(UNIT_OPEN_BELOW), "Discount factor per step."),
    key("train.agent.tau", "1", num(UNIT_OPEN_BELOW), "Soft target update factor per update."),
    tied(key("train.agent.batch_size", "transitions", Range::Integer { min: 1, max: 100_000 }, "Transitions per gradient step."), "at most `train.replay_capacity`"),
    key("train.agent.twin_critics", "-", Range::Bool, "TD3: learn two critics and bootstrap from their minimum."),
    key("train.agent.policy_delay", "updates", Range::Integer { min: 1, max: 1_000 }, "TD3: update the actor and the targets every this many critic updates (1: DDPG)."),
    key("train.agent.target_noise", "1", num(NON_NEGATIVE), "TD3: standard deviation of the target action's noise, in units of a `[-1, 1]` action (0: DDPG)."),
    key("train.agent.target_noise_clip", "1", num(NON_NEGATIVE), "TD3: clip of the target action's noise, in the same units."),
    key("train.agent.init_active_at_reset", "-", Range::Bool, "Start every first-layer unit active at the reset observation (a data-dependent bias; no unit starts dead)."),
    key("train.agent.history.steps", "observations", Range::Integer { min: 0, max: MAX_HISTORY_STEPS as i64 }, "Memory: past observations and actions beside the current one (0: memoryless)."),
    key("train.agent.history.stride", "control periods", Range::Integer { min: 1, max: MAX_HISTORY_STRIDE as i64 }, "Memory: control periods between two samples of the window."),
    key("train.agent.init_output_scale", "1", num(PROBABILITY), "Factor on the actor's output layer at initialisation (0: the middle of the output range for every observation, the base controller in residual learning)."),
    key("train.agent.critic_burn_in_steps", "gradient steps", at_least(0), "Gradient steps that update the critics and the targets only, before the actor's first (residual policy learning's burn-in)."),
];

/// Every `[train]` key, in the order of the table.
pub fn keys() -> Vec<Key> {
    let mut out = LOOP.to_vec();
    out.extend_from_slice(NOISE);
    out.extend_from_slice(AGENT);
    out.extend_from_slice(&ACTOR_ADAM);
    out.extend_from_slice(&CRITIC_ADAM);
    out
}

/// Training settings that set what no preset does, so that every key of
/// [`keys`] occurs in some configuration: the optional stop and save
/// criteria, the step limit, the memory window, the perfusion penalty,
/// the gradient clip and the other settings the presets leave at their
/// defaults (whose defaults are left out of a written file). Each is valid.
pub fn example_configs() -> Vec<(&'static str, TrainConfig)> {
    let mut every = TrainConfig::preset(Preset::Surgery);
    every.stop_average_reward = Some(-1e-3);
    every.save_episode_reward = Some(-0.3605);
    every.stop_eval_j_ratio = Some(0.999);
    every.stop_after_stale_evals = Some(40);
    every.max_env_steps = Some(1_000_000);
    every.eval_initial = true;
    every.eval_ratio_of_means = true;
    every.n_step = 3;
    every.reward_scale = 10.0;
    every.perfusion_penalty = PerfusionPenalty {
        weight_s_per_s: 1.0,
        grace_s: 60.0,
    };
    every.episode_seeds = Some(400);
    every.agent.history.steps = 8;
    every.agent.history.stride = 30;
    every.agent.init_output_scale = 0.0;
    every.agent.critic_burn_in_steps = 1000;
    every.agent.actor_adam.grad_clip_norm = Some(1.0);
    every.agent.critic_adam.grad_clip_norm = Some(1.0);
    vec![("surgery, every optional key set", every)]
}

/// A preset's training settings as a TOML tree under `train`.
pub fn tree(train: &TrainConfig) -> toml::Table {
    let mut t = toml::Table::new();
    t.insert(
        "train".into(),
        toml::Value::Table(toml::Table::try_from(train).expect("a train config serialises")),
    );
    t
}

/// The reference as Markdown: one row per key, with each preset's training
/// settings ("—" where a preset leaves an optional key out).
pub fn markdown() -> String {
    let trees: Vec<(String, Vec<(String, toml::Value)>)> = Preset::ALL
        .iter()
        .map(|&p| {
            (
                p.name().to_string(),
                crate::config::reference::leaves(&tree(&TrainConfig::preset(p))),
            )
        })
        .collect();
    crate::config::reference::table(&keys(), &trees)
}
