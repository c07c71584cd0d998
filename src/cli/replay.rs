//! `neuroretract replay FILE.mcap`: the safety shield as a runtime filter on
//! a recorded stream, and on a surgery log the MPC yardstick beside it
//! (`crate::run::replay`).

use std::path::PathBuf;

use crate::run::replay::{replay, ReplayReport, Request};

/// Options of `replay`.
#[derive(Debug, clap::Args)]
pub struct ReplayArgs {
    /// The MCAP file: `measured_cf` (WrenchStamped), `measured_cp`
    /// (PoseStamped) and `servo_cv` (TwistStamped) under `--ns`, CDR.
    pub file: PathBuf,
    /// The namespace of the CRTK topics.
    #[arg(long = "ns", default_value = crate::record::DEFAULT_NAMESPACE)]
    pub namespace: String,
    /// The task whose shield filters the stream (default: the one the
    /// file's metadata names).
    #[command(flatten)]
    pub task: super::TaskArgs,
    /// Print every step (recorded and filtered command, measurement, and the
    /// MPC yardstick's command and stiffness estimate when it runs).
    #[arg(long)]
    pub trace: bool,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

fn print_table(r: &ReplayReport) {
    println!(
        "{}: {} ({}), namespace {}, pressure limit {:.1} Pa",
        r.file, r.preset, r.task_from, r.namespace, r.pressure_limit_pa
    );
    println!(
        "{:>7} {:>6} {:>7} {:>13} {:>12} {:>14} {:>11} {:>10} {:>6}",
        "episode",
        "seed",
        "steps",
        "interventions",
        "first (s)",
        "largest (m/s)",
        "peak (Pa)",
        "over limit",
        "stale"
    );
    for e in &r.episodes {
        println!(
            "{:>7} {:>6} {:>7} {:>13} {:>12} {:>14.3e} {:>11.1} {:>10} {:>6}",
            e.index,
            e.seed,
            e.steps,
            e.interventions,
            e.first_intervention_s
                .map_or("-".to_string(), |t| format!("{t:.3}")),
            e.largest_change_m_s,
            e.peak_measured_pa,
            e.steps_over_limit,
            e.stale_steps
        );
        if let Some(m) = &e.mpc {
            println!(
                "        MPC: {} of {} commands as recorded to the bit, largest difference \
                 {:.3e} m/s, {} changed by its shield, final stiffness scale {:.4}",
                m.same_as_recorded,
                e.steps,
                m.largest_difference_m_s,
                m.shield_changed,
                m.final_stiffness_scale
            );
        }
        for s in &e.trace {
            let mpc = match (s.mpc_filtered_m_s, s.mpc_stiffness_scale) {
                (Some(v), Some(k)) => format!("  mpc {v:>11.4e} (scale {k:.4})"),
                _ => String::new(),
            };
            println!(
                "    t {:>10.3} s  recorded {:>11.4e}  filtered {:>11.4e}  x {:.6} m  p {:.1} Pa{mpc}  {}",
                s.t_s,
                s.recorded_m_s,
                s.filtered_m_s,
                s.x_m,
                s.pressure_pa,
                s.intervention.as_deref().unwrap_or("")
            );
        }
    }
    println!(
        "{} steps, {} the shield would have changed",
        r.steps, r.interventions
    );
    match (&r.mpc_yardsticks, &r.mpc_absent) {
        (Some(file), _) => println!("MPC yardstick: surgery::rules::Mpc tuned in {file}"),
        (None, Some(why)) => println!("MPC yardstick: not run ({why})"),
        _ => {}
    }
}

/// Run `replay`.
pub fn run(args: ReplayArgs) -> anyhow::Result<()> {
    let t = &args.task;
    let config = if t.preset.is_some() || t.config.is_some() || t.x_desired_m.is_some() {
        Some(t.resolve()?)
    } else {
        None
    };
    let request = Request {
        path: args.file.clone(),
        namespace: args.namespace.clone(),
        config,
    };
    let report = replay(&request, args.trace)?;
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print_table(&report);
    }
    Ok(())
}
