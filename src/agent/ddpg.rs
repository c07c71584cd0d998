//! DDPG (Lillicrap et al. 2016) with the TD3 refinements (Fujimoto et al.
//! 2018) as options: twin critics with a min, a delayed actor update, target
//! policy smoothing. With the options off the update is plain DDPG; each
//! option is one marked block, so the code reads as the diff between them.

use nalgebra::{DMatrix, DVector};
use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use super::adam::{Adam, AdamConfig};
use super::history::HistoryConfig;
use super::mlp::{
    soft_update, Actor, ActorArch, ActorCache, Critic, CriticArch, CriticCache, TensorSpec,
};
use super::replay::Batch;

/// Agent hyperparameters (networks, optimisers, the TD target, TD3 options).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DdpgConfig {
    /// Actor topology. Default: the seed's `[10, 10, 10]`, `relu_clamp`.
    pub actor: ActorArch,
    /// Critic topology. Default: the seed's width 10.
    pub critic: CriticArch,
    /// Actor optimiser. Default Adam, lr 1e-3.
    pub actor_adam: AdamConfig,
    /// Critic optimiser. Default Adam, lr 1e-3.
    pub critic_adam: AdamConfig,
    /// Discount factor per step, dimensionless. Default 0.99.
    pub gamma: f64,
    /// Soft target update factor per update, dimensionless. Default 0.005.
    pub tau: f64,
    /// Transitions per gradient step. Default 64.
    pub batch_size: usize,
    /// TD3: learn two critics and bootstrap from their minimum. Default false.
    pub twin_critics: bool,
    /// TD3: update the actor and the targets every this many critic updates
    /// (1 = DDPG). Default 1.
    pub policy_delay: usize,
    /// TD3: std of the Gaussian noise added to the target action (0 =
    /// DDPG), in units of a `[-1, 1]` action as in Fujimoto et al., SB3 and
    /// CleanRL: on this actor's `[0, 1]` output it is halved
    /// ([`smoothed_target_action`]). Default 0.
    pub target_noise: f64,
    /// TD3: clip of the target action noise, in the same units. Default 0.5.
    pub target_noise_clip: f64,
    /// Start every first-layer unit active at the reset observation: a
    /// unit whose pre-activation there is below [`ACTIVE_MARGIN`] gets the
    /// bias that lifts it to the margin (a data-dependent bias, after
    /// Krähenbühl et al. 2016; the weights are untouched). Every episode
    /// starts at that observation, so no unit starts dead. For observations
    /// with features that are 0 at the start and grow (the clinical task's
    /// time, release and dose), where zero biases leave some units dead
    /// over every episode. Default false.
    pub init_active_at_reset: bool,
    /// Memory: a window of past observations and actions beside the
    /// current observation ([`HistoryConfig`]; default none).
    pub history: HistoryConfig,
    /// Factor on the actor's output layer (weights and biases) at
    /// initialisation: 0 starts the actor at the middle of its output range
    /// for every observation (the base controller itself, in residual
    /// learning: [`crate::surgery::residual`]), as residual branches are
    /// started at zero. In `[0, 1]`; 1 (default) keeps the initialisation.
    #[serde(skip_serializing_if = "is_unit")]
    pub init_output_scale: f64,
    /// Gradient steps that update the critic(s) and the targets only, before
    /// the actor's first step: the critic first learns the starting policy's
    /// values (the "burn-in" of residual policy learning, Silver et al.
    /// 2018), so an actor started at a good controller is not pushed by a
    /// critic of random weights. 0 (default) updates the actor from the
    /// first step.
    #[serde(skip_serializing_if = "is_zero")]
    pub critic_burn_in_steps: u64,
}

/// Whether a factor is exactly 1 (serde: left out of a config when it is).
pub(crate) fn is_unit(x: &f64) -> bool {
    *x == 1.0
}

fn is_zero(n: &u64) -> bool {
    *n == 0
}

/// Pre-activation every first-layer unit has at the reset observation with
/// `init_active_at_reset`.
pub const ACTIVE_MARGIN: f64 = 0.1;

impl Default for DdpgConfig {
    fn default() -> Self {
        Self {
            actor: ActorArch::default(),
            critic: CriticArch::default(),
            actor_adam: AdamConfig::default(),
            critic_adam: AdamConfig::default(),
            gamma: 0.99,
            tau: 0.005,
            batch_size: 64,
            twin_critics: false,
            policy_delay: 1,
            target_noise: 0.0,
            target_noise_clip: 0.5,
            init_active_at_reset: false,
            history: HistoryConfig::default(),
            init_output_scale: 1.0,
            critic_burn_in_steps: 0,
        }
    }
}

impl DdpgConfig {
    /// The TD3 settings of Fujimoto et al. (twin critics, delay 2, target
    /// noise 0.2 clipped at 0.5) on top of `self`.
    pub fn td3(mut self) -> Self {
        self.twin_critics = true;
        self.policy_delay = 2;
        self.target_noise = 0.2;
        self.target_noise_clip = 0.5;
        self
    }
}

/// TD3's target policy smoothing of one target action `a` in `[0, 1]`
/// with a standard normal draw `z`: noise `target_noise * z` clipped at
/// `target_noise_clip`, both given for a `[-1, 1]` action (the published
/// 0.2 and 0.5) and so halved on `[0, 1]`; the result is clamped to `[0, 1]`.
pub fn smoothed_target_action(cfg: &DdpgConfig, a: f64, z: f64) -> f64 {
    // Half the action range: [0, 1] is half as wide as [-1, 1].
    const HALF_RANGE: f64 = 0.5;
    let c = HALF_RANGE * cfg.target_noise_clip;
    (a + (HALF_RANGE * cfg.target_noise * z).clamp(-c, c)).clamp(0.0, 1.0)
}

/// What one gradient step measured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UpdateStats {
    /// Mean squared TD error of the (first) critic before its step.
    pub critic_loss: f64,
    /// `-mean Q(s, pi(s))` before the actor step, when the actor was updated.
    pub actor_loss: Option<f64>,
}

/// A critic with its target copy, optimiser and caches.
#[derive(Clone, Debug)]
pub struct CriticSet {
    /// Learned network.
    pub net: Critic,
    /// Slowly tracking target copy.
    pub target: Critic,
    /// Optimiser state.
    pub adam: Adam,
    cache: CriticCache,
    target_cache: CriticCache,
    grads: Vec<f64>,
}

impl CriticSet {
    fn new<R: Rng>(obs_dim: usize, act_dim: usize, cfg: &DdpgConfig, rng: &mut R) -> Self {
        let net = Critic::with_actions(obs_dim, act_dim, &cfg.critic, rng);
        let n = net.params.len();
        Self {
            target: net.clone(),
            net,
            adam: Adam::new(n, cfg.critic_adam.clone()),
            cache: CriticCache::default(),
            target_cache: CriticCache::default(),
            grads: vec![0.0; n],
        }
    }

    /// One regression step of `Q(obs, act)` towards `y`; returns the loss before it.
    fn regress(&mut self, batch: &Batch, y: &DVector<f64>, dq: &mut DMatrix<f64>) -> f64 {
        self.net.forward(&batch.obs, &batch.act, &mut self.cache);
        let n = y.len() as f64;
        let mut loss = 0.0;
        for (i, (&q, &y)) in self.cache.q().iter().zip(y.iter()).enumerate() {
            let e = q - y;
            loss += e * e / n;
            dq[(i, 0)] = 2.0 * e / n;
        }
        self.net
            .backward(&mut self.cache, dq, Some(&mut self.grads), None);
        self.adam.step(&mut self.net.params, &mut self.grads);
        loss
    }
}

/// The learner: actor, critic(s), their targets and optimisers, and every
/// workspace an update needs (no allocation per update).
#[derive(Clone, Debug)]
pub struct Ddpg {
    /// Hyperparameters.
    pub config: DdpgConfig,
    /// Learned policy.
    pub actor: Actor,
    /// Target policy.
    pub actor_target: Actor,
    /// Actor optimiser state.
    pub actor_adam: Adam,
    /// First critic.
    pub critic: CriticSet,
    /// TD3's second critic (`twin_critics`).
    pub critic2: Option<CriticSet>,
    /// Gradient steps taken.
    pub gradient_steps: u64,
    actor_cache: ActorCache,
    actor_target_cache: ActorCache,
    act_cache: ActorCache,
    act_input: DMatrix<f64>,
    actor_grads: Vec<f64>,
    next_act: DMatrix<f64>,
    y: DVector<f64>,
    dq: DMatrix<f64>,
    da: DMatrix<f64>,
}

impl Ddpg {
    /// A fresh agent for `obs_dim` observation features and one action
    /// (the blade speed), initialised from `rng`.
    pub fn new<R: Rng>(obs_dim: usize, config: DdpgConfig, rng: &mut R) -> Self {
        Self::with_actions(obs_dim, 1, config, rng)
    }

    /// A fresh agent of `act_dim` actions ([`crate::task::Task::action_dim`]:
    /// the speed, then the tilt); one action draws exactly what
    /// [`Ddpg::new`] draws.
    pub fn with_actions<R: Rng>(
        obs_dim: usize,
        act_dim: usize,
        config: DdpgConfig,
        rng: &mut R,
    ) -> Self {
        let mut actor = Actor::with_actions(obs_dim, act_dim, &config.actor, rng);
        if config.init_output_scale != 1.0 {
            // The output layer: the last weight and bias tensors.
            let tensors = actor.tensors().to_vec();
            for t in tensors
                .iter()
                .rev()
                .filter(|t| t.name.ends_with(".weight") || t.name.ends_with(".bias"))
                .take(2)
            {
                for p in &mut actor.params[t.offset..t.offset + t.len()] {
                    *p *= config.init_output_scale;
                }
            }
        }
        let critic = CriticSet::new(obs_dim, act_dim, &config, rng);
        let critic2 = config
            .twin_critics
            .then(|| CriticSet::new(obs_dim, act_dim, &config, rng));
        let n_actor = actor.params.len();
        let b = config.batch_size;
        Self {
            actor_target: actor.clone(),
            actor_adam: Adam::new(n_actor, config.actor_adam.clone()),
            actor,
            critic,
            critic2,
            gradient_steps: 0,
            actor_cache: ActorCache::default(),
            actor_target_cache: ActorCache::default(),
            act_cache: ActorCache::default(),
            act_input: DMatrix::zeros(1, obs_dim),
            actor_grads: vec![0.0; n_actor],
            next_act: DMatrix::zeros(b, act_dim),
            y: DVector::zeros(b),
            dq: DMatrix::zeros(b, 1),
            da: DMatrix::zeros(b, act_dim),
            config,
        }
    }

    /// Raise the first-layer biases of the actor and the critic(s) so every
    /// unit's pre-activation at `features` is at least [`ACTIVE_MARGIN`]
    /// (`init_active_at_reset`); the targets are set to the networks again.
    pub fn activate_at(&mut self, features: &[f64]) {
        fn lift(tensors: &[TensorSpec], params: &mut [f64], o: &[f64]) {
            let w = tensors.iter().find(|t| t.name == "fc1.weight");
            let b = tensors.iter().find(|t| t.name == "fc1.bias");
            let (Some(w), Some(b)) = (w, b) else { return };
            let (out, inp) = (w.shape[0], w.shape[1]);
            for j in 0..out {
                let row = &params[w.offset + j * inp..w.offset + (j + 1) * inp];
                let pre = params[b.offset + j] + row.iter().zip(o).map(|(w, x)| w * x).sum::<f64>();
                if pre < ACTIVE_MARGIN {
                    params[b.offset + j] += ACTIVE_MARGIN - pre;
                }
            }
        }
        let t = self.actor.tensors().to_vec();
        lift(&t, &mut self.actor.params, features);
        self.actor_target.params.clone_from(&self.actor.params);
        for c in std::iter::once(&mut self.critic).chain(self.critic2.as_mut()) {
            let t = c.net.tensors().to_vec();
            lift(&t, &mut c.net.params, features);
            c.target.params.clone_from(&c.net.params);
        }
    }

    /// Action width (1: the speed; 2: the speed and the tilt).
    pub fn act_dim(&self) -> usize {
        self.actor.act_dim()
    }

    /// Greedy normalised action in `[0, 1]` for one observation (the
    /// first, the speed's, of several).
    pub fn act(&mut self, features: &[f64]) -> f64 {
        self.act_all(features)[0]
    }

    /// Every greedy normalised action in `[0, 1]` for one observation, in
    /// order (the speed, then the tilt).
    pub(crate) fn act_all(&mut self, features: &[f64]) -> &[f64] {
        self.act_input.copy_from_slice(features);
        self.actor.forward(&self.act_input, &mut self.act_cache);
        self.act_cache.action().as_slice()
    }

    /// One gradient step on a batch: critic(s), then (every `policy_delay`
    /// steps) actor and soft target update.
    pub fn update<R: Rng>(&mut self, batch: &Batch, rng: &mut R) -> UpdateStats {
        let cfg = &self.config;
        // TD target y = r + gamma * (1 - terminated) * Q'(s', pi'(s')).
        self.actor_target
            .forward(&batch.next_obs, &mut self.actor_target_cache);
        self.next_act.copy_from(self.actor_target_cache.action());
        if cfg.target_noise > 0.0 {
            // TD3: target policy smoothing.
            for a in self.next_act.iter_mut() {
                let z: f64 = rng.sample(StandardNormal);
                *a = smoothed_target_action(cfg, *a, z);
            }
        }
        let c1 = &mut self.critic;
        c1.target
            .forward(&batch.next_obs, &self.next_act, &mut c1.target_cache);
        self.y.copy_from(c1.target_cache.q());
        if let Some(c2) = self.critic2.as_mut() {
            // TD3: clipped double Q.
            c2.target
                .forward(&batch.next_obs, &self.next_act, &mut c2.target_cache);
            self.y
                .zip_apply(c2.target_cache.q(), |y, q2| *y = y.min(q2));
        }
        for ((y, &r), &m) in self
            .y
            .iter_mut()
            .zip(batch.reward.iter())
            .zip(batch.not_terminated.iter())
        {
            *y = r + cfg.gamma * m * *y;
        }

        // Critic regression.
        let critic_loss = self.critic.regress(batch, &self.y, &mut self.dq);
        if let Some(c2) = self.critic2.as_mut() {
            // TD3: the twin regresses to the same target.
            c2.regress(batch, &self.y, &mut self.dq);
        }
        self.gradient_steps += 1;

        // Actor ascent on Q(s, pi(s)) and soft target update.
        let mut actor_loss = None;
        if self
            .gradient_steps
            .is_multiple_of(cfg.policy_delay.max(1) as u64)
        {
            if self.gradient_steps > cfg.critic_burn_in_steps {
                self.actor.forward(&batch.obs, &mut self.actor_cache);
                let c1 = &mut self.critic;
                c1.net
                    .forward(&batch.obs, self.actor_cache.action(), &mut c1.cache);
                let n = batch.len() as f64;
                actor_loss = Some(-c1.cache.q().sum() / n);
                self.dq.fill(-1.0 / n);
                c1.net
                    .backward(&mut c1.cache, &self.dq, None, Some(&mut self.da));
                self.actor
                    .backward(&mut self.actor_cache, &self.da, &mut self.actor_grads);
                self.actor_adam
                    .step(&mut self.actor.params, &mut self.actor_grads);
            }

            let tau = cfg.tau;
            soft_update(&mut self.actor_target.params, &self.actor.params, tau);
            soft_update(&mut self.critic.target.params, &self.critic.net.params, tau);
            if let Some(c2) = self.critic2.as_mut() {
                soft_update(&mut c2.target.params, &c2.net.params, tau);
            }
        }
        UpdateStats {
            critic_loss,
            actor_loss,
        }
    }
}
