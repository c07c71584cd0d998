//! The learned actor as a [`Controller`]: features in, blade speed out.

use nalgebra::DMatrix;

use super::mlp::{Actor, ActorCache, Real};
use crate::control::Controller;
use crate::env::Obs;

/// A greedy policy: the actor's normalised action mapped onto the speed
/// range `[lo, hi]`, m/s.
#[derive(Clone, Debug)]
pub struct Policy {
    /// The network.
    pub actor: Actor,
    /// Speed at action 0, m/s.
    pub lo_m_s: f64,
    /// Speed at action 1, m/s.
    pub hi_m_s: f64,
    input: DMatrix<Real>,
    cache: ActorCache,
}

impl Policy {
    /// A policy over the speed range `(lo, hi)`, m/s (an env's `action_bounds_m_s`).
    pub fn new(actor: Actor, (lo_m_s, hi_m_s): (f64, f64)) -> Self {
        let input = DMatrix::zeros(1, actor.obs_dim());
        Self { actor, lo_m_s, hi_m_s, input, cache: ActorCache::default() }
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
        self.lo_m_s + a * (self.hi_m_s - self.lo_m_s)
    }
}
