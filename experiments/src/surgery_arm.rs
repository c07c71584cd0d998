//! The surgery benchmark's yardsticks through the rapier arm: does the
//! kinematic model's ordering hold in the co-simulation?
//!
//! The best constant hold, the population rule and the MPC estimator are
//! tuned on the kinematic model's training patients 0-99, as in
//! `surgery_need`, then each runs the same held-out patients (seeds
//! 1,000,000 on) on the kinematic model and through the arm (the project
//! URDF, its resolved-rate law and guard, the rapier contact). Writes every
//! procedure's outcome to the report `bench/results/surgery_arm.json`
//! ([`neuroretract::bench::results::surgery_arm`]), whose page (a table per
//! model, the order of the three by mean and median `J`, how often the two
//! models agree on which of two yardsticks wins a patient) it also prints.
//!
//! `cargo run --release -p experiments -- surgery_arm [--deep] [--patients N] [--physics-step-s S] [--out FILE] [--force]`
//!
//! Defaults: the sourced surgery defaults, 20 patients, a 2 ms physics step
//! (a procedure through the arm took 43 s of wall time alone and 65-72 s
//! two at a time on this 2-core host; 1 ms doubles it). The shipped report
//! is `--deep --patients 16`.

use std::time::Instant;

use neuroretract::bench::results::surgery_arm::{self, ArmController, SurgeryArmReport};
use neuroretract::config::ArmConfig;
use neuroretract::env::Env;
use neuroretract::surgery::rules::{
    tune, tune_hold, tune_mpc, ConstantPosition, Mpc, ReactiveRule, RuleParams, POPULATION_SEARCH,
};
use neuroretract::surgery::{
    kinematic_env, par_map, par_map_with, run, SurgeryOutcome, SurgerySpec,
};

/// One yardstick, built afresh for each procedure.
#[derive(Clone)]
enum Yardstick {
    Hold(f64),
    Rule(RuleParams),
    Mpc(neuroretract::tissue::Tissue, f64, f64),
}

impl Yardstick {
    fn run(&self, env: &mut dyn Env, seed: u64, harm_weight_s: f64) -> SurgeryOutcome {
        match self {
            Self::Hold(v) => run(env, &mut ConstantPosition(*v), seed, harm_weight_s),
            Self::Rule(p) => run(env, &mut ReactiveRule::new(*p), seed, harm_weight_s),
            Self::Mpc(t, off, margin) => run(
                env,
                &mut Mpc::new(t.clone(), *off, *margin),
                seed,
                harm_weight_s,
            ),
        }
    }
}

pub fn main() -> anyhow::Result<()> {
    let start = Instant::now();
    let (out, force, provenance) = crate::report_target(surgery_arm::JSON)?;
    let deep = crate::args().any(|a| a == "--deep");
    let spec = if deep {
        SurgerySpec::deep_phases()
    } else {
        SurgerySpec::default()
    };
    let n_test: u64 = crate::flag("--patients")?.unwrap_or(20);
    if n_test == 0 {
        anyhow::bail!("--patients 0: needs at least one patient");
    }
    let physics_step_s: f64 = crate::flag("--physics-step-s")?.unwrap_or(0.002);
    let mut config = neuroretract::surgery::config(&spec);
    config.arm = ArmConfig { physics_step_s };
    config.validate()?;
    let harm_weight_s = config.task.clinical.map_or(3600.0, |c| c.harm_weight_s);
    let training_patients = 100;
    let train: Vec<u64> = (0..training_patients).collect();
    let test: Vec<u64> = (1_000_000..1_000_000 + n_test).collect();

    // Tuned on the kinematic model's training patients, as `surgery_need`.
    let (hold, _) = tune_hold(&spec, &train, harm_weight_s);
    let mut env = kinematic_env(&spec)?;
    let pop = tune(&mut env, &train, harm_weight_s, POPULATION_SEARCH);
    let nominal = env.core().nominal_tissue().clone();
    let ((m_off, m_margin), _) = tune_mpc(&spec, &nominal, &train, harm_weight_s);
    let tuning_wall_s = start.elapsed().as_secs_f64();
    eprintln!(
        "[{tuning_wall_s:.0} s] tuned: hold {:.2} mm; population rule {:?}; MPC offset {:.0} mm, margin {m_margin} mmHg",
        hold * 1e3,
        pop.params,
        m_off * 1e3
    );
    let yardsticks = [
        (
            format!("best constant action (hold at {:.2} mm)", hold * 1e3),
            "hold",
            Yardstick::Hold(hold),
        ),
        (
            "population rule".to_string(),
            "population rule",
            Yardstick::Rule(pop.params),
        ),
        (
            format!(
                "MPC estimator (offset {:.0} mm, margin {m_margin:.0} mmHg)",
                m_off * 1e3
            ),
            "MPC",
            Yardstick::Mpc(nominal, m_off, m_margin),
        ),
    ];

    let mut controllers = Vec::new();
    for (name, short, y) in &yardsticks {
        let kinematic = par_map(&spec, &test, |e, &s| y.run(e, s, harm_weight_s));
        let t = Instant::now();
        let arm = par_map_with(
            &test,
            || neuroretract::env::build::arm(&config, None),
            |e, &s| y.run(e, s, harm_weight_s),
        )?;
        // Two threads: each procedure's wall time is twice the share.
        let wall = 2.0 * t.elapsed().as_secs_f64() / n_test as f64;
        eprintln!(
            "[{:.0} s] {name}: through the arm, {wall:.1} s of wall time per procedure",
            start.elapsed().as_secs_f64()
        );
        controllers.push(ArmController {
            name: name.clone(),
            short: (*short).to_string(),
            kinematic,
            arm,
            arm_wall_per_procedure_s: wall,
        });
    }
    let report = SurgeryArmReport {
        provenance,
        variant: if deep { "deep" } else { "sourced defaults" }.to_string(),
        physics_step_s,
        harm_weight_s,
        training_patients,
        test_seeds: test,
        tuning_wall_s,
        hold_m: hold,
        population_rule: pop.params,
        mpc_offset_m: m_off,
        mpc_margin_mmhg: m_margin,
        controllers,
        wall_s: start.elapsed().as_secs_f64(),
    };
    neuroretract::bench::results::write(&out, &report, force, "--out")?;
    println!("{}", surgery_arm::render(&report));
    eprintln!(
        "[{:.0} s] done; wrote {}",
        start.elapsed().as_secs_f64(),
        out.display()
    );
    Ok(())
}
