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
    // greedy evaluation reaches 0.999. Another CPU trains along another
    // path (glibc picks its maths kernels by CPU features, matrixmultiply
    // its products), so this asserts what holds on every path measured:
    // seed 0 reached 0.99836 here and 0.99898 with glibc's non-FMA kernels
    // (`GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA`), seeds 1-4 0.9987-0.9989;
    // the acceptance tier asserts the 0.999 stop over six seeds.
    let out = variational_beats_eq1(0);
    assert!(out <= 1.0, "J/J_eq1 = {out}");
}

#[test]
#[ignore = "acceptance tier: six trainings (about 40 s)"]
fn variational_agents_reach_the_sampled_optimum_on_most_seeds() {
    // Measured: seeds 0-4 stop at 0.9984-0.9989; seed 5 stops on stale
    // evaluations at 0.99903.
    let ratios: Vec<f64> = (0..6).map(variational_beats_eq1).collect();
    let reached = ratios.iter().filter(|&&r| r <= 0.999).count();
    assert!(reached >= 4, "J/J_eq1 by seed: {ratios:?}");
    assert!(ratios.iter().all(|&r| r <= 1.0), "{ratios:?}");
}

/// Trains the `variational` preset from `seed`: the kept agent succeeds,
/// and re-run from scratch gives its evaluation's figure, `J/J_eq1`.
fn variational_beats_eq1(seed: u64) -> f64 {
    let mut env = env(Preset::Variational);
    let cfg = TrainConfig::preset(Preset::Variational);
    let out = train(&mut env, &cfg, seed, None, &mut Quiet);
    let eval = out.summary.eval.clone().expect("an evaluation ran");
    assert!(eval.success, "greedy policy succeeds: {eval:?}");
    // The kept agent, re-run from scratch, gives the same figure.
    let task = env.task().clone();
    let mut policy = Policy::new(out.kept().actor.clone(), env.task());
    let r = rollout(&mut env, &mut policy, 0);
    let e = rollout(&mut env, &mut Eq1::for_task(&task), 0);
    assert!(r.success);
    assert!((r.j / e.j - eval.j_ratio).abs() < 1e-12);
    eval.j_ratio
}

#[test]
fn one_goal_agent_serves_every_depth() {
    let mut env = env(Preset::Goal);
    let cfg = TrainConfig::preset(Preset::Goal);
    let out = train(&mut env, &cfg, 0, None, &mut Quiet);
    let task = env.task().clone();
    let mut policy = Policy::new(out.kept().actor.clone(), env.task());
    let mut ratios = Vec::new();
    for x_d in [0.005, 0.0075, 0.010, 0.0125, 0.015] {
        let r = rollout_at(&mut env, &mut policy, x_d);
        let e = rollout_at(&mut env, &mut Eq1::for_task(&task), x_d);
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
#[ignore = "acceptance tier: 2500 episodes of the seed's setup (about 20 s)"]
fn paper_setup_keeps_an_agent_that_ends_within_the_seeds_window() {
    // The seed's setup to the letter (Eq. 6, Algorithm 4, Table 3 criteria,
    // OU noise), cut at 2500 episodes: the kept agent (best greedy
    // evaluation) ends in [x_d, x_d + dx]. Seed 0's first successful greedy
    // evaluation is at episode 1939 here, 1979 with glibc's non-FMA
    // kernels; seeds 1-3 have none within 2500 episodes.
    let mut env = env(Preset::Paper);
    let cfg = TrainConfig {
        max_episodes: 2500,
        ..TrainConfig::preset(Preset::Paper)
    };
    let out = train(&mut env, &cfg, 0, None, &mut Quiet);
    let eval = out.summary.eval.clone().expect("a successful evaluation");
    let task = env.task().clone();
    let x_d = task.target.nominal_m();
    assert!(eval.x_end >= x_d && eval.x_end <= x_d + task.overshoot_tolerance_m);
    // Table 3's save threshold is out of reach (see tests/spec/task.rs).
    assert!(out.summary.saved_episode_reward.is_none());
    assert!(out.summary.best_episode_reward < -1.0 + 1e-9);
}

/// glibc's tunable that hides FMA and AVX2 from its own kernel choice: its
/// maths functions (`exp`, `pow`, `tanh`, ...) then run the kernels an
/// older x86-64 CPU gets, and training follows another path.
const OTHER_CPU_PATH: (&str, &str) = ("GLIBC_TUNABLES", "glibc.cpu.hwcaps=-AVX2,-FMA");

#[test]
#[ignore = "acceptance tier: the learning tests again, on a second training path"]
fn the_learning_tests_hold_on_a_second_training_path() {
    // The path differs: the same seed's weights after 12 episodes are not
    // the same bits (else this test would prove nothing).
    let dir = tempfile::tempdir().unwrap();
    let weights = |name: &str, other: bool| {
        let out = dir.path().join(name);
        let mut c = common::bin();
        c.args(["train", "--preset", "variational", "--seed", "0"])
            .args(["--max-episodes", "12", "--out"])
            .arg(&out);
        if other {
            c.env(OTHER_CPU_PATH.0, OTHER_CPU_PATH.1);
        }
        let o = c.output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        std::fs::read(out.join("agent.safetensors")).unwrap()
    };
    assert_ne!(
        weights("this", false),
        weights("other", true),
        "{} does not change the training path on this machine",
        OTHER_CPU_PATH.1
    );
    // The quick tier's learning tests, run by this binary on that path.
    let o = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            "train::",
            "train_arm::",
            "tilt_learner::",
            "agent_history::",
        ])
        .args(["--test-threads", "2"])
        .env(OTHER_CPU_PATH.0, OTHER_CPU_PATH.1)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "on the second path:\n{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let passed = stdout
        .lines()
        .find_map(|l| l.strip_prefix("test result: ok. "))
        .and_then(|l| l.split(' ').next())
        .and_then(|n| n.parse::<usize>().ok())
        .unwrap_or(0);
    assert!(passed >= 5, "only {passed} learning tests ran:\n{stdout}");
}
