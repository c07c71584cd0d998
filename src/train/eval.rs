//! Greedy evaluation on the true cost `J` beside Eq. 1, as the loop and
//! `eval` run it.

use super::{EvalLog, TrainConfig};
use crate::agent::{Ddpg, Policy};
use crate::control::{rollout, Eq1};
use crate::env::{Env, FixedTarget};

/// The evaluation episodes of `controller`: for each seed in `0..seeds`
/// (the tissue draw and sensor noise of a randomised environment), one
/// episode per target in `targets_m`, or one of the task's own target draw
/// when there are none.
pub(super) fn eval_rollouts<E: Env + ?Sized>(
    env: &mut E,
    controller: &mut dyn crate::control::Controller,
    targets_m: &[f64],
    seeds: u64,
) -> Vec<crate::control::Rollout> {
    let mut runs = Vec::new();
    for seed in 0..seeds.max(1) {
        if targets_m.is_empty() {
            runs.push(rollout(env, controller, seed));
        }
        for &x_d in targets_m {
            runs.push(rollout(
                &mut FixedTarget::new(&mut *env, x_d),
                controller,
                seed,
            ));
        }
    }
    runs
}

/// The Eq. 1 law's rollouts on the evaluation episodes. Every reset
/// rebuilds the environment from its seed, so they are the same at every
/// evaluation of a run: compute them once.
pub fn eq1_reference<E: Env + ?Sized>(
    env: &mut E,
    targets_m: &[f64],
    seeds: u64,
) -> Vec<crate::control::Rollout> {
    let mut eq1 = Eq1::for_task(env.task());
    eval_rollouts(env, &mut eq1, targets_m, seeds)
}

/// Greedy evaluation of `agent` on `targets_m` (or the task's own draw),
/// seeds `0..seeds`, against Eq. 1 on the same episodes.
pub fn evaluate<E: Env + ?Sized>(
    env: &mut E,
    agent: &Ddpg,
    targets_m: &[f64],
    seeds: u64,
) -> (f64, f64, f64, bool, f64) {
    let reference = eq1_reference(env, targets_m, seeds);
    evaluate_against(env, agent, targets_m, seeds, &reference, false)
}

/// [`evaluate`] with the Eq. 1 rollouts of [`eq1_reference`] given.
pub fn evaluate_against<E: Env + ?Sized>(
    env: &mut E,
    agent: &Ddpg,
    targets_m: &[f64],
    seeds: u64,
    eq1: &[crate::control::Rollout],
    ratio_of_means: bool,
) -> (f64, f64, f64, bool, f64) {
    let mut policy = Policy::of(agent, env.task());
    let runs = eval_rollouts(env, &mut policy, targets_m, seeds);
    let n = runs.len() as f64;
    let j = runs.iter().map(|r| r.j).sum::<f64>() / n;
    let j_eq1 = eq1.iter().map(|e| e.j).sum::<f64>() / n;
    let ratio = if ratio_of_means {
        j / j_eq1
    } else {
        runs.iter().zip(eq1).map(|(r, e)| r.j / e.j).sum::<f64>() / n
    };
    let success = runs.iter().all(|r| r.success);
    (j, j_eq1, ratio, success, runs[0].x_end_m)
}

/// A greedy evaluation of `agent` on the run's evaluation episodes as the
/// log records it (wall time 0: the caller's clock), `best` as `is_best`
/// judges its success and `J/J_eq1`.
pub(super) fn eval_log<E: Env + ?Sized>(
    env: &mut E,
    cfg: &TrainConfig,
    agent: &Ddpg,
    eq1: &[crate::control::Rollout],
    episode: usize,
    env_steps: u64,
    is_best: impl Fn(bool, f64) -> bool,
) -> EvalLog {
    let (j, j_eq1, j_ratio, success, x_end) = evaluate_against(
        env,
        agent,
        &cfg.eval_targets_m,
        cfg.eval_seeds,
        eq1,
        cfg.eval_ratio_of_means,
    );
    EvalLog {
        episode,
        env_steps,
        j,
        j_eq1,
        j_ratio,
        success,
        x_end,
        wall_s: 0.0,
        best: is_best(success, j_ratio),
    }
}
