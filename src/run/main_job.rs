//! The main job (`cargo run --release --example train_arm`, a thin adapter
//! over [`run`]): one `goal`
//! agent for every depth, trained with the arm in the loop, evaluated in the
//! arm co-simulation against the Eq. 1 law through the same arm.
//!
//! 1. **Warm start** on the kinematic environment (seed Eq. 2): microseconds
//!    per episode, so the agent reaches the Eq. 1 cost in seconds.
//! 2. **Arm fine-tuning**: training goes on in the rapier co-simulation
//!    (blade speed through resolved-rate control, force from the contact
//!    impulses), with greedy evaluations in the arm at the five depths; the
//!    kept agent is the best by that evaluation, the warm-started one
//!    included (so fine-tuning can only help).
//! 3. **Evaluation** in the arm at `x_d` = 5, 7.5, 10, 12.5, 15 mm against
//!    the Eq. 1 law on the same arm and tissue: a table, `summary.json`, a
//!    rerun recording of every evaluated episode (3D arm, fold, force
//!    arrow, time series, training curves) and PNG figures.

use crate::Error;
use std::path::PathBuf;
use std::time::Instant;

use serde::Serialize;

use crate::agent::Policy;

use crate::config::Config;
use crate::control::{Eq1, Rollout};
use crate::env::Env;
use crate::record::plot::{episode_figure, training_figure};
use crate::record::{arm_scene, figure_path, filmed_rollout, RecordOptions, Recorder, SinkArgs};
use crate::run::dir as run_dir;
use crate::task::Preset;
use crate::tissue::pa_to_mmhg;
use crate::train::{evaluate, train, EvalLog, Progress, Summary, TrainConfig, TrainingCurve};

/// The evaluation depths, m.
pub const DEPTHS_M: [f64; 5] = [0.005, 0.0075, 0.010, 0.0125, 0.015];

/// The main job's defaults ([`Options`]'s `Default`, the example's
/// options' defaults).
pub mod defaults {
    /// Most warm-start episodes.
    pub const EPISODES: usize = 500;
    /// The warm start's stopping ratio: the sampled-data optimum lies 0.2%
    /// under Eq. 1 on the seed's task, so 0.999 is reachable; most seeds
    /// stop on their patience first, with their best evaluation kept.
    pub const WARM_STOP_J_RATIO: f64 = 0.999;
    /// Evaluations (every 5 episodes) without a better one before the
    /// warm start stops.
    pub const WARM_PATIENCE: usize = 40;
    /// Training episodes through the arm after the warm start: none (the
    /// fine-tuning never beat the warm start through the arm on seeds 0-9;
    /// `--arm-episodes N` runs it).
    pub const ARM_EPISODES: usize = 0;
    /// Greedy evaluation in the arm every this many arm episodes.
    pub const ARM_EVAL_EVERY: usize = 10;
    /// rapier's physics step in the arm, s.
    pub const PHYSICS_STEP_S: f64 = 0.001;
}

/// Options of the main job.
#[derive(Debug, Clone)]
pub struct Options {
    /// The one seed every random draw derives from.
    pub seed: u64,
    /// Output folder (agent.safetensors, config.toml, summary.json,
    /// recording.rrd, figures).
    pub out: PathBuf,
    /// Most warm-start episodes on the kinematic environment.
    pub episodes: usize,
    /// The warm start stops at the first greedy evaluation whose mean
    /// `J/J_eq1` over the five depths (on the kinematic model) is at most
    /// this.
    pub warm_stop_j_ratio: f64,
    /// The warm start stops after this many evaluations (every 5 episodes)
    /// without a better one; the best evaluated agent is kept.
    pub warm_patience: usize,
    /// Warm-start on a kinematic model that carries the arm fold's damping
    /// force ([`crate::env::KinematicEnv::with_fold_damping`]). Measured worse: on seeds 0-9,
    /// three warm starts stalled at 1.07-1.11 x Eq. 1.
    pub damped_warm_start: bool,
    /// Training episodes in the arm co-simulation after the warm start (0:
    /// none; the kept agent is the best by the arm's evaluation, the warm
    /// start included).
    pub arm_episodes: usize,
    /// Greedy evaluation in the arm every this many arm episodes.
    pub arm_eval_every: usize,
    /// rapier's physics step in the arm, s (`[arm] physics_step_s`): 0.001
    /// (the default) or up to 0.002, twice as fast (see `ArmConfig`).
    pub physics_step_s: f64,
    /// Overwrite an existing run in `--out`.
    pub force: bool,
    /// Where to record (default: `OUT/recording.rrd`).
    pub sink: SinkArgs,
    /// Also write the final evaluation's episodes in the arm (the agent's
    /// at each depth beside Eq. 1's, as `eval --mcap` lays them) as an MCAP
    /// file of ROS 2 messages; refused before any work if it exists, unless
    /// `force`.
    pub mcap: Option<PathBuf>,
}

impl Default for Options {
    /// The command line's defaults: `cargo run --release --example
    /// train_arm` with no option.
    fn default() -> Self {
        Self {
            seed: 0,
            out: PathBuf::from("runs/train_arm"),
            episodes: defaults::EPISODES,
            warm_stop_j_ratio: defaults::WARM_STOP_J_RATIO,
            warm_patience: defaults::WARM_PATIENCE,
            damped_warm_start: false,
            arm_episodes: defaults::ARM_EPISODES,
            arm_eval_every: defaults::ARM_EVAL_EVERY,
            physics_step_s: defaults::PHYSICS_STEP_S,
            force: false,
            sink: SinkArgs::default(),
            mcap: None,
        }
    }
}

/// One evaluation depth in the arm: the agent against Eq. 1.
#[derive(Clone, Debug, Serialize)]
pub struct DepthResult {
    /// Target, m.
    pub x_d: f64,
    /// The agent's cost.
    #[serde(rename = "J")]
    pub j: f64,
    /// The Eq. 1 law's cost through the same arm.
    #[serde(rename = "J_eq1")]
    pub j_eq1: f64,
    /// `J / J_eq1`.
    #[serde(rename = "J_ratio")]
    pub j_ratio: f64,
    /// The agent succeeded (within 0.1 mm of `x_d`, no termination).
    pub success: bool,
    /// The Eq. 1 law succeeded.
    pub eq1_success: bool,
    /// The agent's final displacement, m.
    pub x_end: f64,
    /// The agent's peak contact pressure, mmHg.
    #[serde(rename = "peak_pressure_mmHg")]
    pub peak_pressure_mmhg: f64,
    /// RMS of measured minus commanded blade speed, mm/s.
    pub track_rms_mm_s: f64,
    /// Largest distance of the blade from the retraction line, mm.
    pub lateral_max_mm: f64,
}

/// What the main job produced (`summary.json`).
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    /// Warm start on the kinematic environment.
    pub kinematic: Summary,
    /// Fine-tuning in the arm.
    pub arm: Option<Summary>,
    /// The warm-started agent's evaluation in the arm, before fine-tuning.
    pub arm_eval_warm_start: EvalLog,
    /// Which agent was kept: `warm_start` or `arm_fine_tuned`.
    pub kept: &'static str,
    /// The kept agent at each depth, in the arm.
    pub results: Vec<DepthResult>,
    /// Every depth succeeded.
    pub all_success: bool,
    /// Mean `J / J_eq1` over the depths.
    #[serde(rename = "mean_J_ratio")]
    pub mean_j_ratio: f64,
    /// Largest `J / J_eq1` over the depths.
    #[serde(rename = "max_J_ratio")]
    pub max_j_ratio: f64,
    /// rapier's physics step in the arm, s.
    pub physics_step_s: f64,
    /// Wall time of the whole job, s.
    pub wall_s: f64,
    /// Files written.
    pub files: Vec<PathBuf>,
}

/// Run the main job. Prints a progress bar on a terminal and the results
/// table at the end.
pub fn run(args: &Options) -> anyhow::Result<Report> {
    let start = Instant::now();
    args.sink.validate()?;
    // Each option checked by its own name before anything is written.
    let refuse = |flag: &str, v: String, why: &str| Err(Error::invalid(flag, v, why).into());
    if args.episodes == 0 {
        return refuse("--episodes", "0".into(), "at least 1 warm-start episode");
    }
    if args.warm_patience == 0 {
        return refuse("--warm-patience", "0".into(), "at least 1 evaluation");
    }
    let r = args.warm_stop_j_ratio;
    if !(r.is_finite() && r > 0.0) {
        return refuse(
            "--warm-stop-j-ratio",
            r.to_string(),
            "a positive, finite J/J_eq1 (the warm start stops when its evaluation reaches it)",
        );
    }
    let mut config = Config::preset(Preset::Goal);
    config.arm.physics_step_s = args.physics_step_s;
    config.validate().map_err(|e| match e {
        Error::Invalid { field, reason, .. } if field.starts_with("arm.physics_step_s") => {
            Error::invalid("--physics-step-s", args.physics_step_s, reason)
        }
        e => e,
    })?;
    if let Some(record) = &args.sink.record {
        run_dir::refuse_existing_recording(record, args.force)?;
    }
    if let Some(path) = &args.mcap {
        crate::record::check_mcap_target("--mcap", path, args.force)?;
    }
    let mut train_cfg = TrainConfig::preset(Preset::Goal);
    train_cfg.max_episodes = args.episodes;
    train_cfg.stop_eval_j_ratio = Some(args.warm_stop_j_ratio);
    train_cfg.stop_after_stale_evals = Some(args.warm_patience);
    train_cfg.eval_targets_m = DEPTHS_M.to_vec();
    train_cfg.validate()?;
    run_dir::prepare(&args.out, args.force)?;

    // 1. Warm start on the kinematic environment.
    eprintln!("[1/3] warm start: kinematic environment (seed Eq. 2)");
    // The seed's kinematic model (Eq. 2), or with the arm fold's damping.
    let fold = config.arm.params()?.fold;
    let mut kin = crate::env::build::kinematic(&config)?;
    if args.damped_warm_start {
        kin = kin.with_fold_damping(fold);
    }
    let mut curve = TrainingCurve::default();
    let warm = {
        let mut observer = (Progress::new(train_cfg.max_episodes), &mut curve);
        train(&mut kin, &train_cfg, args.seed, None, &mut observer)
    };
    let mut kept = warm.kept().clone();
    eprintln!(
        "      {} episodes, {:.1} s, kinematic J/J_eq1 {}",
        warm.summary.episodes,
        warm.summary.wall_s,
        warm.summary
            .eval
            .as_ref()
            .map_or("-".into(), |e| format!("{:.4}", e.j_ratio))
    );

    // 2. Fine-tuning in the arm.
    eprintln!("[2/3] arm co-simulation: evaluate the warm start, then fine-tune");
    let mut arm = crate::env::build::arm(&config, None)?;
    let (j, j_eq1, j_ratio, success, x_end) = evaluate(&mut arm, &kept, &DEPTHS_M, 1);
    let warm_eval = EvalLog {
        episode: warm.summary.episodes.saturating_sub(1),
        env_steps: warm.summary.env_steps,
        j,
        j_eq1,
        j_ratio,
        success,
        x_end,
        wall_s: start.elapsed().as_secs_f64(),
        best: true,
    };
    eprintln!(
        "      warm start in the arm: J/J_eq1 {:.4}, success {}",
        warm_eval.j_ratio, warm_eval.success
    );
    let mut kept_label = "warm_start";
    let arm_summary = if args.arm_episodes > 0 {
        let arm_cfg = TrainConfig {
            max_episodes: args.arm_episodes,
            // Five episodes of the warm-started agent's own (noisy) arm
            // experience before the first update, then gentle steps.
            warmup_steps: 1000,
            warmup_with_policy: true,
            eval_every_episodes: args.arm_eval_every.max(1),
            eval_targets_m: DEPTHS_M.to_vec(),
            stop_eval_j_ratio: None,
            stop_average_reward: None,
            noise: crate::agent::NoiseConfig {
                sigma: train_cfg.noise.sigma * 0.3,
                ..train_cfg.noise.clone()
            },
            agent: crate::agent::DdpgConfig {
                actor_adam: crate::agent::AdamConfig {
                    lr: train_cfg.agent.actor_adam.lr * 0.3,
                    ..train_cfg.agent.actor_adam
                },
                critic_adam: crate::agent::AdamConfig {
                    lr: train_cfg.agent.critic_adam.lr * 0.3,
                    ..train_cfg.agent.critic_adam
                },
                ..train_cfg.agent.clone()
            },
            ..train_cfg.clone()
        };
        curve.offset = warm.summary.episodes as u64;
        let tuned = {
            let mut observer = (Progress::new(arm_cfg.max_episodes), &mut curve);
            train(
                &mut arm,
                &arm_cfg,
                args.seed.wrapping_add(1),
                Some(kept.clone()),
                &mut observer,
            )
        };
        if let (Some(best), Some(eval)) = (&tuned.best, &tuned.summary.eval) {
            let better = eval.success && (!warm_eval.success || eval.j_ratio < warm_eval.j_ratio);
            if better {
                kept = best.clone();
                kept_label = "arm_fine_tuned";
            }
        }
        eprintln!(
            "      {} arm episodes, {:.1} s, best arm J/J_eq1 {}",
            tuned.summary.episodes,
            tuned.summary.wall_s,
            tuned
                .summary
                .eval
                .as_ref()
                .map_or("-".into(), |e| format!("{:.4}", e.j_ratio))
        );
        Some(tuned.summary)
    } else {
        None
    };

    // 3. Evaluation in the arm, recorded.
    eprintln!("[3/3] evaluation in the arm at 5, 7.5, 10, 12.5, 15 mm against Eq. 1");
    let sink = args.sink.sink_or(args.out.join("recording.rrd"));
    let mut recorder = Recorder::open(
        sink,
        arm_scene(arm.world()),
        RecordOptions::for_task(&config.task),
    )?;
    for p in &curve.points {
        recorder.record_training(*p)?;
    }
    let mut policy = Policy::of(&kept, arm.task());
    let mut eq1 = Eq1::for_task(&config.task);
    let mut results = Vec::new();
    let mut figure_pair: Option<(Rollout, Rollout)> = None;
    // The evaluation's episodes and frames, for `--mcap`.
    let mut filmed = Vec::new();
    for (k, &x_d) in (0_u64..).zip(DEPTHS_M.iter()) {
        let (r, frames) = filmed_rollout(&mut arm, &mut policy, 0, Some(x_d));
        let stats = arm.stats().to_owned();
        let (e, eq1_frames) = filmed_rollout(&mut arm, &mut eq1, 0, Some(x_d));
        recorder.record_episode(2 * k, &r, Some(frames.clone()))?;
        recorder.record_episode(2 * k + 1, &e, Some(eq1_frames.clone()))?;
        if args.mcap.is_some() {
            filmed.push(((r.clone(), frames), (e.clone(), eq1_frames)));
        }
        results.push(DepthResult {
            x_d,
            j: r.j,
            j_eq1: e.j,
            j_ratio: r.j / e.j,
            success: r.success,
            eq1_success: e.success,
            x_end: r.x_end_m,
            peak_pressure_mmhg: pa_to_mmhg(r.peak_pressure_pa),
            track_rms_mm_s: stats.track_rms_mm_s,
            lateral_max_mm: stats.lateral_max_mm,
        });
        if (x_d - 0.010).abs() < 1e-9 {
            figure_pair = Some((r, e));
        }
    }
    let recording = recorder.finish()?;
    if let Some(path) = &args.mcap {
        use crate::record::{lay_end_to_end, McapEpisode, McapLayout, DEFAULT_NAMESPACE};
        let layout = McapLayout::arm(arm.world());
        let comparison = format!("{DEFAULT_NAMESPACE}/eq1");
        let groups = filmed
            .iter()
            .map(|((r, f), (e, g))| {
                vec![
                    McapEpisode::new(DEFAULT_NAMESPACE, r, Some(f.as_slice())),
                    McapEpisode::new(&comparison, e, Some(g.as_slice())).with_own_tf(),
                ]
            })
            .collect();
        let depths: Vec<String> = DEPTHS_M.iter().map(|d| d.to_string()).collect();
        let metadata = crate::record::mcap_metadata(
            &config,
            &layout,
            &[
                ("controller", "agent".to_string()),
                ("env", "arm".to_string()),
                ("seed", "0".to_string()),
                ("episodes", filmed.len().to_string()),
                ("eq1_namespace", comparison.clone()),
                ("targets_m", depths.join(",")),
            ],
        );
        crate::record::write_mcap(
            path,
            args.force,
            &lay_end_to_end(groups),
            &layout,
            &metadata,
        )?;
    }

    let mut files = Vec::new();
    let agent_path = args.out.join("agent.safetensors");
    run_dir::save_agent_with_config(&kept, &config, &train_cfg, &agent_path)?;
    files.push(agent_path);
    files.push(run_dir::write_config(&args.out, &config, &train_cfg)?);
    let figure_base = recording
        .clone()
        .unwrap_or_else(|| args.out.join("recording.rrd"));
    if let Some((r, e)) = &figure_pair {
        let path = figure_path(&figure_base, "episode");
        episode_figure(&path, r, "agent (arm)", e)?;
        files.push(path);
    }
    let path = figure_path(&figure_base, "training");
    training_figure(&path, &curve.points)?;
    files.push(path);
    if let Some(r) = recording {
        files.push(r);
    }
    if let Some(p) = &args.mcap {
        files.push(p.clone());
    }

    let n = results.len() as f64;
    let summary_path = args.out.join("summary.json");
    files.push(summary_path.clone());
    let report = Report {
        kinematic: warm.summary,
        arm: arm_summary,
        arm_eval_warm_start: warm_eval,
        kept: kept_label,
        all_success: results.iter().all(|r| r.success),
        mean_j_ratio: results.iter().map(|r| r.j_ratio).sum::<f64>() / n,
        max_j_ratio: results.iter().map(|r| r.j_ratio).fold(0.0, f64::max),
        results,
        physics_step_s: config.arm.physics_step_s,
        wall_s: start.elapsed().as_secs_f64(),
        files,
    };
    run_dir::write_json(&summary_path, &report)?;
    Ok(report)
}

/// The results table the main job prints.
pub fn results_table(report: &Report) -> String {
    let mut s = String::from(
        "  x_d (mm)   J agent      J Eq.1       J/J_eq1   success  peak (mmHg)  track rms (mm/s)\n",
    );
    for r in &report.results {
        s.push_str(&format!(
            "  {:>7.1}   {:.4e}   {:.4e}   {:>7.4}   {:>7}  {:>11.2}  {:>16.3}\n",
            r.x_d * 1e3,
            r.j,
            r.j_eq1,
            r.j_ratio,
            r.success,
            r.peak_pressure_mmhg,
            r.track_rms_mm_s
        ));
    }
    s.push_str(&format!(
        "  mean J/J_eq1 {:.4}, max {:.4}, all succeed: {}, kept: {}, wall {:.1} s\n",
        report.mean_j_ratio, report.max_j_ratio, report.all_success, report.kept, report.wall_s
    ));
    s
}
