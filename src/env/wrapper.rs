//! Wrappers: an environment around an environment, forwarding by default.

use super::{ArmEnv, ArmEpisodeStats, Env, EpisodeCore, Obs, Step};
use crate::task::Task;
use crate::tissue::Tissue;

/// An environment built around another one: every [`Env`] method forwards
/// to [`Wrapper::inner`] (and [`Wrapper::inner_mut`]) unless the wrapper
/// overrides it here, so a wrapper names only what it changes and never
/// drops what it does not (the arm's statistics, the arm itself).
pub trait Wrapper {
    /// The wrapped environment.
    type Inner: Env + ?Sized;
    /// The wrapped environment.
    fn inner(&self) -> &Self::Inner;
    /// The wrapped environment, mutably.
    fn inner_mut(&mut self) -> &mut Self::Inner;
    /// [`Env::reset_to`]; forwards by default.
    fn reset_to(&mut self, x_d_m: f64, seed: u64) -> Obs {
        self.inner_mut().reset_to(x_d_m, seed)
    }
    /// [`Env::reset`]; forwards by default.
    fn reset(&mut self, seed: u64) -> Obs {
        self.inner_mut().reset(seed)
    }
    /// [`Env::step`]; forwards by default.
    fn step(&mut self, action_m_s: f64) -> Step {
        self.inner_mut().step(action_m_s)
    }
    /// [`Env::step_tilted`]; forwards by default (a wrapper that overrides
    /// [`Wrapper::step`] overrides this too).
    fn step_tilted(&mut self, action_m_s: f64, tilt_rad: f64) -> Step {
        self.inner_mut().step_tilted(action_m_s, tilt_rad)
    }
}

impl<W: Wrapper> Env for W {
    fn task(&self) -> &Task {
        self.inner().task()
    }
    fn obs_dim(&self) -> usize {
        self.inner().obs_dim()
    }
    fn action_bounds_m_s(&self) -> (f64, f64) {
        self.inner().action_bounds_m_s()
    }
    fn reset_to(&mut self, x_d_m: f64, seed: u64) -> Obs {
        Wrapper::reset_to(self, x_d_m, seed)
    }
    fn reset(&mut self, seed: u64) -> Obs {
        Wrapper::reset(self, seed)
    }
    fn step(&mut self, action_m_s: f64) -> Step {
        Wrapper::step(self, action_m_s)
    }
    fn step_tilted(&mut self, action_m_s: f64, tilt_rad: f64) -> Step {
        Wrapper::step_tilted(self, action_m_s, tilt_rad)
    }
    fn x_d_m(&self) -> f64 {
        self.inner().x_d_m()
    }
    fn core(&self) -> &EpisodeCore {
        self.inner().core()
    }
    fn tissue(&self) -> Option<&Tissue> {
        self.inner().tissue()
    }
    fn arm_stats(&self) -> Option<ArmEpisodeStats> {
        self.inner().arm_stats()
    }
    fn as_arm_mut(&mut self) -> Option<&mut ArmEnv> {
        self.inner_mut().as_arm_mut()
    }
}

/// An environment whose every episode aims at one target: `reset(seed)` is
/// the wrapped environment's `reset_to(x_d_m, seed)` (evaluating a `goal`
/// agent at fixed depths).
pub struct FixedTarget<'a, E: Env + ?Sized> {
    env: &'a mut E,
    x_d_m: f64,
}

impl<'a, E: Env + ?Sized> FixedTarget<'a, E> {
    /// `env` with every episode aimed at `x_d_m`, m.
    pub fn new(env: &'a mut E, x_d_m: f64) -> Self {
        Self { env, x_d_m }
    }
}

impl<E: Env + ?Sized> Wrapper for FixedTarget<'_, E> {
    type Inner = E;
    fn inner(&self) -> &E {
        self.env
    }
    fn inner_mut(&mut self) -> &mut E {
        self.env
    }
    fn reset(&mut self, seed: u64) -> Obs {
        self.env.reset_to(self.x_d_m, seed)
    }
}
