//! Why no controller's median `J` over the best baseline's falls below 1 on
//! `clinical-robust`: on the drawn patients, how often the best successful
//! baseline (Eq. 1 through the shield, the PI regulator, practice) pays
//! (almost) no ischaemic harm, so that its `J` is its lost time alone; riding
//! the pressure limit, which Eq. 1 and the PI regulator do, is the fastest
//! opening the limit allows.
//!
//! `cargo run --release -p experiments -- clinical_robust_bounds [PATIENTS]`

use neuroretract::config::Config;
use neuroretract::control::{rollout, ClinicalGeometry, Eq1, PressureRegulator, Schedule};
use neuroretract::env::KinematicEnv;
use neuroretract::task::Preset;

pub fn main() -> anyhow::Result<()> {
    let patients: u64 = match crate::args().nth(1) {
        Some(a) => a
            .parse()
            .map_err(|e| anyhow::anyhow!("PATIENTS {a:?}: {e}"))?,
        None => 1000,
    };
    let c = Config::preset(Preset::ClinicalRobust);
    let mut env = KinematicEnv::new(c.task.clone(), c.tissue.build()?)
        .with_randomization(c.randomization.clone());
    let g = ClinicalGeometry::of(&c.task, c.tissue.area_m2)
        .ok_or_else(|| anyhow::anyhow!("not a clinical task"))?;
    let horizon_s = c.task.horizon_steps as f64 * c.task.ts_s;
    let mut harms = Vec::new();
    for seed in 0..patients {
        let runs = [
            rollout(&mut env, &mut Eq1::for_task(&c.task), seed),
            rollout(&mut env, &mut PressureRegulator::tuned(g), seed),
            rollout(&mut env, &mut Schedule::practice_tuned(g, horizon_s), seed),
        ];
        let best = runs
            .iter()
            .filter(|r| r.success)
            .min_by(|a, b| a.j.total_cmp(&b.j));
        if let Some(b) = best {
            let lost = b.clinical.as_ref().map_or(0.0, |o| o.lost_time_s);
            harms.push(b.j - lost);
        }
    }
    if harms.is_empty() {
        println!("{patients} patients, none with a successful baseline");
        return Ok(());
    }
    harms.sort_by(f64::total_cmp);
    let q = |p: f64| harms[((harms.len() - 1) as f64 * p) as usize];
    let harmless = harms.iter().filter(|&&h| h < 0.5).count();
    println!(
        "{patients} patients, {} with a successful baseline; its harm (J - lost time) is \
         below 0.5 s on {harmless} ({:.1}%); harm p50 {:.3} s, p75 {:.3} s, p90 {:.3} s, max {:.1} s",
        harms.len(),
        100.0 * harmless as f64 / harms.len().max(1) as f64,
        q(0.5),
        q(0.75),
        q(0.9),
        q(1.0),
    );
    Ok(())
}
