//! One patient's procedure under the surgery benchmark's yardsticks, saved
//! as a rerun recording for review (the `surgery` tab: the demand's phases,
//! the blood pressure, the perfusion against the criterion, the pressure
//! against the ceiling, the releases). The episodes play one after the
//! other on `sim_time`: the best constant hold, the 20 mmHg rule, then the
//! MPC estimator, with the settings `surgery_need` chose for them
//! (`docs/surgery_need_default.md`, `docs/surgery_need_deep.md`).
//!
//! `cargo run --release --example surgery_record [-- --deep] [--seed N] [--out FILE] [--force]`
//! (default: patient 1000000, the first held-out one, to
//! `runs/surgery_record.rrd`); then `rerun FILE`.

use neuroretract::env::Env;
use neuroretract::record::{RecordOptions, Recorder, Scene, Sink};
use neuroretract::surgery::rules::{ConstantPosition, Mpc, ReactiveRule, RuleParams};
use neuroretract::surgery::{config, kinematic_env, run_recorded, SurgeryController, SurgerySpec};

fn arg(name: &str) -> Option<String> {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1).cloned())
}

fn main() -> anyhow::Result<()> {
    let deep = std::env::args().any(|a| a == "--deep");
    let spec = if deep {
        SurgerySpec::deep_phases()
    } else {
        SurgerySpec::default()
    };
    let seed: u64 = match arg("--seed") {
        Some(s) => s
            .parse()
            .map_err(|_| anyhow::anyhow!("--seed: `{s}` is not a whole number"))?,
        None => 1_000_000,
    };
    let out = std::path::PathBuf::from(
        arg("--out").unwrap_or_else(|| "runs/surgery_record.rrd".to_string()),
    );
    // An existing recording is replaced only with --force.
    neuroretract::run::dir::refuse_existing(
        "--out",
        [out.as_path()],
        std::env::args().any(|a| a == "--force"),
    )?;
    let mut env = kinematic_env(&spec)?;
    let nominal = env.core().nominal_tissue().clone();
    // The settings surgery_need chose (hold, MPC offset and margin).
    let (hold_m, mpc_offset_m, mpc_margin_mmhg) = if deep {
        (0.01318, 0.006, 10.0)
    } else {
        (0.01035, 0.001, 10.0)
    };
    let mut yardsticks: Vec<(String, Box<dyn SurgeryController>)> = vec![
        (
            format!("best constant action (hold at {:.2} mm)", hold_m * 1e3),
            Box::new(ConstantPosition(hold_m)),
        ),
        (
            "20 mmHg rule".into(),
            Box::new(ReactiveRule::new(RuleParams::rule_20_mmhg())),
        ),
        (
            format!(
                "MPC estimator (offset {:.1} mm, margin {mpc_margin_mmhg} mmHg)",
                mpc_offset_m * 1e3
            ),
            Box::new(Mpc::new(nominal, mpc_offset_m, mpc_margin_mmhg)),
        ),
    ];
    let task = config(&spec).task;
    let mut recorder = Recorder::open(
        Sink::File(out.clone()),
        Scene::kinematic(),
        RecordOptions::for_task(&task),
    )?;
    println!("patient {seed}{}", if deep { " (deep phases)" } else { "" });
    for (k, (name, c)) in (0_u64..).zip(yardsticks.iter_mut()) {
        let (o, rollout) = run_recorded(&mut env, c.as_mut(), seed, 3600.0);
        println!(
            "episode {k}: {name}: J {:.0} s, lost {:.0} s, releases {}, peak {:.1} mmHg, \
             longest perfusion under 10 mmHg {:.0} s, breaches {}",
            o.j_s,
            o.lost_s,
            o.releases,
            o.peak_pressure_pa / neuroretract::tissue::PA_PER_MMHG,
            o.longest_low_rpp_s,
            o.breaches
        );
        recorder.record_episode(k, &rollout, None)?;
    }
    if let Some(path) = recorder.finish()? {
        println!("recording: {}", path.display());
    }
    Ok(())
}
