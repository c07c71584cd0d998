//! Central finite-difference checks of every hand-written backward pass:
//! the fully connected layer, the ReLU, both actor outputs, the whole actor
//! and the whole critic (w.r.t. its parameters and its action input, which
//! the actor update uses).

// Finite differences perturb parameter `i` in place while reading gradient `i`.
#![allow(clippy::needless_range_loop)]

use nalgebra::DMatrix;
use neuroretract::agent::{
    Actor, ActorArch, ActorCache, ActorOutput, Critic, CriticArch, CriticCache, Linear,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const H: f64 = 1e-6;

fn random_matrix(rng: &mut ChaCha8Rng, r: usize, c: usize, lo: f64, hi: f64) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |_, _| rng.random_range(lo..hi))
}

fn assert_close(analytic: f64, numeric: f64, what: &str) {
    let err = (analytic - numeric).abs();
    assert!(
        err <= 1e-6 * (1.0 + analytic.abs().max(numeric.abs())),
        "{what}: analytic {analytic} vs numeric {numeric}"
    );
}

/// Central difference of `f` w.r.t. `x[i]`.
fn numeric<F: FnMut(&[f64]) -> f64>(x: &mut [f64], i: usize, mut f: F) -> f64 {
    let x0 = x[i];
    x[i] = x0 + H;
    let fp = f(x);
    x[i] = x0 - H;
    let fm = f(x);
    x[i] = x0;
    (fp - fm) / (2.0 * H)
}

#[test]
fn linear_layer_gradients_match_finite_differences() {
    check_linear(7, 4, 3, 1);
}

#[test]
fn wide_linear_layer_gradients_match_finite_differences_on_the_packed_kernel() {
    // 16 or more inputs and outputs go through the packed gemm path.
    const _: () = assert!(24 >= Linear::PACKED_MIN && 20 >= Linear::PACKED_MIN);
    check_linear(9, 24, 20, 11);
}

fn check_linear(b: usize, n_in: usize, n_out: usize, seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let layer = Linear {
        n_in,
        n_out,
        w_off: 0,
        b_off: n_in * n_out,
    };
    let mut p: Vec<f64> = (0..n_in * n_out + n_out)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    let mut x = random_matrix(&mut rng, b, n_in, -1.0, 1.0);
    let c = random_matrix(&mut rng, b, n_out, -1.0, 1.0);
    let loss = |p: &[f64], x: &DMatrix<f64>| {
        let mut z = DMatrix::zeros(b, n_out);
        layer.forward(p, x, &mut z);
        z.component_mul(&c).sum()
    };
    let mut g = vec![0.0; p.len()];
    layer.backward_params(&mut g, &x, &c);
    let mut dx = DMatrix::zeros(b, n_in);
    layer.backward_input(&p, &c, &mut dx);
    for i in 0..p.len() {
        let xc = x.clone();
        assert_close(
            g[i],
            numeric(&mut p, i, |p| loss(p, &xc)),
            &format!("param {i}"),
        );
    }
    for i in 0..b * n_in {
        let pc = p.clone();
        let xs = x.as_mut_slice();
        let fd = numeric(xs, i, |xs| {
            loss(&pc, &DMatrix::from_column_slice(b, n_in, xs))
        });
        assert_close(dx.as_slice()[i], fd, &format!("input {i}"));
    }
}

fn check_actor(output: ActorOutput, hidden: Vec<usize>, seed: u64) {
    check_actor_of(output, hidden, 1, seed);
}

fn check_actor_of(output: ActorOutput, hidden: Vec<usize>, act_dim: usize, seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let arch = ActorArch { hidden, output };
    let mut actor = Actor::with_actions(3, act_dim, &arch, &mut rng);
    let b = 16;
    let x = random_matrix(&mut rng, b, 3, 0.0, 1.5);
    let c = random_matrix(&mut rng, b, act_dim, -1.0, 1.0);
    let mut cache = ActorCache::default();
    actor.forward(&x, &mut cache);
    let live = cache
        .action()
        .iter()
        .filter(|&&a| a > 0.0 && a < 1.0)
        .count();
    assert!(
        live > b * act_dim / 4,
        "too few unsaturated outputs ({live}) for a meaningful check"
    );
    let mut g = vec![0.0; actor.params.len()];
    actor.backward(&mut cache, &c, &mut g);
    let mut params = actor.params.clone();
    for i in 0..params.len() {
        let fd = numeric(&mut params, i, |p| {
            actor.params.copy_from_slice(p);
            let mut cache = ActorCache::default();
            actor.forward(&x, &mut cache);
            cache.action().component_mul(&c).sum()
        });
        assert_close(g[i], fd, &format!("{output:?} actor param {i}"));
    }
}

#[test]
fn actor_relu_clamp_gradients_match_finite_differences() {
    check_actor(ActorOutput::ReluClamp, vec![10, 10, 10], 2);
}

#[test]
fn actor_tanh_scaled_gradients_match_finite_differences() {
    check_actor(ActorOutput::TanhScaled, vec![16, 8], 3);
}

#[test]
fn wide_actor_gradients_match_finite_differences_on_the_packed_kernel() {
    // The tuned 32-32 actor: its 32 x 32 layer is packed.
    check_actor(ActorOutput::TanhScaled, vec![32, 32], 5);
}

#[test]
fn actor_of_two_actions_gradients_match_finite_differences() {
    // The speed and the tilt: both outputs' gradients, both squashings.
    check_actor_of(ActorOutput::ReluClamp, vec![10, 10, 10], 2, 7);
    check_actor_of(ActorOutput::TanhScaled, vec![16, 8], 2, 8);
}

#[test]
fn one_action_is_the_one_output_network_bit_for_bit() {
    // Widening the action must not move a one-action agent's draws.
    let arch = ActorArch::default();
    let a = Actor::new(5, &arch, &mut ChaCha8Rng::seed_from_u64(9));
    let b = Actor::with_actions(5, 1, &arch, &mut ChaCha8Rng::seed_from_u64(9));
    assert_eq!(a, b);
    let c = Critic::new(
        5,
        &CriticArch { hidden: 10 },
        &mut ChaCha8Rng::seed_from_u64(9),
    );
    let d = Critic::with_actions(
        5,
        1,
        &CriticArch { hidden: 10 },
        &mut ChaCha8Rng::seed_from_u64(9),
    );
    assert_eq!(c, d);
    let two = Actor::with_actions(5, 2, &arch, &mut ChaCha8Rng::seed_from_u64(9));
    assert_eq!(two.act_dim(), 2);
    assert_eq!(two.params.len(), a.params.len() + 10 + 1);
}

#[test]
fn critic_gradients_match_finite_differences_for_params_and_action() {
    check_critic(10, 4);
}

#[test]
fn critic_of_two_actions_gradients_match_finite_differences() {
    check_critic_of(10, 2, 10);
}

#[test]
fn wide_critic_gradients_match_finite_differences_on_the_packed_kernel() {
    // The tuned critic: its 32 x 32 layers are packed.
    check_critic(32, 6);
}

fn check_critic(hidden: usize, seed: u64) {
    check_critic_of(hidden, 1, seed);
}

fn check_critic_of(hidden: usize, act_dim: usize, seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut critic = Critic::with_actions(2, act_dim, &CriticArch { hidden }, &mut rng);
    let b = 16;
    let obs = random_matrix(&mut rng, b, 2, 0.0, 1.5);
    let mut act = random_matrix(&mut rng, b, act_dim, 0.0, 1.0);
    let c = random_matrix(&mut rng, b, 1, -1.0, 1.0);
    let mut cache = CriticCache::default();
    critic.forward(&obs, &act, &mut cache);
    let mut g = vec![0.0; critic.params.len()];
    let mut da = DMatrix::zeros(b, act_dim);
    critic.backward(&mut cache, &c, Some(&mut g), Some(&mut da));

    // The action-only path must give the same dQ/da as the full backward pass.
    let mut da_only = DMatrix::zeros(b, act_dim);
    critic.backward(&mut cache, &c, None, Some(&mut da_only));
    assert_eq!(da, da_only);

    let mut params = critic.params.clone();
    for i in 0..params.len() {
        let fd = numeric(&mut params, i, |p| {
            critic.params.copy_from_slice(p);
            let mut cache = CriticCache::default();
            critic.forward(&obs, &act, &mut cache);
            cache.q().component_mul(&c).sum()
        });
        assert_close(g[i], fd, &format!("critic param {i}"));
    }
    critic.params.copy_from_slice(&params);
    for i in 0..b * act_dim {
        let fd = numeric(act.as_mut_slice(), i, |a| {
            let mut cache = CriticCache::default();
            critic.forward(&obs, &DMatrix::from_column_slice(b, act_dim, a), &mut cache);
            cache.q().component_mul(&c).sum()
        });
        assert_close(da.as_slice()[i], fd, &format!("critic action input {i}"));
    }
}
