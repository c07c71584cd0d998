//! The `surgery-v2` belief planner: how much the flow monitor tells about
//! the hidden sensitivity (the posterior's spread after N readings on the
//! training patients, the blade at the tuned hold), and the tuning grid
//! `bench tune surgery-v2` searches, on the training patients (seeds
//! 0-399). Held-out patients are not read.
//!
//! `cargo run --release -p experiments -- surgery_v2_belief [--patients N] [--no-grid]`

use neuroretract::bench::{Suite, Yardsticks};
use neuroretract::env::EnvKind;
use neuroretract::surgery::belief::{tune_grid, BeliefParams, BeliefPlanner};
use neuroretract::surgery::{par_map, run, SurgeryController, SurgeryObs};
use neuroretract::task::Procedure;

/// After how many readings the posterior is read.
const AFTER: [usize; 5] = [1, 5, 10, 30, 100];

struct Probe {
    planner: BeliefPlanner,
    s_true: f64,
    /// Per entry of `AFTER`: (sd of ln s, mass within 25% of the truth,
    /// the truth inside the 5-95% interval).
    seen: Vec<Option<(f64, f64, bool)>>,
}

impl SurgeryController for Probe {
    fn reset(&mut self) {
        self.planner.reset();
        self.seen = vec![None; AFTER.len()];
    }
    fn act(&mut self, o: &SurgeryObs) -> f64 {
        let v = self.planner.act(o);
        let b = &self.planner.belief;
        for (k, &n) in AFTER.iter().enumerate() {
            if self.planner.readings == n && self.seen[k].is_none() {
                let inside = b.quantile(0.05) <= self.s_true * 1.0001
                    && b.quantile(0.95) >= self.s_true * 0.9999;
                self.seen[k] = Some((b.sd_ln(), b.mass_near(self.s_true, 1.25), inside));
            }
        }
        v
    }
}

/// The planner, counting the steps it spends releasing.
struct Counting(BeliefPlanner, usize);

impl SurgeryController for Counting {
    fn reset(&mut self) {
        self.0.reset();
        self.1 = 0;
    }
    fn act(&mut self, o: &SurgeryObs) -> f64 {
        let v = self.0.act(o);
        self.1 += usize::from(self.0.releasing());
        v
    }
}

pub fn main() -> anyhow::Result<()> {
    let suite = Suite::SurgeryV2;
    let file = Yardsticks::load_for(suite, EnvKind::Kinematic)?;
    let hold = file.params.hold_m.expect("the file has the hold");
    let config = suite.config();
    let spec = config
        .task
        .clinical
        .and_then(|c| c.surgery)
        .expect("surgery");
    let area = config.tissue.area_m2;
    let w = suite.harm_weight_s().unwrap_or(0.0);
    let n = crate::flag::<usize>("--patients")?.unwrap_or(suite.training_patients() as usize);
    let seeds: Vec<u64> = suite.training().into_iter().take(n).collect();
    let hold_only = BeliefParams {
        risk_threshold: 1.0,
        lookahead_s: 0.0,
    };
    // The posterior at the hold (threshold 1: the planner never releases).
    let rows = par_map(&spec, &seeds, |e, &seed| {
        let s_true = Procedure::draw(&spec, seed).sensitivity();
        let mut p = Probe {
            planner: BeliefPlanner::new(&spec, area, hold, hold_only).expect("valid"),
            s_true,
            seen: vec![None; AFTER.len()],
        };
        run(e, &mut p, seed, w);
        (s_true, p.seen)
    });
    println!(
        "Posterior over the sensitivity at the hold ({hold} m), {} training patients; prior sd of ln s {:.3}:\n",
        seeds.len(),
        (spec.literature.expect("v2").tolerance_spread.ln()) / 12f64.sqrt()
    );
    println!("| patients | readings | n | sd of ln s (mean) | mass within 25% of the truth (mean) | truth in the 5-95% interval |");
    println!("|---|---|---|---|---|---|");
    for (group, keep) in [
        ("all", Box::new(|_: f64| true) as Box<dyn Fn(f64) -> bool>),
        ("s > 1.5", Box::new(|s: f64| s > 1.5)),
        ("s <= 1", Box::new(|s: f64| s <= 1.0)),
    ] {
        for (k, &after) in AFTER.iter().enumerate() {
            let got: Vec<(f64, f64, bool)> = rows
                .iter()
                .filter(|(s, _)| keep(*s))
                .filter_map(|(_, seen)| seen[k])
                .collect();
            if got.is_empty() {
                continue;
            }
            let m = got.len() as f64;
            println!(
                "| {group} | {after} | {} | {:.3} | {:.3} | {:.1}% |",
                got.len(),
                got.iter().map(|g| g.0).sum::<f64>() / m,
                got.iter().map(|g| g.1).sum::<f64>() / m,
                100.0 * got.iter().filter(|g| g.2).count() as f64 / m
            );
        }
    }
    if std::env::args().any(|a| a == "--no-grid") {
        return Ok(());
    }
    println!(
        "\nThe tuning grid (mean J on the {} training patients):\n",
        seeds.len()
    );
    println!("| risk_threshold | lookahead_s | J mean (s) |");
    println!("|---|---|---|");
    let t0 = std::time::Instant::now();
    let grid = tune_grid(&spec, area, hold, &seeds, w)?;
    for (p, j) in &grid {
        println!("| {} | {} | {j:.3} |", p.risk_threshold, p.lookahead_s);
    }
    eprintln!("grid in {:.0} s", t0.elapsed().as_secs_f64());
    println!("\nThe books of three grid points on the training patients:\n");
    println!("| risk_threshold | lookahead_s | J mean (s) | lost (s) | infarcts (criterion) | steps releasing |");
    println!("|---|---|---|---|---|---|");
    for (r, l) in [(1.0, 0.0), (0.1, 120.0), (0.01, 240.0)] {
        let params = BeliefParams {
            risk_threshold: r,
            lookahead_s: l,
        };
        let planner = BeliefPlanner::new(&spec, area, hold, params)?;
        let o = par_map(&spec, &seeds, |e, &seed| {
            let mut c = Counting(planner.clone(), 0);
            let out = run(e, &mut c, seed, w);
            (out, c.1)
        });
        let m = o.len() as f64;
        println!(
            "| {r} | {l} | {:.3} | {:.3} | {:.0} | {} |",
            o.iter().map(|x| x.0.j_s).sum::<f64>() / m,
            o.iter().map(|x| x.0.lost_s).sum::<f64>() / m,
            o.iter().map(|x| x.0.infarct_criterion).sum::<f64>(),
            o.iter().map(|x| x.1).sum::<usize>()
        );
    }
    Ok(())
}
