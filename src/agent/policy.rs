//! The learned actor as a [`Controller`]: features in, blade speed out.

use nalgebra::DMatrix;

use super::history::{History, HistoryConfig};
use super::mlp::{Actor, ActorCache};
use super::Ddpg;
use crate::control::Controller;
use crate::env::Obs;
use crate::task::Task;

/// A greedy policy: the actor's normalised action mapped to a speed as the
/// task says ([`Task::speed_of_action`]), and an actor of two actions'
/// second to the blade's tilt ([`Task::tilt_of_action`]). With memory it
/// keeps its window of past observations and actions, forgotten at
/// [`Controller::reset`].
#[derive(Clone, Debug)]
pub struct Policy {
    /// The network.
    pub actor: Actor,
    /// The task whose action scaling, `Ts` and `v_max` apply.
    pub task: Task,
    input: DMatrix<f64>,
    cache: ActorCache,
    history: History,
    obs_dim: usize,
    /// No observation yet this episode: the next one starts the window.
    fresh: bool,
    /// The tilt chosen with the last speed, rad (two actions only).
    tilt_rad: Option<f64>,
}

impl Policy {
    /// The greedy policy of a memoryless `actor` on `task`.
    pub fn new(actor: Actor, task: &Task) -> Self {
        let d = actor.obs_dim();
        Self::build(actor, task, History::new(HistoryConfig::default(), d), d)
    }

    /// The greedy policy of `agent`'s actor, with its memory, on `task`
    /// (the task it was trained on: its observation width is the window's).
    pub fn of(agent: &Ddpg, task: &Task) -> Self {
        let d = task.obs_dim();
        Self::build(
            agent.actor.clone(),
            task,
            History::with_actions(agent.config.history, d, agent.act_dim()),
            d,
        )
    }

    /// The greedy policy of `actor` with a window of shape `history` (as
    /// its checkpoint says); an error when the actor's input width does not
    /// fit the window.
    pub fn with_history(actor: Actor, task: &Task, history: HistoryConfig) -> crate::Result<Self> {
        let d = task.obs_dim();
        let m = actor.act_dim();
        if m > task.action_dim() {
            return Err(crate::Error::invalid(
                "task.tilt.max_rad",
                format!("{:?}", task.tilt_max_rad()),
                format!(
                    "the agent sets {m} actions (the speed and the tilt); \
                     its task needs the tilt control"
                ),
            ));
        }
        if history.input_dim_with(d, m) != actor.obs_dim() {
            return Err(
            crate::Error::invalid(
                "agent.history",
                format!("{history:?}"),
                format!(
                    "does not fit an actor of {} input features on a task of {d} observation features",
                    actor.obs_dim()
                ),
            ));
        }
        Ok(Self::build(
            actor,
            task,
            History::with_actions(history, d, m),
            d,
        ))
    }

    fn build(actor: Actor, task: &Task, history: History, obs_dim: usize) -> Self {
        let input = DMatrix::zeros(1, actor.obs_dim());
        Self {
            actor,
            task: task.clone(),
            input,
            cache: ActorCache::default(),
            history,
            obs_dim,
            fresh: true,
            tilt_rad: None,
        }
    }

    /// Observation features the policy reads per step (its input width
    /// without memory).
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// The normalised action in `[0, 1]` for the network's input (with
    /// memory, the whole window).
    pub fn action(&mut self, input: &[f64]) -> f64 {
        self.actions(input)[0]
    }

    /// Every normalised action in `[0, 1]` for the network's input (the
    /// speed's, then the tilt's for an actor of two).
    pub fn actions(&mut self, input: &[f64]) -> &[f64] {
        self.input.copy_from_slice(input);
        self.actor.forward(&self.input, &mut self.cache);
        self.cache.action().as_slice()
    }
}

impl Controller for Policy {
    fn act(&mut self, obs: &Obs) -> f64 {
        let f = obs.features();
        if self.fresh {
            self.history.reset(f);
            self.fresh = false;
        }
        self.input.copy_from_slice(self.history.input(f));
        self.actor.forward(&self.input, &mut self.cache);
        let a = self.cache.action().as_slice();
        self.history.push_actions(f, a);
        self.tilt_rad = a.get(1).map(|&w| self.task.tilt_of_action(w));
        self.task.speed_of_action(a[0], obs.x_m, obs.x_d_m)
    }

    fn reset(&mut self) {
        self.fresh = true;
        self.tilt_rad = None;
    }

    fn tilt_rad(&mut self, _obs: &Obs) -> Option<f64> {
        self.tilt_rad
    }
}
