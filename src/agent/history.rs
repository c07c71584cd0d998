//! Memory for the actor and critic: a window of past observations and
//! actions beside the current observation. On the surgery benchmark the
//! best action depends on what the controller has to infer (how the tissue
//! answered, how long perfusion has been low), which one observation does
//! not show.
//!
//! The networks' input at control step `t` is the current features `o_t`,
//! then, for `j = 1..=steps`, the features and the normalised action of
//! step `t - j * stride`: `[o_t, o_{t-S}, a_{t-S}, o_{t-2S}, a_{t-2S}, ...]`.
//! Before the episode's first step the window holds the reset observation
//! with action 0. An agent that also sets the blade's tilt remembers both
//! its actions: each past sample is the features, then the actions. With `steps = 0` the input is the observation itself, so a
//! memoryless agent trains exactly as before.

use serde::{Deserialize, Serialize};

/// Most past samples a window may hold.
pub const MAX_HISTORY_STEPS: usize = 64;

/// Longest stride of a window, control periods.
pub const MAX_HISTORY_STRIDE: usize = 3600;

/// The shape of the window.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HistoryConfig {
    /// Past samples beside the current observation (0 = memoryless, the
    /// default).
    pub steps: usize,
    /// Control periods between two samples (1 = the last `steps` periods).
    /// Default 1.
    pub stride: usize,
}

impl Default for HistoryConfig {
    fn default() -> Self {
        Self {
            steps: 0,
            stride: 1,
        }
    }
}

impl HistoryConfig {
    /// The networks' input width for `obs_dim` observation features and
    /// one action.
    pub fn input_dim(&self, obs_dim: usize) -> usize {
        self.input_dim_with(obs_dim, 1)
    }

    /// The networks' input width for `obs_dim` observation features and
    /// `act_dim` actions.
    pub fn input_dim_with(&self, obs_dim: usize, act_dim: usize) -> usize {
        obs_dim + self.steps * (obs_dim + act_dim)
    }

    /// The observation width behind an input of `input_dim` features (one
    /// action), if the window's shape fits it.
    pub fn obs_dim_of(&self, input_dim: usize) -> Option<usize> {
        let rest = input_dim.checked_sub(self.steps)?;
        (rest % (self.steps + 1) == 0 && rest > 0).then_some(rest / (self.steps + 1))
    }

    /// How far back the window reaches, control periods.
    pub fn span(&self) -> usize {
        self.steps * self.stride.max(1)
    }
}

/// The running window of one episode.
#[derive(Clone, Debug)]
pub struct History {
    config: HistoryConfig,
    obs_dim: usize,
    act_dim: usize,
    /// The last `span` rows `(features, actions)`, `obs_dim + act_dim`
    /// wide, as a ring; `head` is the next row written.
    ring: Vec<f64>,
    head: usize,
    input: Vec<f64>,
}

impl History {
    /// An empty window of shape `config` over `obs_dim` features and one action.
    pub fn new(config: HistoryConfig, obs_dim: usize) -> Self {
        Self::with_actions(config, obs_dim, 1)
    }

    /// An empty window of shape `config` over `obs_dim` features and
    /// `act_dim` actions.
    pub fn with_actions(config: HistoryConfig, obs_dim: usize, act_dim: usize) -> Self {
        let config = HistoryConfig {
            stride: config.stride.max(1),
            ..config
        };
        Self {
            config,
            obs_dim,
            act_dim,
            ring: vec![0.0; config.span() * (obs_dim + act_dim)],
            head: 0,
            input: vec![0.0; config.input_dim_with(obs_dim, act_dim)],
        }
    }

    /// The window's shape.
    pub fn config(&self) -> HistoryConfig {
        self.config
    }

    /// The networks' input width.
    pub fn input_dim(&self) -> usize {
        self.input.len()
    }

    /// Start an episode at the reset observation's `features`: every past
    /// sample is that observation with action 0.
    pub fn reset(&mut self, features: &[f64]) {
        let w = self.obs_dim + self.act_dim;
        for row in self.ring.chunks_exact_mut(w) {
            row[..self.obs_dim].copy_from_slice(&features[..self.obs_dim]);
            row[self.obs_dim..].fill(0.0);
        }
        self.head = 0;
    }

    /// Remember the step just taken: its observation's `features` and the
    /// normalised action `a` chosen there (of a one-action window).
    pub fn push(&mut self, features: &[f64], a: f64) {
        self.push_actions(features, &[a]);
    }

    /// Remember the step just taken: its observation's `features` and the
    /// normalised actions `a` chosen there, `act_dim` of them.
    pub(crate) fn push_actions(&mut self, features: &[f64], a: &[f64]) {
        let span = self.config.span();
        if span == 0 {
            return;
        }
        let w = self.obs_dim + self.act_dim;
        let row = &mut self.ring[self.head * w..(self.head + 1) * w];
        row[..self.obs_dim].copy_from_slice(&features[..self.obs_dim]);
        row[self.obs_dim..].copy_from_slice(&a[..self.act_dim]);
        self.head = (self.head + 1) % span;
    }

    /// The networks' input with the current observation's `features`.
    pub fn input(&mut self, features: &[f64]) -> &[f64] {
        let d = self.obs_dim;
        self.input[..d].copy_from_slice(&features[..d]);
        let span = self.config.span();
        let w = d + self.act_dim;
        for j in 1..=self.config.steps {
            // The sample `j * stride` steps back: the latest push is one back.
            let row = (self.head + span - j * self.config.stride) % span;
            let at = d + (j - 1) * w;
            self.input[at..at + w].copy_from_slice(&self.ring[row * w..(row + 1) * w]);
        }
        &self.input
    }
}
