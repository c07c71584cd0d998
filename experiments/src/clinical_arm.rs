//! The clinical episode through the rapier arm: wall time per 15-min
//! episode at the default physics settings, and the clinical `J` against a
//! finer reference (0.5 ms substeps, 4 solver iterations). Prints its
//! figures:
//!
//! ```sh
//! cargo run --release -p experiments -- clinical_arm
//! ```

use std::time::Instant;

use neuroretract::arm::{ArmModel, ArmParams};
use neuroretract::config::Config;
use neuroretract::control::{rollout, ClinicalGeometry, PressureRegulator};
use neuroretract::env::ArmEnv;
use neuroretract::task::Preset;

pub fn main() -> anyhow::Result<()> {
    let config = Config::preset(Preset::Clinical);
    let g = ClinicalGeometry::of(&config.task, config.tissue.area_m2)
        .ok_or_else(|| anyhow::anyhow!("not a clinical task"))?;
    let settings = [
        ("default (1 ms, 1 iteration)", ArmParams::default()),
        (
            "reference (0.5 ms, 4 iterations)",
            ArmParams {
                substeps: 40,
                solver_iterations: 4,
                ..ArmParams::default()
            },
        ),
    ];
    let mut js = Vec::new();
    for (name, params) in settings {
        let mut env = ArmEnv::new(
            config.task.clone(),
            config.tissue.build()?,
            ArmModel::default_arm(),
            params,
        )?;
        let start = Instant::now();
        let r = rollout(&mut env, &mut PressureRegulator::tuned(g), 0);
        let wall = start.elapsed().as_secs_f64();
        let c = r
            .clinical
            .ok_or_else(|| anyhow::anyhow!("no clinical outcome"))?;
        println!(
            "{name:34} J {:9.3} s  lost {:5.0} s  p_infarct {:.5}  breaches {}  success {}  {:.0} s simulated in {wall:.2} s wall",
            r.j,
            c.lost_time_s,
            c.infarct_probability,
            r.limit_breaches,
            r.success,
            r.steps.len() as f64 * config.task.ts_s
        );
        js.push(r.j);
    }
    println!(
        "default over reference: {:+.3}%",
        (js[0] / js[1] - 1.0) * 100.0
    );
    Ok(())
}
