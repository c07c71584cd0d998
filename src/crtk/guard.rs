//! The client's shield: the project's [`Shield`] in front of a controller
//! that drives a device it does not own, reading only what the device
//! measures (the displacement and the force along the retraction axis).
//!
//! [`Guarded`] is that controller as an in-process [`Controller`] as well,
//! so an episode driven over DDS can be checked, to the bit, against the
//! same guarded controller run in the process ([`guarded_rollout`]).

use crate::control::{rollout_driven, Controller, Rollout};
use crate::env::{Env, Obs};
use crate::safety::{Intervention, Shield};
use crate::task::Task;
use crate::tissue::Tissue;

/// A shield reading measured states: what it filters each command with.
#[derive(Clone, Debug)]
pub struct ClientShield {
    shield: Shield,
    task: Task,
    nominal: Tissue,
    /// The speed it let through last (None: no state read yet this
    /// episode), m/s.
    last_v_m_s: Option<f64>,
}

/// One command through the client's shield.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Filtered {
    /// The controller's command, m/s.
    pub raw_m_s: f64,
    /// What the shield lets through, m/s.
    pub v_m_s: f64,
    /// Why it changed the command, if it did.
    pub why: Option<Intervention>,
}

impl ClientShield {
    /// A shield over `shield`'s envelope for `task`, reading the force as
    /// the `nominal` tissue's pressure (the contact area is the tissue's).
    pub fn new(shield: Shield, task: Task, nominal: Tissue) -> Self {
        Self {
            shield,
            task,
            nominal,
            last_v_m_s: None,
        }
    }

    /// The shield `env` applies, for a client driving a device that runs
    /// the same configuration (its envelope, its peak-cell ratio).
    pub fn of_env(env: &dyn Env) -> Self {
        Self::new(
            env.core().shield().clone(),
            env.task().clone(),
            env.core().nominal_tissue().clone(),
        )
    }

    /// A new episode: the next state read starts it.
    pub fn restart(&mut self) {
        self.last_v_m_s = None;
    }

    /// Commands it changed this episode.
    pub fn interventions(&self) -> usize {
        self.shield.interventions()
    }

    /// Read the measured state (`x_m`, m; `force_n`, N, along the axis)
    /// and filter `raw_m_s` for the step from it.
    pub fn filter(&mut self, x_m: f64, force_n: f64, raw_m_s: f64) -> Filtered {
        let pressure_pa = self.nominal.pressure_pa(force_n);
        match self.last_v_m_s {
            None => self.shield.reset(x_m, pressure_pa),
            Some(v) => self.shield.observe(x_m, pressure_pa, v),
        }
        let (v_m_s, why) = self.shield.filter(&self.task, raw_m_s);
        self.last_v_m_s = Some(v_m_s);
        Filtered {
            raw_m_s,
            v_m_s,
            why,
        }
    }
}

/// `inner` with a [`ClientShield`] in front of it, as one controller.
pub struct Guarded<C> {
    /// The controller.
    pub inner: C,
    /// Its shield.
    pub shield: ClientShield,
}

impl<C: Controller> Controller for Guarded<C> {
    fn act(&mut self, obs: &Obs) -> f64 {
        let raw = self.inner.act(obs);
        self.shield.filter(obs.x_m, obs.force_n, raw).v_m_s
    }

    fn reset(&mut self) {
        self.inner.reset();
        self.shield.restart();
    }
}

/// One episode of `controller` on `env` from `reset(seed)` with the
/// client's shield in front of it (the shield of `env` after the reset,
/// as a client of a device running `env` builds it): what `crtk client`
/// against `crtk device` runs over DDS, in the process.
pub fn guarded_rollout(env: &mut dyn Env, controller: &mut dyn Controller, seed: u64) -> Rollout {
    let mut shield: Option<ClientShield> = None;
    let driven = rollout_driven(env, seed, |env, obs, last| {
        if last.is_none() {
            controller.reset();
            shield = None;
        }
        let raw = controller.act(obs);
        let s = shield.get_or_insert_with(|| ClientShield::of_env(env));
        Ok::<_, std::convert::Infallible>((s.filter(obs.x_m, obs.force_n, raw).v_m_s, None))
    });
    match driven {
        Ok((r, _)) => r,
        Err(never) => match never.why {},
    }
}
