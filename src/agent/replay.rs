//! Uniform experience replay: a ring buffer of transitions in flat vectors.

use nalgebra::{DMatrix, DVector};
use rand::Rng;

/// One sampled mini-batch, preallocated once and refilled in place.
#[derive(Clone, Debug)]
pub struct Batch {
    /// Observation features, `B x obs_dim`.
    pub obs: DMatrix<f64>,
    /// Normalised actions in `[0, 1]`, `B x act_dim`.
    pub act: DMatrix<f64>,
    /// Rewards.
    pub reward: DVector<f64>,
    /// Next observation features, `B x obs_dim`.
    pub next_obs: DMatrix<f64>,
    /// The bootstrap weight over `gamma`: `1 - terminated` for a one-step
    /// transition (truncation does not mask), `gamma^(n-1)` (0 if the
    /// episode terminated) for an `n`-step one, so the target is
    /// `r + gamma * m * Q'` either way.
    pub not_terminated: DVector<f64>,
}

impl Batch {
    /// A zeroed batch of `batch_size` transitions of one action.
    pub fn new(batch_size: usize, obs_dim: usize) -> Self {
        Self::with_actions(batch_size, obs_dim, 1)
    }

    /// A zeroed batch of `batch_size` transitions of `act_dim` actions.
    pub fn with_actions(batch_size: usize, obs_dim: usize, act_dim: usize) -> Self {
        Self {
            obs: DMatrix::zeros(batch_size, obs_dim),
            act: DMatrix::zeros(batch_size, act_dim),
            reward: DVector::zeros(batch_size),
            next_obs: DMatrix::zeros(batch_size, obs_dim),
            not_terminated: DVector::zeros(batch_size),
        }
    }

    /// Number of transitions.
    pub fn len(&self) -> usize {
        self.reward.len()
    }

    /// True when the batch holds no transitions.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Ring buffer of `(obs, action, reward, next_obs, terminated)`; the oldest
/// transition is overwritten when full.
#[derive(Clone, Debug)]
pub struct ReplayBuffer {
    capacity: usize,
    obs_dim: usize,
    act_dim: usize,
    len: usize,
    next: usize,
    obs: Vec<f64>,
    act: Vec<f64>,
    reward: Vec<f64>,
    next_obs: Vec<f64>,
    not_terminated: Vec<f64>,
}

/// The first value outside [0, 1] (the range of a stored action and of a
/// bootstrap factor), with its index.
pub(crate) fn first_outside_unit(values: &[f64]) -> Option<(usize, f64)> {
    values
        .iter()
        .copied()
        .enumerate()
        .find(|(_, v)| !(0.0..=1.0).contains(v))
}

impl ReplayBuffer {
    /// An empty buffer holding at most `capacity` transitions of one action.
    pub fn new(capacity: usize, obs_dim: usize) -> Self {
        Self::with_actions(capacity, obs_dim, 1)
    }

    /// An empty buffer holding at most `capacity` transitions of `act_dim`
    /// actions each.
    pub fn with_actions(capacity: usize, obs_dim: usize, act_dim: usize) -> Self {
        assert!(capacity > 0, "replay capacity must be positive");
        assert!(act_dim > 0, "a transition has at least one action");
        Self {
            capacity,
            obs_dim,
            act_dim,
            len: 0,
            next: 0,
            obs: vec![0.0; capacity * obs_dim],
            act: vec![0.0; capacity * act_dim],
            reward: vec![0.0; capacity],
            next_obs: vec![0.0; capacity * obs_dim],
            not_terminated: vec![0.0; capacity],
        }
    }

    /// Transitions stored.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when nothing is stored.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Maximum transitions stored.
    pub(crate) fn capacity(&self) -> usize {
        self.capacity
    }

    /// Observation width.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Actions per transition.
    pub fn act_dim(&self) -> usize {
        self.act_dim
    }

    /// Ring position of the next write.
    pub(crate) fn next_index(&self) -> usize {
        self.next
    }

    /// The stored rows `0..len` of each array `(obs, act, reward, next_obs,
    /// not_terminated)`, observations `len x obs_dim` and actions `len x
    /// act_dim` row major: with the
    /// length and ring position, everything `ReplayBuffer::from_parts`
    /// needs to rebuild this buffer exactly (rows past `len` were never
    /// written).
    pub fn parts(&self) -> [&[f64]; 5] {
        let (n, d) = (self.len, self.obs_dim);
        [
            &self.obs[..n * d],
            &self.act[..n * self.act_dim],
            &self.reward[..n],
            &self.next_obs[..n * d],
            &self.not_terminated[..n],
        ]
    }

    /// The buffer [`ReplayBuffer::parts`] describes, or why the parts do not
    /// fit together (lengths, ring position, capacity).
    pub(crate) fn from_parts(
        capacity: usize,
        obs_dim: usize,
        act_dim: usize,
        next: usize,
        [obs, act, reward, next_obs, not_terminated]: [&[f64]; 5],
    ) -> Result<Self, String> {
        let len = reward.len();
        if act_dim == 0 || act.len() != len * act_dim {
            return Err(format!(
                "{} actions for {len} transitions of {act_dim} actions",
                act.len()
            ));
        }
        if capacity == 0 || len > capacity {
            return Err(format!("{len} transitions for a capacity of {capacity}"));
        }
        if reward.len() != len
            || not_terminated.len() != len
            || obs.len() != len * obs_dim
            || next_obs.len() != len * obs_dim
        {
            return Err(format!(
                "arrays of unequal length for {len} transitions of width {obs_dim}"
            ));
        }
        // The ranges a run can store: actions in [0, 1] (the agent's outputs
        // with their exploration noise, clipped), the bootstrap factor a
        // discount in [0, 1].
        for (name, values) in [("action", act), ("not_terminated", not_terminated)] {
            if let Some((i, v)) = first_outside_unit(values) {
                return Err(format!(
                    "{name} {i} = {v}: outside [0, 1], the range a run stores"
                ));
            }
        }
        // Filling up, the next write is at the end; once full, anywhere.
        if (len < capacity && next != len) || next >= capacity {
            return Err(format!(
                "ring position {next} with {len} of {capacity} transitions"
            ));
        }
        let mut b = Self::with_actions(capacity, obs_dim, act_dim);
        b.obs[..len * obs_dim].copy_from_slice(obs);
        b.next_obs[..len * obs_dim].copy_from_slice(next_obs);
        b.act[..len * act_dim].copy_from_slice(act);
        b.reward[..len].copy_from_slice(reward);
        b.not_terminated[..len].copy_from_slice(not_terminated);
        b.len = len;
        b.next = next;
        Ok(b)
    }

    /// Stores one transition (`action`, `act_dim` long, normalised to `[0, 1]`).
    pub fn push(
        &mut self,
        obs: &[f64],
        action: &[f64],
        reward: f64,
        next_obs: &[f64],
        terminated: bool,
    ) {
        let d = self.obs_dim;
        let i = self.next;
        self.obs[i * d..(i + 1) * d].copy_from_slice(obs);
        self.next_obs[i * d..(i + 1) * d].copy_from_slice(next_obs);
        let m = self.act_dim;
        self.act[i * m..(i + 1) * m].copy_from_slice(action);
        self.reward[i] = reward;
        self.not_terminated[i] = if terminated { 0.0 } else { 1.0 };
        self.next = (i + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }

    /// Stores one transition whose bootstrap weight over `gamma` is
    /// `bootstrap` ([`Batch::not_terminated`]): an `n`-step return
    /// `reward` from `obs` to `next_obs` `n` steps later stores
    /// `gamma^(n-1)`, or 0 if the episode terminated in between.
    pub(crate) fn push_n_step(
        &mut self,
        obs: &[f64],
        action: &[f64],
        reward: f64,
        next_obs: &[f64],
        bootstrap: f64,
    ) {
        self.push(obs, action, reward, next_obs, false);
        let last = (self.next + self.capacity - 1) % self.capacity;
        self.not_terminated[last] = bootstrap;
    }

    /// Fills `batch` with transitions drawn uniformly with replacement.
    /// Panics if the buffer is empty.
    pub fn sample_into<R: Rng>(&self, rng: &mut R, batch: &mut Batch) {
        assert!(self.len > 0, "sampling an empty replay buffer");
        let d = self.obs_dim;
        for row in 0..batch.len() {
            let i = rng.random_range(0..self.len);
            for k in 0..d {
                batch.obs[(row, k)] = self.obs[i * d + k];
                batch.next_obs[(row, k)] = self.next_obs[i * d + k];
            }
            for k in 0..self.act_dim {
                batch.act[(row, k)] = self.act[i * self.act_dim + k];
            }
            batch.reward[row] = self.reward[i];
            batch.not_terminated[row] = self.not_terminated[i];
        }
    }
}

/// `n`-step returns for a replay buffer: the last `n` transitions of an
/// episode wait for their rewards, then enter the buffer as `(s_t, a_t,
/// r_t + gamma r_(t+1) + ... + gamma^(n-1) r_(t+n-1), s_(t+n))` with the
/// bootstrap weight `gamma^(n-1)` (`ReplayBuffer::push_n_step`); at the
/// episode's end the rest enter with the returns they have. Empty after
/// every [`NStepReturns::flush`], so a checkpoint between episodes need not
/// carry it.
#[derive(Clone, Debug)]
pub struct NStepReturns {
    n: usize,
    gamma: f64,
    pending: std::collections::VecDeque<(Vec<f64>, Vec<f64>, f64)>,
}

impl NStepReturns {
    /// Returns over `n` steps (at least 1) discounted by `gamma`.
    pub fn new(n: usize, gamma: f64) -> Self {
        Self {
            n: n.max(1),
            gamma,
            pending: std::collections::VecDeque::with_capacity(n),
        }
    }

    /// Add the transition `(input, a, reward)` whose next input is `next`;
    /// store the oldest pending one once it has its `n` rewards.
    pub fn push(
        &mut self,
        replay: &mut ReplayBuffer,
        input: &[f64],
        a: &[f64],
        reward: f64,
        next: &[f64],
        terminated: bool,
    ) {
        self.pending.push_back((input.to_vec(), a.to_vec(), reward));
        if self.pending.len() >= self.n {
            self.store_oldest(replay, next, terminated);
        }
    }

    /// Store every pending transition with the returns it has, bootstrapped
    /// from `next` unless the episode terminated.
    pub fn flush(&mut self, replay: &mut ReplayBuffer, next: &[f64], terminated: bool) {
        while !self.pending.is_empty() {
            self.store_oldest(replay, next, terminated);
        }
    }

    fn store_oldest(&mut self, replay: &mut ReplayBuffer, next: &[f64], terminated: bool) {
        let (ret, discount) = self
            .pending
            .iter()
            .fold((0.0, 1.0), |(r, d), p| (r + d * p.2, d * self.gamma));
        let bootstrap = if terminated {
            0.0
        } else {
            discount / self.gamma
        };
        let (input, a, _) = self.pending.pop_front().expect("a pending transition");
        replay.push_n_step(&input, &a, ret, next, bootstrap);
    }
}
