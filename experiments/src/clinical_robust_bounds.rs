//! Why no controller's median `J` over the best baseline's falls below 1 on
//! `clinical-robust`, and where the misses come from: on the drawn
//! patients, how often the best successful baseline (Eq. 1 through the
//! shield, the PI regulator, practice) pays (almost) no ischaemic harm, so
//! that its `J` is its lost time alone (riding the pressure limit, which
//! Eq. 1 and the PI regulator do, is the fastest opening the limit allows);
//! how many patients can hold the working window's lower edge under the
//! limit even fully relaxed; and the PI regulator's success with 60- and
//! 90-min horizons. Writes the typed report
//! `bench/results/clinical_bounds.json`
//! ([`neuroretract::bench::results::clinical_bounds`]), whose page it also
//! prints.
//!
//! `cargo run --release -p experiments -- clinical_robust_bounds
//! [--patients N] [--out FILE] [--force]` (1000 patients by default)

use neuroretract::bench::results::clinical_bounds::{
    BaselineSuccesses, ClinicalBoundsReport, HarmSummary, HorizonRow,
};
use neuroretract::config::Config;
use neuroretract::control::{rollout, ClinicalGeometry, Eq1, PressureRegulator, Schedule};
use neuroretract::env::{Env, KinematicEnv};
use neuroretract::task::Preset;

use crate::flag;

/// The harm below which the best baseline's `J` counts as its lost time
/// alone, s: half a control step (a modelling choice of the count).
const HARMLESS_S: f64 = 0.5;

/// The longer horizons the PI regulator is run with, control steps of 1 s
/// (60 and 90 min).
const LONGER_HORIZONS: [usize; 2] = [3600, 5400];

pub fn main() -> anyhow::Result<()> {
    let (out, force, provenance) =
        crate::report_target(neuroretract::bench::results::clinical_bounds::JSON)?;
    let patients: u64 = flag("--patients")?.unwrap_or(1000);
    if patients == 0 {
        anyhow::bail!("--patients 0: at least one patient is drawn");
    }
    let c = Config::preset(Preset::ClinicalRobust);
    let spec = c
        .task
        .clinical
        .ok_or_else(|| anyhow::anyhow!("not a clinical task"))?;
    let mut env = KinematicEnv::new(c.task.clone(), c.tissue.build()?)
        .with_randomization(c.randomization.clone());
    let g = ClinicalGeometry::of(&c.task, c.tissue.area_m2)
        .ok_or_else(|| anyhow::anyhow!("not a clinical task"))?;
    let horizon_s = c.task.horizon_steps as f64 * c.task.ts_s;
    let names = ["Eq. 1", "pressure PI (tuned)", "practice (tuned)"];
    let mut successes = [0usize; 3];
    let mut harms = Vec::new();
    let (mut openable, mut served_unopenable) = (0, 0);
    for seed in 0..patients {
        let runs = [
            rollout(&mut env, &mut Eq1::for_task(&c.task), seed),
            rollout(&mut env, &mut PressureRegulator::tuned(g), seed),
            rollout(&mut env, &mut Schedule::practice_tuned(g, horizon_s), seed),
        ];
        for (n, r) in successes.iter_mut().zip(&runs) {
            *n += usize::from(r.success);
        }
        // The drawn patient's tissue (the last reset drew it from `seed`).
        let tissue = env
            .tissue()
            .ok_or_else(|| anyhow::anyhow!("the kinematic model has no tissue"))?;
        let relaxed_ok = tissue.relaxed_pressure_pa(spec.exposure_m - spec.exposure_tolerance_m)
            <= c.task.pressure_limit_pa;
        openable += usize::from(relaxed_ok);
        let best = runs
            .iter()
            .filter(|r| r.success)
            .min_by(|a, b| a.j.total_cmp(&b.j));
        if let Some(b) = best {
            let lost = b.clinical.as_ref().map_or(0.0, |o| o.lost_time_s);
            harms.push(b.j - lost);
            served_unopenable += usize::from(!relaxed_ok);
        }
    }
    if harms.is_empty() {
        anyhow::bail!("{patients} patients, none with a successful baseline");
    }
    harms.sort_by(f64::total_cmp);
    let q = |p: f64| harms[((harms.len() - 1) as f64 * p) as usize];
    let harm = HarmSummary {
        threshold_s: HARMLESS_S,
        below_threshold: harms.iter().filter(|&&h| h < HARMLESS_S).count(),
        p50_s: q(0.5),
        p75_s: q(0.75),
        p90_s: q(0.9),
        max_s: q(1.0),
    };
    eprintln!("{} with a successful baseline; harm {harm:?}", harms.len());

    let mut pi_by_horizon = vec![HorizonRow {
        horizon_steps: c.task.horizon_steps,
        successes: successes[1],
    }];
    for steps in LONGER_HORIZONS {
        let mut task = c.task.clone();
        task.horizon_steps = steps;
        let mut long =
            KinematicEnv::new(task, c.tissue.build()?).with_randomization(c.randomization.clone());
        let ok = (0..patients)
            .filter(|&seed| rollout(&mut long, &mut PressureRegulator::tuned(g), seed).success)
            .count();
        eprintln!("PI at {steps} steps: {ok} of {patients}");
        pi_by_horizon.push(HorizonRow {
            horizon_steps: steps,
            successes: ok,
        });
    }

    let report = ClinicalBoundsReport {
        provenance,
        patients: patients as usize,
        horizon_steps: c.task.horizon_steps,
        baselines: names
            .iter()
            .zip(successes)
            .map(|(n, k)| BaselineSuccesses {
                controller: (*n).into(),
                successes: k,
            })
            .collect(),
        baseline_successes: harms.len(),
        harm,
        relaxed_openable: openable,
        baseline_successes_not_relaxed_openable: served_unopenable,
        pi_by_horizon,
    };
    neuroretract::bench::results::write(&out, &report, force, "--out")?;
    println!(
        "{}",
        neuroretract::bench::results::clinical_bounds::render(&report)
    );
    eprintln!("wrote {}", out.display());
    Ok(())
}
