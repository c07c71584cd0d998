//! `neuroretract eval`: one episode of a controller, its cost against Eq. 1.

use std::time::Instant;

use serde_json::json;

use super::TaskArgs;
use crate::control::{rollout, ConstantSpeed, Controller, Eq1, Rollout};
use crate::arm::{ArmModel, ArmParams};
use crate::env::{ArmEnv, ArmEpisodeStats, Env, KinematicEnv};

/// Which controller to evaluate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ControllerKind {
    /// The seed's Eq. 1 law.
    Eq1,
    /// Constant speed (`--speed`), stopping at the target.
    Constant,
}

/// Which environment to run in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum EnvKind {
    /// Seed Eq. 2.
    Kinematic,
    /// The rapier arm co-simulation.
    Arm,
}

/// Options of `eval`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// The task.
    #[command(flatten)]
    pub task: TaskArgs,
    /// Controller.
    #[arg(long, value_enum, default_value = "eq1")]
    pub controller: ControllerKind,
    /// Environment.
    #[arg(long, value_enum, default_value = "kinematic")]
    pub env: EnvKind,
    /// Speed of the constant controller, m/s (default: the task's v_max).
    #[arg(long = "speed")]
    pub speed_m_s: Option<f64>,
    /// Arm URDF for `--env arm` (default: the project's `urdf/retractor_arm.urdf`).
    #[arg(long)]
    pub urdf: Option<std::path::PathBuf>,
    /// Episode seed (target draw, noise).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Run `eval`.
pub fn run(args: EvalArgs) -> anyhow::Result<()> {
    let config = args.task.resolve()?;
    let tissue = config.tissue.build()?;
    let mut controller: Box<dyn Controller> = match args.controller {
        ControllerKind::Eq1 => Box::new(Eq1::for_task(&config.task)),
        ControllerKind::Constant => {
            let speed = args.speed_m_s.unwrap_or(config.task.v_max_m_s);
            if !(speed.is_finite() && speed > 0.0) {
                return Err(crate::Error::Invalid {
                    field: "--speed".into(),
                    value: speed.to_string(),
                    reason: "must be a positive speed in m/s".into(),
                }
                .into());
            }
            Box::new(ConstantSpeed {
                speed_m_s: speed,
                ts_s: config.task.ts_s,
            })
        }
    };
    let report = match args.env {
        EnvKind::Kinematic => {
            let mut env = KinematicEnv::new(config.task.clone(), tissue);
            evaluate(&mut env, controller.as_mut(), args.seed, |_| None)
        }
        EnvKind::Arm => {
            let model = match &args.urdf {
                Some(path) => ArmModel::load(path)?,
                None => ArmModel::default_arm(),
            };
            let mut env = ArmEnv::new(config.task.clone(), tissue, model, ArmParams::default())?;
            evaluate(&mut env, controller.as_mut(), args.seed, |e| Some(*e.stats()))
        }
    };
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print_human(&report);
    }
    Ok(())
}

/// One episode of `controller` and one of Eq. 1 on `env`; `arm_stats` reads
/// the arm's tracking statistics of the controller's episode, if any.
fn evaluate<E: Env>(
    env: &mut E,
    controller: &mut dyn Controller,
    seed: u64,
    arm_stats: impl Fn(&E) -> Option<ArmEpisodeStats>,
) -> serde_json::Value {
    let task = env.task().clone();
    let start = Instant::now();
    let r = rollout(env, controller, seed);
    let wall_s = start.elapsed().as_secs_f64();
    let stats = arm_stats(env);
    let reference = rollout(env, &mut Eq1::for_task(&task), seed);
    let mut report = report_json(&r, &reference, wall_s, env);
    if let (Some(st), Some(map)) = (stats, report.as_object_mut()) {
        map.insert("track_rms_mm_s".into(), json!(st.track_rms_mm_s));
        map.insert("lateral_max_mm".into(), json!(st.lateral_max_mm));
        map.insert("orientation_max_deg".into(), json!(st.orientation_max_deg));
        map.insert("force_sensor_err_rel".into(), json!(st.force_sensor_err_rel));
        map.insert("fold_gap_max_mm".into(), json!(st.fold_gap_max_mm));
    }
    report
}

/// The JSON every `eval` prints: `J`, `J_eq1`, `J_ratio`, ... in SI units.
pub fn report_json<E: Env>(r: &Rollout, eq1: &Rollout, wall_s: f64, env: &E) -> serde_json::Value {
    json!({
        "x_d": r.x_d_m,
        "J": r.j,
        "J_eq1": eq1.j,
        "J_ratio": r.j / eq1.j,
        "J_star": env.core().j_star(),
        "x_end": r.x_end_m,
        "success": r.success,
        "termination": r.termination,
        "peak_force_N": r.peak_force_n,
        "peak_pressure_Pa": r.peak_pressure_pa,
        "peak_pressure_mmHg": crate::tissue::pa_to_mmhg(r.peak_pressure_pa),
        "episode_return": r.episode_return,
        "steps": r.steps.len(),
        "nan_actions": r.nan_actions,
        "wall_s": wall_s,
    })
}

fn print_human(v: &serde_json::Value) {
    if let Some(map) = v.as_object() {
        for (k, val) in map {
            println!("{k:>20}  {val}");
        }
    }
}
