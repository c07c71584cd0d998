//! The surgery yardsticks through the rapier arm: the best constant hold,
//! the population rule and the MPC estimator, tuned on the kinematic
//! model's training patients 0-99, then each run on the same held-out
//! patients (seeds 1,000,000 on) in the kinematic model and through the arm
//! (the project URDF, its resolved-rate law and guard, the rapier contact).
//! The report keeps every procedure's outcome; the page derives the tables,
//! the orderings and the patient-by-patient agreement from them. Written by
//! `cargo run --release -p experiments -- surgery_arm --deep --patients 16`
//! (`bench/results/surgery_arm.json`); rendered as
//! `docs/results/surgery_arm.md`.

use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::Provenance;
use crate::stats::{mean, percentile};
use crate::surgery::rules::RuleParams;
use crate::surgery::SurgeryOutcome;
use crate::Result;

/// The report's file name in `bench/results/`.
pub const JSON: &str = "surgery_arm.json";

/// Two procedures' `J` within this many seconds of each other are a tie
/// when a patient's winner is counted (modelling choice: a second is under
/// the benchmark's one-second control resolution of lost time).
pub const TIE_S: f64 = 1.0;

/// Two yardsticks' statistics within this many seconds are equal in the
/// orderings (modelling choice, as [`TIE_S`], halved for a mean over
/// patients).
pub const ORDER_TIE_S: f64 = 0.5;

/// The tuning, the held-out patients and every procedure.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SurgeryArmReport {
    /// Where it ran.
    pub provenance: Provenance,
    /// The surgery variant: `deep` (`SurgerySpec::deep_phases`) or
    /// `sourced defaults` (`SurgerySpec::default`).
    pub variant: String,
    /// The arm's physics step, s.
    pub physics_step_s: f64,
    /// The lost time a certain infarct costs, s.
    pub harm_weight_s: f64,
    /// The training patients' seeds the yardsticks were tuned on
    /// (`0..training_patients`).
    pub training_patients: u64,
    /// The held-out patients' seeds, in order (every controller's outcomes
    /// follow this order).
    pub test_seeds: Vec<u64>,
    /// Wall time of the three tunings together, s.
    pub tuning_wall_s: f64,
    /// The best constant hold's displacement, m.
    pub hold_m: f64,
    /// The population rule's tuned freedoms.
    pub population_rule: RuleParams,
    /// The MPC estimator's tuned hold offset, m.
    pub mpc_offset_m: f64,
    /// The MPC estimator's tuned perfusion margin, mmHg.
    pub mpc_margin_mmhg: f64,
    /// The yardsticks, in the order hold, population rule, MPC.
    pub controllers: Vec<ArmController>,
    /// Wall time of the whole run, s.
    pub wall_s: f64,
}

/// One yardstick's procedures on both models.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ArmController {
    /// Its name in the tables.
    pub name: String,
    /// Its short name in the orderings and agreements.
    pub short: String,
    /// One outcome per held-out patient in the kinematic model.
    pub kinematic: Vec<SurgeryOutcome>,
    /// One outcome per held-out patient through the arm.
    pub arm: Vec<SurgeryOutcome>,
    /// Wall time per procedure through the arm, s (two procedures ran at
    /// once: twice the elapsed time over the patients).
    pub arm_wall_per_procedure_s: f64,
}

/// Which of two procedures did better: -1 the first, 1 the second, 0 a tie
/// within [`TIE_S`].
fn winner(a: &SurgeryOutcome, b: &SurgeryOutcome) -> i32 {
    let d = a.j_s - b.j_s;
    if d.abs() <= TIE_S {
        0
    } else {
        d.signum() as i32
    }
}

/// On how many patients the two models agree on the winner of yardsticks
/// `a` and `b` (or both call it a tie).
pub fn agreement(a: &ArmController, b: &ArmController) -> usize {
    (0..a.kinematic.len().min(a.arm.len()))
        .filter(|&k| winner(&a.kinematic[k], &b.kinematic[k]) == winner(&a.arm[k], &b.arm[k]))
        .count()
}

/// The yardsticks ordered by `stat` of their `J` on `model`'s outcomes,
/// ties within [`ORDER_TIE_S`] written `=`.
fn order(
    controllers: &[ArmController],
    model: fn(&ArmController) -> &[SurgeryOutcome],
    stat: &dyn Fn(&[f64]) -> f64,
) -> String {
    let mut k: Vec<(f64, &str)> = controllers
        .iter()
        .map(|c| {
            let j: Vec<f64> = model(c).iter().map(|o| o.j_s).collect();
            (stat(&j), c.short.as_str())
        })
        .collect();
    k.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut line = String::new();
    for (n, &(j, name)) in k.iter().enumerate() {
        if n > 0 {
            line += if j - k[n - 1].0 <= ORDER_TIE_S {
                " = "
            } else {
                " < "
            };
        }
        line += name;
    }
    line
}

fn model_table(
    s: &mut String,
    r: &SurgeryArmReport,
    model: fn(&ArmController) -> &[SurgeryOutcome],
) {
    let _ = writeln!(
        s,
        "| controller | J mean (s) | J p50 (s) | J p95 (s) | infarct (criterion) | lost (s) | \
         releases (mean) | peak pressure max (mmHg) | breaches | NaN |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
    );
    for c in &r.controllers {
        let o = model(c);
        let j: Vec<f64> = o.iter().map(|o| o.j_s).collect();
        let _ = writeln!(
            s,
            "| {} | {:.1} | {:.1} | {:.1} | {:.3} | {:.1} | {:.2} | {:.2} | {} | {} |",
            c.name,
            mean(&j),
            percentile(&j, 0.5),
            percentile(&j, 0.95),
            mean(&o.iter().map(|o| o.infarct_criterion).collect::<Vec<_>>()),
            mean(&o.iter().map(|o| o.lost_s).collect::<Vec<_>>()),
            mean(&o.iter().map(|o| o.releases as f64).collect::<Vec<_>>()),
            o.iter()
                .map(|o| crate::tissue::pa_to_mmhg(o.peak_pressure_pa))
                .fold(0.0_f64, f64::max),
            o.iter().map(|o| o.breaches).sum::<u32>(),
            o.iter().filter(|o| o.nan).count(),
        );
    }
    let _ = writeln!(
        s,
        "\nOrder by mean J: {}; by median J: {} (within {ORDER_TIE_S} s: =)\n",
        order(&r.controllers, model, &|v| mean(v)),
        order(&r.controllers, model, &|v| percentile(v, 0.5)),
    );
}

/// The page, from `surgery_arm.json` in `dir`.
pub fn page(dir: &Path) -> Result<String> {
    let r: SurgeryArmReport = super::load(&dir.join(JSON))?;
    Ok(render(&r))
}

/// The page of report `r`.
pub fn render(r: &SurgeryArmReport) -> String {
    let n = r.test_seeds.len();
    let mut s = String::from("# The surgery yardsticks through the arm\n\n");
    let _ = writeln!(
        s,
        "{}\n",
        r.provenance.line("bench/results/surgery_arm.json")
    );
    let first = r.test_seeds.first().copied().unwrap_or(0);
    let last = r.test_seeds.last().copied().unwrap_or(0);
    let p = &r.population_rule;
    let _ = writeln!(
        s,
        "The {} surgery variant. The best constant hold, the population rule and the MPC \
         estimator are tuned on the kinematic model's training patients 0-{} (as in \
         `surgery_need`; {:.0} s of wall time for the three), then each runs the same {n} \
         held-out patients (seeds {first}-{last}) in the kinematic model and through the rapier \
         arm (the project URDF, its resolved-rate law and guard, the rapier contact) at a \
         {} ms physics step. Harm weight {:.0} min. The whole run took {:.0} min. What the \
         yardsticks are is on [the surgery task](../task_surgery.md).\n\n\
         Tuned: hold at {:.2} mm; MPC hold offset {:.0} mm, perfusion margin {} mmHg; \
         population rule hold offset {:.2} mm, release depth {:.2} mm, perfusion margin {:.2} \
         mmHg, pressure cap {:.2} mmHg, release every {:.1} s for {:.1} s, gain {} 1/s.\n",
        r.variant,
        r.training_patients.saturating_sub(1),
        r.tuning_wall_s,
        r.physics_step_s * 1e3,
        r.harm_weight_s / 60.0,
        r.wall_s / 60.0,
        r.hold_m * 1e3,
        r.mpc_offset_m * 1e3,
        r.mpc_margin_mmhg,
        p.hold_offset_m * 1e3,
        p.release_depth_m * 1e3,
        p.rpp_margin_mmhg,
        p.pressure_cap_mmhg,
        p.release_every_s,
        p.release_for_s,
        p.gain_1_s,
    );
    s += "## The kinematic model\n\n";
    model_table(&mut s, r, |c| &c.kinematic);
    s += "## Through the arm\n\n";
    model_table(&mut s, r, |c| &c.arm);
    s += "## The two models, patient by patient\n\n\
          | controller | median J arm / kinematic | largest J difference (s) | arm wall per \
          procedure (s) |\n|---|---:|---:|---:|\n";
    for c in &r.controllers {
        let ratio: Vec<f64> = c
            .kinematic
            .iter()
            .zip(&c.arm)
            .map(|(k, a)| a.j_s / k.j_s.max(1.0))
            .collect();
        let diff = c
            .kinematic
            .iter()
            .zip(&c.arm)
            .map(|(k, a)| (a.j_s - k.j_s).abs())
            .fold(0.0_f64, f64::max);
        let _ = writeln!(
            s,
            "| {} | {:.3} | {diff:.1} | {:.1} |",
            c.name,
            percentile(&ratio, 0.5),
            c.arm_wall_per_procedure_s
        );
    }
    s += "\n";
    for (i, a) in r.controllers.iter().enumerate() {
        for b in &r.controllers[i + 1..] {
            let _ = writeln!(
                s,
                "- {} against {}: the two models agree on the winner (or a tie within {TIE_S} \
                 s) on {} of {n} patients",
                a.short,
                b.short,
                agreement(a, b)
            );
        }
    }
    s += "\nA ratio divides by the kinematic `J` or 1 s, whichever is larger. The wall \
          times are of a 2-core machine running two procedures at once.\n";
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn outcome(j_s: f64) -> SurgeryOutcome {
        SurgeryOutcome {
            j_s,
            lost_s: j_s,
            peak_pressure_pa: 50.0 * crate::tissue::PA_PER_MMHG,
            ..SurgeryOutcome::default()
        }
    }

    fn controller(short: &str, kin: &[f64], arm: &[f64]) -> ArmController {
        ArmController {
            name: short.into(),
            short: short.into(),
            kinematic: kin.iter().map(|&j| outcome(j)).collect(),
            arm: arm.iter().map(|&j| outcome(j)).collect(),
            arm_wall_per_procedure_s: 60.0,
        }
    }

    #[test]
    fn the_page_counts_agreement_and_orders_by_its_data() {
        // Patient 0: a wins in both models; patient 1: a wins kinematic, b
        // through the arm (disagree); patient 2: a tie within 1 s in both.
        let a = controller("a", &[10.0, 10.0, 20.0], &[12.0, 40.0, 20.5]);
        let b = controller("b", &[30.0, 20.0, 20.8], &[35.0, 25.0, 20.0]);
        assert_eq!(agreement(&a, &b), 2);
        let r = SurgeryArmReport {
            provenance: Provenance::here("test"),
            variant: "deep".into(),
            physics_step_s: 0.002,
            harm_weight_s: 3600.0,
            training_patients: 100,
            test_seeds: vec![1_000_000, 1_000_001, 1_000_002],
            tuning_wall_s: 1.0,
            hold_m: 0.013,
            population_rule: RuleParams {
                hold_offset_m: 0.0,
                release_depth_m: 0.0,
                rpp_margin_mmhg: 10.0,
                pressure_cap_mmhg: 60.0,
                release_every_s: 0.0,
                release_for_s: 0.0,
                gain_1_s: 0.5,
            },
            mpc_offset_m: 0.006,
            mpc_margin_mmhg: 10.0,
            controllers: vec![a, b],
            wall_s: 120.0,
        };
        let page = render(&r);
        assert!(page.contains("on 2 of 3 patients"), "{page}");
        // Kinematic means 13.3 and 23.6: a < b; arm means 24.2 and 26.7.
        assert!(page.contains("| a | 13.3 | 10.0 | 20.0 |"), "{page}");
        assert!(page.contains("Order by mean J: a < b"), "{page}");
        // The largest per-patient difference is a's 30 s on patient 1.
        assert!(page.contains("| a | 1.200 | 30.0 | 60.0 |"), "{page}");
    }
}
