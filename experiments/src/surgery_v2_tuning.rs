//! Is the `surgery-v2` population rule tuned on enough patients? The
//! yardsticks of `bench/surgery-v2.json` on the training patients (seeds
//! 0-99, what `bench tune` minimises) beside the held-out ones: a rule whose
//! training infarcts are far rarer than its held-out ones was tuned on too
//! few patients to see its harm. Then, with `--retune N`, the population
//! rule tuned again by the same search on N training patients (seeds
//! 0..N), scored on the held-out patients.
//!
//! `cargo run --release -p experiments -- surgery_v2_tuning [--held-out N] [--retune N]`

use neuroretract::bench::{score, yardstick, Suite, Yardstick, Yardsticks};
use neuroretract::env::EnvKind;
use neuroretract::surgery::rules::{tune, Search};

fn line(name: &str, set: &str, s: &[neuroretract::bench::PatientScore]) {
    let n = s.len() as f64;
    let infarcts = s.iter().filter_map(|p| p.infarct_criterion).sum::<f64>();
    println!(
        "| {name} | {set} | {} | {:.1} | {:.1} | {:.0} ({:.1}%) |",
        s.len(),
        s.iter().map(|p| p.j).sum::<f64>() / n,
        s.iter().filter_map(|p| p.lost_s).sum::<f64>() / n,
        infarcts,
        100.0 * infarcts / n,
    );
}

pub fn main() -> anyhow::Result<()> {
    let suite = Suite::SurgeryV2;
    let held_out = crate::flag::<usize>("--held-out")?.unwrap_or(1000);
    let file = Yardsticks::load_for(suite, EnvKind::Kinematic)?;
    let train = suite.training();
    let test = suite.held_out(held_out);
    println!("| yardstick | patients | n | J mean (s) | lost (s) | infarcts (criterion) |");
    println!("|---|---|---|---|---|---|");
    for y in [Yardstick::Hold, Yardstick::PopulationRule, Yardstick::Mpc] {
        let make = |e: &dyn neuroretract::env::Env| yardstick(suite, y, &file.params, e);
        line(
            y.name(),
            "training",
            &score(suite, EnvKind::Kinematic, &train, &make)?,
        );
        line(
            y.name(),
            "held-out",
            &score(suite, EnvKind::Kinematic, &test, &make)?,
        );
    }
    if let Some(n) = crate::flag::<usize>("--retune")? {
        let config = suite.config();
        let spec = config
            .task
            .clinical
            .and_then(|c| c.surgery)
            .expect("surgery");
        let w = suite.harm_weight_s().unwrap_or(0.0);
        let seeds: Vec<u64> = (0..n as u64).collect();
        let mut env = neuroretract::surgery::kinematic_env(&spec)?;
        let t0 = std::time::Instant::now();
        let tuned = tune(
            &mut env,
            &seeds,
            w,
            Search {
                restarts: 3,
                samples: 40,
                refine: 4,
                seed: 7,
            },
        );
        eprintln!(
            "retuned on {n} patients in {:.0} s: {:?}",
            t0.elapsed().as_secs_f64(),
            tuned.params
        );
        let mut params = file.params.clone();
        params.population_rule = Some(tuned.params);
        let make = |e: &dyn neuroretract::env::Env| {
            yardstick(suite, Yardstick::PopulationRule, &params, e)
        };
        line(
            &format!("population-rule tuned on {n}"),
            "training",
            &score(suite, EnvKind::Kinematic, &train, &make)?,
        );
        line(
            &format!("population-rule tuned on {n}"),
            "held-out",
            &score(suite, EnvKind::Kinematic, &test, &make)?,
        );
    }
    Ok(())
}
