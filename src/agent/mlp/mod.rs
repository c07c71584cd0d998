//! Actor and critic networks with hand-written, batched forward and backward
//! passes on nalgebra.
//!
//! Layout: a batch is a `B x features` matrix (one row per sample, column
//! major), so a layer is one `gemm` per batch: `Z = X Wt + 1 b^T`. Every
//! network keeps all its parameters in one flat vector (Adam, the soft target
//! update and the checkpoint each become one loop); a layer's weight is stored
//! as the column-major `in x out` matrix `Wt`, whose bytes are exactly the
//! row-major `[out, in]` tensor PyTorch calls `weight`.
//!
//! Every network, optimiser and replay buffer is `f64`: measured against
//! `f32` on the throughput bench (`benches/train_throughput.rs`), the
//! networks are too small for the wider SIMD lanes to pay, and `f64` keeps
//! the finite-difference gradient checks exact to 1e-7.

use nalgebra::DMatrix;
use rand::Rng;
use serde::{Deserialize, Serialize};

mod layer;

use layer::{ensure, relu, relu_backward, Init, OUTPUT_INIT};
pub use layer::{Linear, TensorSpec};

/// How the actor maps its last layer to a normalised action in `[0, 1]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActorOutput {
    /// The seed's ReLU output, clamped to 1 (= `v_max`): zero gradient when
    /// saturated at either end.
    ReluClamp,
    /// `(tanh(z) + 1) / 2`: smooth, never exactly 0 or 1.
    TanhScaled,
}

impl ActorOutput {
    /// Name used in checkpoint metadata.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::ReluClamp => "relu_clamp",
            Self::TanhScaled => "tanh_scaled",
        }
    }
}

/// Actor topology.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActorArch {
    /// Hidden layer widths, each followed by a ReLU. Default (the seed's): `[10, 10, 10]`.
    pub hidden: Vec<usize>,
    /// Output squashing. Default (the seed's): `relu_clamp`.
    pub output: ActorOutput,
}

impl Default for ActorArch {
    fn default() -> Self {
        Self {
            hidden: vec![10, 10, 10],
            output: ActorOutput::ReluClamp,
        }
    }
}

/// Critic topology: observation path `obs -> h -> ReLU -> h`, action path
/// `act_dim -> h`, their sum, ReLU, `h`, ReLU, `1` (the seed's shape, width `h`).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CriticArch {
    /// Width `h` of every hidden layer. Default (the seed's): 10.
    pub hidden: usize,
}

impl Default for CriticArch {
    fn default() -> Self {
        Self { hidden: 10 }
    }
}

/// Forward activations and backward scratch of an actor for one batch size.
#[derive(Clone, Debug, Default)]
pub struct ActorCache {
    /// Input copy (`B x obs_dim`).
    x: DMatrix<f64>,
    /// Post-activation output of every layer; the last is the action (`B x act_dim`).
    h: Vec<DMatrix<f64>>,
    /// Gradient scratch, one per layer output.
    dh: Vec<DMatrix<f64>>,
}

impl ActorCache {
    /// The actions of the last forward pass (`B x act_dim`).
    pub fn action(&self) -> &DMatrix<f64> {
        self.h.last().expect("actor has an output layer")
    }
}

/// The policy network: observation features -> normalised action in `[0, 1]`.
#[derive(Clone, Debug, PartialEq)]
pub struct Actor {
    arch: ActorArch,
    obs_dim: usize,
    act_dim: usize,
    layers: Vec<Linear>,
    tensors: Vec<TensorSpec>,
    /// All parameters, flat (see the module doc for the layout).
    pub params: Vec<f64>,
}

impl Actor {
    /// A freshly initialised actor (He before ReLUs, uniform +-3e-3 at the
    /// output; zero biases except the `relu_clamp` output's, 0.5, so the
    /// policy starts mid-range with a live output unit).
    pub fn new<R: Rng>(obs_dim: usize, arch: &ActorArch, rng: &mut R) -> Self {
        Self::with_actions(obs_dim, 1, arch, rng)
    }

    /// A freshly initialised actor with `act_dim` outputs (the blade speed,
    /// then the tilt on a task with the tilt control), initialised as
    /// [`Actor::new`]; one output draws exactly what [`Actor::new`] draws.
    pub fn with_actions<R: Rng>(
        obs_dim: usize,
        act_dim: usize,
        arch: &ActorArch,
        rng: &mut R,
    ) -> Self {
        let mut tensors = Vec::new();
        let mut len = 0;
        let mut layers = Vec::new();
        let mut n_in = obs_dim;
        for (i, &w) in arch.hidden.iter().enumerate() {
            layers.push(Linear::push(
                &mut tensors,
                &mut len,
                &format!("fc{}", i + 1),
                n_in,
                w,
            ));
            n_in = w;
        }
        layers.push(Linear::push(&mut tensors, &mut len, "act1", n_in, act_dim));
        let mut params = vec![0.0; len];
        let n = layers.len();
        for (i, l) in layers.iter().enumerate() {
            if i + 1 < n {
                l.init(&mut params, Init::He, 0.0, rng);
            } else {
                let bias = match arch.output {
                    ActorOutput::ReluClamp => 0.5,
                    ActorOutput::TanhScaled => 0.0,
                };
                l.init(&mut params, Init::Uniform(OUTPUT_INIT), bias, rng);
            }
        }
        Self {
            arch: arch.clone(),
            obs_dim,
            act_dim,
            layers,
            tensors,
            params,
        }
    }

    /// Topology.
    pub fn arch(&self) -> &ActorArch {
        &self.arch
    }

    /// Observation width.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Action width (1: the speed; 2: the speed and the tilt).
    pub fn act_dim(&self) -> usize {
        self.act_dim
    }

    /// Named tensors of the flat parameter vector.
    pub fn tensors(&self) -> &[TensorSpec] {
        &self.tensors
    }

    /// Batched forward pass; the actions are `cache.action()`.
    pub fn forward(&self, x: &DMatrix<f64>, cache: &mut ActorCache) {
        let b = x.nrows();
        let n = self.layers.len();
        if cache.h.len() != n {
            cache.h = vec![DMatrix::zeros(0, 0); n];
            cache.dh = vec![DMatrix::zeros(0, 0); n];
        }
        ensure(&mut cache.x, b, self.obs_dim);
        cache.x.copy_from(x);
        for (i, l) in self.layers.iter().enumerate() {
            let (prev, rest) = cache.h.split_at_mut(i);
            let input = if i == 0 { &cache.x } else { &prev[i - 1] };
            let z = &mut rest[0];
            ensure(z, b, l.n_out);
            l.forward(&self.params, input, z);
            if i + 1 < n {
                relu(z);
            } else {
                match self.arch.output {
                    ActorOutput::ReluClamp => z.apply(|v| *v = v.clamp(0.0, 1.0)),
                    ActorOutput::TanhScaled => z.apply(|v| *v = 0.5 * (v.tanh() + 1.0)),
                }
            }
        }
    }

    /// Backward pass from `da = dL/da` (`B x act_dim`) of the last forward pass:
    /// writes `dL/dparams` into `grads` (same layout as `params`).
    pub fn backward(&self, cache: &mut ActorCache, da: &DMatrix<f64>, grads: &mut [f64]) {
        let n = self.layers.len();
        let b = da.nrows();
        {
            let a = &cache.h[n - 1];
            let dz = &mut cache.dh[n - 1];
            ensure(dz, b, self.act_dim);
            match self.arch.output {
                ActorOutput::ReluClamp => dz.zip_zip_apply(da, a, |d, g, a| {
                    *d = if a > 0.0 && a < 1.0 { g } else { 0.0 }
                }),
                ActorOutput::TanhScaled => {
                    dz.zip_zip_apply(da, a, |d, g, a| *d = g * 2.0 * a * (1.0 - a))
                }
            }
        }
        for i in (0..n).rev() {
            let l = &self.layers[i];
            let input = if i == 0 { &cache.x } else { &cache.h[i - 1] };
            l.backward_params(grads, input, &cache.dh[i]);
            if i > 0 {
                let (lo, hi) = cache.dh.split_at_mut(i);
                let dprev = &mut lo[i - 1];
                ensure(dprev, b, l.n_in);
                l.backward_input(&self.params, &hi[0], dprev);
                relu_backward(&cache.h[i - 1], dprev);
            }
        }
    }
}

/// Forward activations and backward scratch of a critic for one batch size.
#[derive(Clone, Debug, Default)]
pub struct CriticCache {
    obs: DMatrix<f64>,
    act: DMatrix<f64>,
    h1: DMatrix<f64>,
    h2: DMatrix<f64>,
    h3: DMatrix<f64>,
    q: DMatrix<f64>,
    dh3: DMatrix<f64>,
    dh2: DMatrix<f64>,
    dh1: DMatrix<f64>,
}

impl CriticCache {
    /// The values of the last forward pass (`B x 1`).
    pub fn q(&self) -> &DMatrix<f64> {
        &self.q
    }
}

/// The action-value network `Q(obs, a)`, the seed's two-path topology.
#[derive(Clone, Debug, PartialEq)]
pub struct Critic {
    arch: CriticArch,
    obs_dim: usize,
    act_dim: usize,
    fc1: Linear,
    fc2: Linear,
    fact: Linear,
    fc3: Linear,
    value: Linear,
    tensors: Vec<TensorSpec>,
    /// All parameters, flat (see the module doc for the layout).
    pub params: Vec<f64>,
}

impl Critic {
    /// A freshly initialised critic (He before ReLUs, uniform +-3e-3 for `value`, zero biases).
    pub fn new<R: Rng>(obs_dim: usize, arch: &CriticArch, rng: &mut R) -> Self {
        Self::with_actions(obs_dim, 1, arch, rng)
    }

    /// A freshly initialised critic of `act_dim` actions, initialised as
    /// [`Critic::new`]; one action draws exactly what [`Critic::new`] draws.
    pub fn with_actions<R: Rng>(
        obs_dim: usize,
        act_dim: usize,
        arch: &CriticArch,
        rng: &mut R,
    ) -> Self {
        let h = arch.hidden;
        let mut tensors = Vec::new();
        let mut len = 0;
        let fc1 = Linear::push(&mut tensors, &mut len, "fc1", obs_dim, h);
        let fc2 = Linear::push(&mut tensors, &mut len, "fc2", h, h);
        let fact = Linear::push(&mut tensors, &mut len, "fact", act_dim, h);
        let fc3 = Linear::push(&mut tensors, &mut len, "fc3", h, h);
        let value = Linear::push(&mut tensors, &mut len, "value", h, 1);
        let mut params = vec![0.0; len];
        for l in [&fc1, &fc2, &fact, &fc3] {
            l.init(&mut params, Init::He, 0.0, rng);
        }
        value.init(&mut params, Init::Uniform(OUTPUT_INIT), 0.0, rng);
        Self {
            arch: arch.clone(),
            obs_dim,
            act_dim,
            fc1,
            fc2,
            fact,
            fc3,
            value,
            tensors,
            params,
        }
    }

    /// Topology.
    pub fn arch(&self) -> &CriticArch {
        &self.arch
    }

    /// Action width.
    pub fn act_dim(&self) -> usize {
        self.act_dim
    }

    /// Observation width.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Named tensors of the flat parameter vector.
    pub fn tensors(&self) -> &[TensorSpec] {
        &self.tensors
    }

    /// Batched forward pass; the values are `cache.q()`.
    pub fn forward(&self, obs: &DMatrix<f64>, act: &DMatrix<f64>, cache: &mut CriticCache) {
        let b = obs.nrows();
        let h = self.arch.hidden;
        let p = &self.params;
        ensure(&mut cache.obs, b, self.obs_dim);
        ensure(&mut cache.act, b, self.act_dim);
        ensure(&mut cache.h1, b, h);
        ensure(&mut cache.h2, b, h);
        ensure(&mut cache.h3, b, h);
        ensure(&mut cache.q, b, 1);
        cache.obs.copy_from(obs);
        cache.act.copy_from(act);
        self.fc1.forward(p, &cache.obs, &mut cache.h1);
        relu(&mut cache.h1);
        self.fc2.forward(p, &cache.h1, &mut cache.h2);
        self.fact.forward_add(p, &cache.act, &mut cache.h2);
        relu(&mut cache.h2);
        self.fc3.forward(p, &cache.h2, &mut cache.h3);
        relu(&mut cache.h3);
        self.value.forward(p, &cache.h3, &mut cache.q);
    }

    /// Backward pass from `dq = dL/dQ` (`B x 1`) of the last forward pass.
    /// Writes `dL/dparams` into `grads` when given and `dL/da` (`B x act_dim`) into
    /// `d_action` when given (the actor update needs only the latter).
    pub fn backward(
        &self,
        cache: &mut CriticCache,
        dq: &DMatrix<f64>,
        mut grads: Option<&mut [f64]>,
        d_action: Option<&mut DMatrix<f64>>,
    ) {
        let b = dq.nrows();
        let h = self.arch.hidden;
        let p = &self.params;
        ensure(&mut cache.dh3, b, h);
        ensure(&mut cache.dh2, b, h);
        ensure(&mut cache.dh1, b, h);
        if let Some(g) = grads.as_deref_mut() {
            self.value.backward_params(g, &cache.h3, dq);
        }
        self.value.backward_input(p, dq, &mut cache.dh3);
        relu_backward(&cache.h3, &mut cache.dh3);
        if let Some(g) = grads.as_deref_mut() {
            self.fc3.backward_params(g, &cache.h2, &cache.dh3);
        }
        self.fc3.backward_input(p, &cache.dh3, &mut cache.dh2);
        relu_backward(&cache.h2, &mut cache.dh2);
        if let Some(da) = d_action {
            ensure(da, b, self.act_dim);
            self.fact.backward_input(p, &cache.dh2, da);
        }
        if let Some(g) = grads {
            self.fact.backward_params(g, &cache.act, &cache.dh2);
            self.fc2.backward_params(g, &cache.h1, &cache.dh2);
            self.fc2.backward_input(p, &cache.dh2, &mut cache.dh1);
            relu_backward(&cache.h1, &mut cache.dh1);
            self.fc1.backward_params(g, &cache.obs, &cache.dh1);
        }
    }
}

/// `target <- tau * source + (1 - tau) * target`, element-wise (Polyak averaging).
pub fn soft_update(target: &mut [f64], source: &[f64], tau: f64) {
    for (t, &s) in target.iter_mut().zip(source) {
        *t += tau * (s - *t);
    }
}
