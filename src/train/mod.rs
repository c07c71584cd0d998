//! The training loop: collect, store, sample, critic update, actor update,
//! soft target update, log; with the seed's Table 3 options (episodes, steps,
//! averaging window, stop and save criteria) and periodic greedy evaluation
//! on the true cost `J`, keeping the best agent. Everything random is drawn
//! from one seed. Logging and checkpoints stay outside: the loop reports to
//! an [`Observer`].

mod config;
mod eval;
mod observer;
mod outcome;
pub mod reference;
mod state;
pub mod state_file;

pub use config::{PerfusionPenalty, TrainConfig, MAX_HIDDEN_UNITS, MAX_N_STEP};
pub use eval::{eq1_reference, evaluate, evaluate_against};
pub use observer::{EpisodeLog, EvalLog, Observer, Progress, Quiet, TrainingCurve};
pub use outcome::{Outcome, StopReason, Summary};
pub use state::TrainState;

use eval::eval_log;
use std::time::Instant;

use rand::Rng;

use crate::agent::{Batch, Ddpg, History, NStepReturns};
use crate::env::Env;

/// Train a fresh agent (or continue `resume`'s weights, scored first) on
/// `env`, all randomness from `seed`.
pub fn train<E: Env + ?Sized>(
    env: &mut E,
    cfg: &TrainConfig,
    seed: u64,
    resume: Option<Ddpg>,
    observer: &mut dyn Observer,
) -> Outcome {
    let resumed = resume.is_some();
    let m = env.task().action_dim();
    let mut state = TrainState::new(
        cfg.agent.history.input_dim_with(env.obs_dim(), m),
        m,
        cfg,
        seed,
        resume,
    );
    if !resumed && cfg.agent.init_active_at_reset {
        // Every reset starts at the same observation (up to sensor noise).
        let o = env.reset(0);
        let mut history = History::with_actions(cfg.agent.history, env.obs_dim(), m);
        history.reset(o.features());
        state.agent.activate_at(history.input(o.features()));
    }
    let start = Instant::now();
    // A resumed agent is scored first: training keeps it unless it beats
    // it, so `--resume` never replaces an agent by a worse one; so is a
    // fresh one with `eval_initial` (an actor started at a controller).
    if (resumed || cfg.eval_initial) && cfg.eval_every_episodes > 0 {
        let reference = eq1_reference(&mut *env, &cfg.eval_targets_m, cfg.eval_seeds);
        let log = eval_log(env, cfg, &state.agent, &reference, 0, 0, |success, _| {
            success
        });
        if log.best {
            state.best_ratio = log.j_ratio;
            state.best = Some(state.agent.clone());
            state.best_eval = Some(EvalLog {
                wall_s: start.elapsed().as_secs_f64(),
                ..log
            });
        }
    }
    state.wall_s = start.elapsed().as_secs_f64();
    train_resumed(env, cfg, state, observer)
}

/// Continue training from `state` (a fresh one, or one the observer's
/// [`Observer::on_checkpoint`] was handed) until a stop criterion.
pub fn train_resumed<E: Env + ?Sized>(
    env: &mut E,
    cfg: &TrainConfig,
    state: TrainState,
    observer: &mut dyn Observer,
) -> Outcome {
    let start = Instant::now();
    let mut s = state;
    let wall0 = s.wall_s;
    let elapsed = |start: &Instant| wall0 + start.elapsed().as_secs_f64();
    let task = env.task().clone();
    let ts = task.ts_s;
    // The actions: the speed, and on a task with the tilt control the tilt.
    let m = s.agent.act_dim();
    assert_eq!(
        m,
        task.action_dim(),
        "the agent's actions are the task's (checked by the caller)"
    );
    let mut batch = Batch::with_actions(
        cfg.agent.batch_size,
        cfg.agent.history.input_dim_with(env.obs_dim(), m),
        m,
    );
    // The networks' input: the observation, with memory its window.
    let mut history = History::with_actions(cfg.agent.history, env.obs_dim(), m);
    let mut input = vec![0.0; history.input_dim()];
    let mut n_step = NStepReturns::new(cfg.n_step, cfg.agent.gamma);
    // Eq. 1 on the evaluation episodes, from the first evaluation on.
    let mut eq1_runs: Option<Vec<crate::control::Rollout>> = None;
    let mut stopped_by = StopReason::MaxEpisodes;
    'episodes: for episode in s.episodes..cfg.max_episodes {
        let seed = match cfg.episode_seeds {
            Some(n) => s.rng.random_range(0..n),
            None => s.rng.random(),
        };
        let mut obs = env.reset(seed);
        history.reset(obs.features());
        input.copy_from_slice(history.input(obs.features()));
        s.noise.reset();
        if let Some(n) = s.tilt_noise.as_mut() {
            n.reset();
        }
        let (mut ep_reward, mut steps, mut loss_sum, mut n_updates) = (0.0, 0, 0.0, 0);
        let (mut actor_loss_sum, mut n_actor) = (0.0, 0);
        let mut faulted = false;
        let mut ended_terminated = false;
        for _ in 0..cfg.max_steps_per_episode {
            // Collect: random during warm-up, then the actor plus noise
            // (the speed's draws first, then the tilt's).
            let mut a = [0.0; crate::agent::checkpoint::MAX_ACT_DIM];
            if (s.env_steps as usize) < cfg.warmup_steps && !cfg.warmup_with_policy {
                for x in &mut a[..m] {
                    *x = s.rng.random::<f64>();
                }
            } else {
                a[..m].copy_from_slice(s.agent.act_all(&input));
                a[0] = (a[0] + s.noise.sample(&mut s.rng, ts)).clamp(0.0, 1.0);
                if let Some(n) = s.tilt_noise.as_mut() {
                    a[1] = (a[1] + n.sample(&mut s.rng, ts)).clamp(0.0, 1.0);
                }
            }
            let speed = task.speed_of_action(a[0], obs.x_m, obs.x_d_m);
            let step = if m > 1 {
                env.step_tilted(speed, task.tilt_of_action(a[1]))
            } else {
                env.step(speed)
            };
            let a = &a[..m];
            if step
                .info
                .fault
                .as_ref()
                .is_some_and(crate::env::Fault::ends_episode)
            {
                faulted = true;
                s.env_steps += 1;
                break;
            }
            // Store; only termination masks the bootstrap.
            history.push_actions(obs.features(), a);
            let next_input = history.input(step.obs.features());
            // The clinical rewards are costs in s over the working time.
            let penalty = cfg.perfusion_penalty.cost_s(step.info.low_perfusion_s, ts)
                / task.clinical_reward_scale_s();
            let reward = (step.reward - penalty) * cfg.reward_scale;
            if cfg.n_step == 1 {
                s.replay
                    .push(&input, a, reward, next_input, step.terminated);
            } else {
                n_step.push(
                    &mut s.replay,
                    &input,
                    a,
                    reward,
                    next_input,
                    step.terminated,
                );
            }
            input.copy_from_slice(next_input);
            s.env_steps += 1;
            steps += 1;
            ep_reward += step.reward;
            // Sample and update: critic, (delayed) actor, soft targets.
            if s.replay.len() >= cfg.agent.batch_size && s.env_steps as usize >= cfg.warmup_steps {
                for _ in 0..cfg.updates_per_step {
                    s.replay.sample_into(&mut s.rng, &mut batch);
                    let stats = s.agent.update(&batch, &mut s.rng);
                    loss_sum += stats.critic_loss;
                    n_updates += 1;
                    if let Some(a) = stats.actor_loss {
                        actor_loss_sum += a;
                        n_actor += 1;
                    }
                }
            }
            obs = step.obs;
            if step.terminated || step.truncated {
                ended_terminated = step.terminated;
                break;
            }
        }
        // The episode's last returns, shorter than n, up to its end (a
        // fault's end bootstraps from the last state stored).
        n_step.flush(&mut s.replay, &input, ended_terminated);
        s.episodes = episode + 1;
        if faulted {
            s.faulted_episodes += 1;
        } else {
            // Log: Table 3's windowed average, save criterion.
            if s.window.len() == cfg.score_window.max(1) {
                s.window.pop_front();
            }
            s.window.push_back(ep_reward);
            s.average = s.window.iter().sum::<f64>() / s.window.len() as f64;
            if ep_reward > s.best_reward {
                (s.best_reward, s.best_episode) = (ep_reward, episode);
            }
            if let Some(threshold) = cfg.save_episode_reward {
                if ep_reward >= threshold && s.saved_reward.is_none_or(|r| ep_reward > r) {
                    s.saved = Some(s.agent.clone());
                    s.saved_reward = Some(ep_reward);
                }
            }
            observer.on_episode(&EpisodeLog {
                episode,
                env_steps: s.env_steps,
                reward: ep_reward,
                average_reward: s.average,
                steps,
                critic_loss: (n_updates > 0).then(|| loss_sum / n_updates as f64),
                actor_loss: (n_actor > 0).then(|| actor_loss_sum / n_actor as f64),
                mean_q: (n_actor > 0).then(|| -actor_loss_sum / n_actor as f64),
                gradient_steps: s.agent.gradient_steps,
                wall_s: elapsed(&start),
            });

            // Evaluate greedily on the true cost; keep the best agent.
            let mut target_met = false;
            if cfg.eval_every_episodes > 0 && (episode + 1) % cfg.eval_every_episodes == 0 {
                let reference = eq1_runs.get_or_insert_with(|| {
                    eq1_reference(&mut *env, &cfg.eval_targets_m, cfg.eval_seeds)
                });
                let best_ratio = s.best_ratio;
                let mut log = eval_log(
                    env,
                    cfg,
                    &s.agent,
                    reference,
                    episode,
                    s.env_steps,
                    |success, ratio| success && ratio < best_ratio,
                );
                log.wall_s = elapsed(&start);
                let (is_best, j_ratio, success) = (log.best, log.j_ratio, log.success);
                observer.on_eval(&log);
                s.stale_evals = if is_best { 0 } else { s.stale_evals + 1 };
                if is_best {
                    observer.on_best(&s.agent, &log);
                    s.best_ratio = j_ratio;
                    s.best = Some(s.agent.clone());
                    s.best_eval = Some(log.clone());
                }
                target_met = success && cfg.stop_eval_j_ratio.is_some_and(|t| j_ratio <= t);
                if target_met && s.wall_s_to_target.is_none() {
                    s.wall_s_to_target = Some(log.wall_s);
                }
            }

            // Stop criteria.
            let stop = if target_met {
                Some(StopReason::EvalJRatio)
            } else if cfg.stop_average_reward.is_some_and(|t| s.average >= t) {
                Some(StopReason::AverageReward)
            } else if s.best.is_some()
                && cfg
                    .stop_after_stale_evals
                    .is_some_and(|n| s.stale_evals >= n)
            {
                Some(StopReason::StaleEvals)
            } else {
                None
            };
            if let Some(reason) = stop {
                stopped_by = reason;
                break 'episodes;
            }
        }
        if cfg.max_env_steps.is_some_and(|m| s.env_steps >= m) {
            stopped_by = StopReason::MaxEnvSteps;
            break 'episodes;
        }
        // A checkpoint is a state training goes on from: after the stop
        // criteria, so a resumed run never re-runs a finished one.
        if cfg.checkpoint_every_episodes > 0
            && s.episodes.is_multiple_of(cfg.checkpoint_every_episodes)
            && s.episodes < cfg.max_episodes
        {
            s.wall_s = elapsed(&start);
            observer.on_checkpoint(&s);
        }
    }

    let wall_s = elapsed(&start);
    let summary = Summary {
        episodes: s.episodes,
        env_steps: s.env_steps,
        gradient_steps: s.agent.gradient_steps,
        wall_s,
        env_steps_per_s: s.env_steps as f64 / wall_s.max(1e-9),
        best_episode_reward: s.best_reward,
        best_episode: s.best_episode,
        final_average_reward: s.average,
        stopped_by,
        eval: s.best_eval,
        wall_s_to_target: s.wall_s_to_target,
        saved_episode_reward: s.saved_reward,
        faulted_episodes: s.faulted_episodes,
    };
    Outcome {
        last: s.agent,
        best: s.best,
        saved: s.saved,
        summary,
    }
}
