//! The clinical episode through the rapier arm: the tuned PI regulator's
//! 15-min episode at the default physics settings, its wall time, and the
//! clinical `J` against a finer reference (0.5 ms substeps, 4 solver
//! iterations) and the kinematic model. Writes the typed report
//! `bench/results/clinical_arm.json`
//! ([`neuroretract::bench::results::clinical_arm`]), whose page it also
//! prints:
//!
//! ```sh
//! cargo run --release -p experiments -- clinical_arm [--out FILE] [--force]
//! ```

use std::time::Instant;

use neuroretract::arm::{ArmModel, ArmParams};
use neuroretract::bench::results::clinical_arm::{ArmEpisode, ClinicalArmReport};
use neuroretract::config::Config;
use neuroretract::control::{rollout, ClinicalGeometry, PressureRegulator};
use neuroretract::env::{ArmEnv, KinematicEnv};
use neuroretract::task::Preset;

pub fn main() -> anyhow::Result<()> {
    let (out, force, provenance) =
        crate::report_target(neuroretract::bench::results::clinical_arm::JSON)?;
    let config = Config::preset(Preset::Clinical);
    let g = ClinicalGeometry::of(&config.task, config.tissue.area_m2)
        .ok_or_else(|| anyhow::anyhow!("not a clinical task"))?;
    let settings = [
        ("default", ArmParams::default()),
        (
            "reference",
            ArmParams {
                substeps: 40,
                solver_iterations: 4,
                ..ArmParams::default()
            },
        ),
    ];
    let mut episodes = Vec::new();
    for (name, params) in settings {
        let mut env = ArmEnv::new(
            config.task.clone(),
            config.tissue.build()?,
            ArmModel::default_arm(),
            params,
        )?;
        let start = Instant::now();
        let r = rollout(&mut env, &mut PressureRegulator::tuned(g), 0);
        let wall_s = start.elapsed().as_secs_f64();
        let c = r
            .clinical
            .as_ref()
            .ok_or_else(|| anyhow::anyhow!("no clinical outcome"))?;
        let p = env.world().params();
        let e = ArmEpisode {
            setting: name.into(),
            substep_s: env.world().dt_s(),
            substeps_per_step: p.substeps,
            solver_iterations: p.solver_iterations,
            j_s: r.j,
            lost_time_s: c.lost_time_s,
            infarct_probability: c.infarct_probability,
            limit_breaches: r.limit_breaches,
            success: r.success,
            simulated_s: r.steps.len() as f64 * config.task.ts_s,
            wall_s,
        };
        println!(
            "{name:10} J {:9.3} s  lost {:5.0} s  p_infarct {:.5}  breaches {}  success {}  {:.0} s simulated in {wall_s:.2} s wall",
            e.j_s, e.lost_time_s, e.infarct_probability, e.limit_breaches, e.success, e.simulated_s
        );
        episodes.push(e);
    }
    let mut kinematic = KinematicEnv::new(config.task.clone(), config.tissue.build()?);
    let kinematic_j_s = rollout(&mut kinematic, &mut PressureRegulator::tuned(g), 0).j;
    let report = ClinicalArmReport {
        provenance,
        kinematic_j_s,
        settings: episodes,
    };
    neuroretract::bench::results::write(&out, &report, force, "--out")?;
    println!(
        "{}",
        neuroretract::bench::results::clinical_arm::render(&report)
    );
    eprintln!("wrote {}", out.display());
    Ok(())
}
