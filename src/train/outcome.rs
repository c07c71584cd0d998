//! What training returns: why it stopped, the summary and the agents.

use super::EvalLog;
use serde::Serialize;

use crate::agent::Ddpg;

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
