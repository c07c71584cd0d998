//! The learned actor as a [`Controller`]: features in, blade speed out.

use nalgebra::DMatrix;

use super::mlp::{Actor, ActorCache, Real};
use crate::control::Controller;
use crate::env::Obs;
use crate::task::Task;

/// A greedy policy: the actor's normalised action mapped to a speed as the
/// task says ([`Task::speed_of_action`]).
#[derive(Clone, Debug)]
pub struct Policy {
    /// The network.
    pub actor: Actor,
    /// The task whose action scaling, `Ts` and `v_max` apply.
    pub task: Task,
    input: DMatrix<Real>,
    cache: ActorCache,
}

impl Policy {
    /// The greedy policy of `actor` on `task`.
    pub fn new(actor: Actor, task: &Task) -> Self {
        let input = DMatrix::zeros(1, actor.obs_dim());
        Self {
            actor,
            task: task.clone(),
            input,
            cache: ActorCache::default(),
        }
    }

    /// The normalised action in `[0, 1]` for observation features.
    pub fn action(&mut self, features: &[Real]) -> Real {
        self.input.copy_from_slice(features);
        self.actor.forward(&self.input, &mut self.cache);
        self.cache.action()[(0, 0)]
    }
}

impl Controller for Policy {
    fn act(&mut self, obs: &Obs) -> f64 {
        let a = self.action(obs.features());
        self.task.speed_of_action(a, obs.x_m, obs.x_d_m)
    }
}
