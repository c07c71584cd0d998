//! The training loop on the kinematic environment: the tuned `variational`
//! settings reach the Eq. 1 cost, one `goal` agent serves every depth, and
//! a run is a pure function of its seed.

use crate::common;

use neuroretract::agent::Policy;
use neuroretract::control::{rollout, Eq1};
use neuroretract::env::{Env, FixedTarget, KinematicEnv};
use neuroretract::task::Preset;
use neuroretract::train::{train, EpisodeLog, EvalLog, Observer, Quiet, StopReason, TrainConfig};

fn env(preset: Preset) -> KinematicEnv {
    common::kinematic_env(preset)
}

#[test]
fn variational_agent_beats_the_eq1_cost() {
    // Eq. 1 is the continuous-time optimum; sampled at Ts the dynamic
    // programme's optimum is 0.9979 x J_eq1. The preset trains until a
    // greedy evaluation reaches 0.999 (seed 0: 0.9984 after 26,000 steps).
    let mut env = env(Preset::Variational);
    let cfg = TrainConfig::preset(Preset::Variational);
    let out = train(&mut env, &cfg, 0, None, &mut Quiet);
    let eval = out.summary.eval.clone().expect("an evaluation ran");
    println!("{}", serde_json::to_string(&out.summary).unwrap());
    assert!(eval.success, "greedy policy succeeds: {eval:?}");
    assert!(eval.j_ratio <= 0.999, "J/J_eq1 = {}", eval.j_ratio);
    assert_eq!(
        out.summary.stopped_by,
        neuroretract::train::StopReason::EvalJRatio
    );
    // The kept agent, re-run from scratch, gives the same figure.
    let task = env.task().clone();
    let mut policy = Policy::new(out.kept().actor.clone(), env.task());
    let r = rollout(&mut env, &mut policy, 0);
    let e = rollout(&mut env, &mut Eq1::for_task(&task), 0);
    assert!(r.success);
    assert!((r.j / e.j - eval.j_ratio).abs() < 1e-12);
}

#[test]
fn one_goal_agent_serves_every_depth() {
    let mut env = env(Preset::Goal);
    let cfg = TrainConfig::preset(Preset::Goal);
    let out = train(&mut env, &cfg, 0, None, &mut Quiet);
    println!("{}", serde_json::to_string(&out.summary).unwrap());
    let task = env.task().clone();
    let mut policy = Policy::new(out.kept().actor.clone(), env.task());
    let mut ratios = Vec::new();
    for x_d in [0.005, 0.0075, 0.010, 0.0125, 0.015] {
        let r = rollout_at(&mut env, &mut policy, x_d);
        let e = rollout_at(&mut env, &mut Eq1::for_task(&task), x_d);
        println!(
            "x_d {:.1} mm: J/J_eq1 {:.4} success {}",
            x_d * 1e3,
            r.j / e.j,
            r.success
        );
        assert!(r.success, "x_d = {x_d}: {:?}", r.termination);
        ratios.push(r.j / e.j);
    }
    let mean = ratios.iter().sum::<f64>() / ratios.len() as f64;
    assert!(mean <= 1.03, "mean J/J_eq1 {mean}: {ratios:?}");
}

/// A rollout at a fixed target on an environment that draws its target.
fn rollout_at(
    env: &mut KinematicEnv,
    c: &mut dyn neuroretract::control::Controller,
    x_d: f64,
) -> neuroretract::control::Rollout {
    rollout(&mut FixedTarget::new(env, x_d), c, 0)
}

#[derive(Default)]
struct Log {
    episodes: Vec<EpisodeLog>,
    evals: Vec<EvalLog>,
}

impl Observer for Log {
    fn on_episode(&mut self, log: &EpisodeLog) {
        let mut log = log.clone();
        log.wall_s = 0.0;
        self.episodes.push(log);
    }
    fn on_eval(&mut self, log: &EvalLog) {
        let mut log = log.clone();
        log.wall_s = 0.0;
        self.evals.push(log);
    }
}

#[test]
fn same_seed_gives_bit_identical_weights_and_curves() {
    let cfg = TrainConfig {
        max_episodes: 12,
        warmup_steps: 300,
        eval_every_episodes: 4,
        stop_eval_j_ratio: None,
        ..TrainConfig::preset(Preset::Variational)
    };
    let run = |seed| {
        let mut log = Log::default();
        let out = train(&mut env(Preset::Variational), &cfg, seed, None, &mut log);
        assert_eq!(out.summary.stopped_by, StopReason::MaxEpisodes);
        (
            out.last.actor.params.clone(),
            out.last.critic.net.params.clone(),
            log,
        )
    };
    let (a1, c1, l1) = run(7);
    let (a2, c2, l2) = run(7);
    let (a3, _, _) = run(8);
    assert_eq!(a1, a2, "actor weights");
    assert_eq!(c1, c2, "critic weights");
    assert_eq!(l1.episodes, l2.episodes, "episode curve");
    assert_eq!(l1.evals, l2.evals, "evaluation curve");
    assert_ne!(a1, a3, "another seed trains another agent");
}

#[test]
fn paper_setup_keeps_an_agent_that_ends_within_the_seeds_window() {
    // The seed's setup to the letter (Eq. 6, Algorithm 4, Table 3 criteria,
    // OU noise), cut at 2500 episodes (seed 0's first successful greedy
    // evaluation is at episode 1939): the kept agent (best greedy
    // evaluation) ends in [x_d, x_d + dx].
    let mut env = env(Preset::Paper);
    let cfg = TrainConfig {
        max_episodes: 2500,
        ..TrainConfig::preset(Preset::Paper)
    };
    let out = train(&mut env, &cfg, 0, None, &mut Quiet);
    let eval = out.summary.eval.clone().expect("a successful evaluation");
    let task = env.task().clone();
    let x_d = task.target.nominal_m();
    println!("paper: {eval:?}");
    assert!(eval.x_end >= x_d && eval.x_end <= x_d + task.overshoot_tolerance_m);
    // Table 3's save threshold is out of reach (see tests/task.rs).
    assert!(out.summary.saved_episode_reward.is_none());
    assert!(out.summary.best_episode_reward < -1.0 + 1e-9);
}
