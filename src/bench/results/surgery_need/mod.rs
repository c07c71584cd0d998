//! Does the surgery benchmark need a learner? The yardsticks (the best
//! constant hold, the 20 mmHg rule, the population rule, the MPC
//! estimator) on held-out patients, and on the first of them (the searched
//! patients) the rule tuned on each patient and the oracle, at each harm
//! weight; with the oracle's restart agreement, the MPC's stiffness-estimate
//! error and the benchmark's two goal inequalities as computed numbers.
//! Written by `cargo run --release -p experiments -- surgery_need`
//! (`bench/results/surgery_need.json`, rendered as
//! `docs/results/surgery_need.md`) and `... surgery_need --deep --headline`
//! (`bench/results/surgery_need_deep.json`, `docs/results/surgery_need_deep.md`).

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::Provenance;
use crate::Result;

mod page;
use page::render;

/// The defaults' report file name in `bench/results/`.
pub const JSON: &str = "surgery_need.json";
/// The deep variant's (`SurgerySpec::deep_phases`).
pub const JSON_DEEP: &str = "surgery_need_deep.json";

/// The held-out patients of the full measurement (modelling choice: enough
/// for the 5th and 95th percentiles to rest on 50 patients each).
pub const FULL_HELD_OUT_PATIENTS: u64 = 1000;
/// The searched patients of the full measurement (modelling choice: the
/// per-patient searches are the run's cost).
pub const FULL_SEARCHED_PATIENTS: u64 = 100;

/// The goal on the patient-tuned rule: its median `J` at least 10% below the
/// population rule's (the benchmark's test that reading the patient pays).
pub const TUNED_BELOW_POPULATION_GOAL: f64 = 0.10;
/// The goal on the best constant hold: its median `J` at least 15% above the
/// oracle's (the benchmark's test that acting in time pays).
pub const CONSTANT_ABOVE_ORACLE_GOAL: f64 = 0.15;

/// One variant's measurement.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SurgeryNeedReport {
    /// Where it ran.
    pub provenance: Provenance,
    /// The variant: `default` or `deep_phases`.
    pub variant: String,
    /// Training patients (seeds from 0), on which the constant hold, the
    /// population rule and the MPC are tuned.
    pub training_patients: u64,
    /// The first held-out patient's seed.
    pub held_out_first_seed: u64,
    /// Held-out patients (consecutive seeds).
    pub held_out_patients: u64,
    /// The first held-out patients on which the per-patient searches (the
    /// patient-tuned rule, the oracle) run.
    pub searched_patients: u64,
    /// The exposure's pressures on the held-out patients.
    pub exposure: ExposurePressures,
    /// One section per harm weight, in the order run.
    pub weights: Vec<WeightResult>,
    /// The run's wall time, s.
    pub wall_s: f64,
}

/// The contact pressure of each held-out patient's deepest exposure (its
/// drawn tissue at the start of the procedure), and what bounds perfusion.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExposurePressures {
    /// The lowest unrelaxed pressure over the patients, mmHg.
    pub unrelaxed_min_mmhg: f64,
    /// The highest, mmHg.
    pub unrelaxed_max_mmhg: f64,
    /// Its 5th percentile, median and 95th percentile, mmHg.
    pub unrelaxed_p05_p50_p95_mmhg: [f64; 3],
    /// The lowest fully relaxed pressure, mmHg.
    pub relaxed_min_mmhg: f64,
    /// The highest, mmHg.
    pub relaxed_max_mmhg: f64,
    /// Patients whose unrelaxed pressure is over the ceiling.
    pub unrelaxed_over_ceiling: u64,
    /// The ceiling the shield certifies, mmHg.
    pub ceiling_mmhg: f64,
    /// The lowest mean arterial pressure drawn over the patients
    /// (normotensive or hypotensive), mmHg.
    pub lowest_mean_arterial_mmhg: f64,
    /// The criterion's perfusion threshold, mmHg.
    pub rpp_threshold_mmhg: f64,
}

/// The measurement at one harm weight.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WeightResult {
    /// The lost time a certain infarct costs, s.
    pub harm_weight_s: f64,
    /// Whether this is the headline weight.
    pub headline: bool,
    /// The best constant hold position (a grid on the training patients), m.
    pub best_constant_hold_m: f64,
    /// The MPC estimator's hold offset, m.
    pub mpc_offset_m: f64,
    /// The MPC estimator's perfusion margin, mmHg.
    pub mpc_margin_mmhg: f64,
    /// The population rule's search restarts' best mean `J`, s.
    pub population_restarts_j_s: Vec<f64>,
    /// The yardsticks on every held-out patient.
    pub held_out: Vec<ControllerRow>,
    /// Every controller on the searched patients, with the median of `J`
    /// over the oracle's on the same patient.
    pub searched: Vec<ControllerRow>,
    /// The MPC's stiffness-scale estimate at the end against the truth
    /// (relaxation included), on the held-out patients.
    pub mpc_estimate: EstimateError,
    /// How the oracle's search went.
    pub oracle: OracleAgreement,
    /// Searched patients whose patient-tuned rule's restarts agree (the
    /// oracle's tolerance).
    pub tuned_restarts_agree: u64,
    /// The goal inequalities, on the searched patients.
    pub goals: Goals,
}

/// One controller's figures over a set of patients.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ControllerRow {
    /// The controller.
    pub controller: String,
    /// Patients.
    pub patients: u64,
    /// `J`, 5th percentile, s.
    pub j_p05_s: f64,
    /// `J`, median, s.
    pub j_p50_s: f64,
    /// `J`, 95th percentile, s.
    pub j_p95_s: f64,
    /// `J`, mean, s.
    pub j_mean_s: f64,
    /// Median over patients of `J / max(J_oracle, 1 s)` (searched patients
    /// only).
    pub median_j_over_oracle: Option<f64>,
    /// Mean infarct probability by the human criterion.
    pub infarct_criterion: f64,
    /// Mean infarct probability by the dose model.
    pub infarct_p_dose_model: f64,
    /// Fraction of patients whose dose-model probability exceeds 0.5.
    pub injury_dose_model: f64,
    /// Mean lost working time, s.
    pub lost_s: f64,
    /// Mean releases per procedure.
    pub releases: f64,
    /// Steps over the ceiling, summed over the patients.
    pub breaches: u64,
    /// Procedures with a non-finite reading or cost.
    pub nan: u64,
}

/// Relative error of an estimate over the patients (fractions).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EstimateError {
    /// Its median.
    pub median: f64,
    /// Its 95th percentile.
    pub p95: f64,
    /// Patients left out because the truth is undefined there (the model's
    /// pressure at the final position under 1 Pa).
    pub undefined: u64,
}

/// The oracle's restarts on the searched patients.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OracleAgreement {
    /// Restarts agree when their best `J` are within this fraction of the
    /// lowest...
    pub tolerance_fraction: f64,
    /// ... or within this many seconds when the lowest is small, s.
    pub tolerance_floor_s: f64,
    /// Patients on which all four restarts agree.
    pub all_agree: u64,
    /// Patients on which the three warm restarts (constant hold, MPC,
    /// patient-tuned rule) agree.
    pub warm_agree: u64,
    /// Patients whose best schedule came from the constant hold's start.
    pub best_from_constant: u64,
    /// ... from the MPC's.
    pub best_from_mpc: u64,
    /// ... from the patient-tuned rule's.
    pub best_from_tuned: u64,
    /// ... from the uniform draw's.
    pub best_from_uniform: u64,
    /// Patients on which a yardstick's `J` is under the oracle's by more
    /// than `beaten_margin`.
    pub beaten: u64,
    /// That margin, a fraction of the oracle's `J`.
    pub beaten_margin: f64,
}

/// The benchmark's goal inequalities as numbers (medians over the searched
/// patients).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Goals {
    /// The patient-tuned rule's median `J`, s.
    pub tuned_median_j_s: f64,
    /// The population rule's, s.
    pub population_median_j_s: f64,
    /// `1 - tuned / population` (goal: at least
    /// [`TUNED_BELOW_POPULATION_GOAL`]).
    pub tuned_below_population: f64,
    /// The best constant hold's median `J`, s.
    pub constant_median_j_s: f64,
    /// The oracle's, s.
    pub oracle_median_j_s: f64,
    /// `constant / oracle - 1` (goal: at least
    /// [`CONSTANT_ABOVE_ORACLE_GOAL`]).
    pub constant_above_oracle: f64,
}

impl Goals {
    /// The goals from the four medians, s.
    pub fn of(
        tuned_median_j_s: f64,
        population_median_j_s: f64,
        constant_median_j_s: f64,
        oracle_median_j_s: f64,
    ) -> Self {
        Goals {
            tuned_median_j_s,
            population_median_j_s,
            tuned_below_population: 1.0 - tuned_median_j_s / population_median_j_s,
            constant_median_j_s,
            oracle_median_j_s,
            constant_above_oracle: constant_median_j_s / oracle_median_j_s - 1.0,
        }
    }

    /// Whether the patient-tuned rule's goal is met (compared on the
    /// medians, so that a goal met exactly is met).
    pub fn tuned_met(&self) -> bool {
        self.tuned_median_j_s <= (1.0 - TUNED_BELOW_POPULATION_GOAL) * self.population_median_j_s
    }

    /// Whether the constant hold's goal is met (on the medians).
    pub fn constant_met(&self) -> bool {
        self.constant_median_j_s >= (1.0 + CONSTANT_ABOVE_ORACLE_GOAL) * self.oracle_median_j_s
    }
}

/// The defaults' page, from `surgery_need.json` in `dir`.
pub fn page(dir: &Path) -> Result<String> {
    let r: SurgeryNeedReport = super::load(&dir.join(JSON))?;
    Ok(render(
        &r,
        &format!("bench/results/{JSON}"),
        "Does the surgery benchmark need a learner? The defaults",
    ))
}

/// The deep variant's page, from `surgery_need_deep.json` in `dir`.
pub fn page_deep(dir: &Path) -> Result<String> {
    let r: SurgeryNeedReport = super::load(&dir.join(JSON_DEEP))?;
    Ok(render(
        &r,
        &format!("bench/results/{JSON_DEEP}"),
        "Does the surgery benchmark need a learner? The deep variant",
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(name: &str, j: f64, ratio: Option<f64>) -> ControllerRow {
        ControllerRow {
            controller: name.into(),
            patients: 10,
            j_p05_s: j - 1.0,
            j_p50_s: j,
            j_p95_s: j + 30.0,
            j_mean_s: j + 4.0,
            median_j_over_oracle: ratio,
            infarct_criterion: 0.0,
            infarct_p_dose_model: 0.25,
            injury_dose_model: 0.2,
            lost_s: j,
            releases: 1.5,
            breaches: 0,
            nan: 0,
        }
    }

    fn report(weights: &[f64]) -> SurgeryNeedReport {
        SurgeryNeedReport {
            provenance: Provenance::fixture("surgery_need"),
            variant: "default".into(),
            training_patients: 100,
            held_out_first_seed: 1_000_000,
            held_out_patients: 1000,
            searched_patients: 100,
            exposure: ExposurePressures {
                unrelaxed_min_mmhg: 16.2,
                unrelaxed_max_mmhg: 37.9,
                unrelaxed_p05_p50_p95_mmhg: [18.0, 30.1, 35.5],
                relaxed_min_mmhg: 5.1,
                relaxed_max_mmhg: 12.0,
                unrelaxed_over_ceiling: 0,
                ceiling_mmhg: 40.0,
                lowest_mean_arterial_mmhg: 50.2,
                rpp_threshold_mmhg: 10.0,
            },
            weights: weights
                .iter()
                .map(|&w| WeightResult {
                    harm_weight_s: w,
                    headline: w == 3600.0,
                    best_constant_hold_m: 0.01035,
                    mpc_offset_m: 0.001,
                    mpc_margin_mmhg: 10.0,
                    population_restarts_j_s: vec![11.0, 12.0, 13.0],
                    held_out: vec![row("hold", 5.0, None), row("MPC", w / 600.0, None)],
                    searched: vec![
                        row("hold", 7.0, Some(1.16667)),
                        row("oracle", 6.0, Some(1.0)),
                    ],
                    mpc_estimate: EstimateError {
                        median: 0.003,
                        p95: 0.034,
                        undefined: 0,
                    },
                    oracle: OracleAgreement {
                        tolerance_fraction: 0.05,
                        tolerance_floor_s: 3.0,
                        all_agree: 3,
                        warm_agree: 99,
                        best_from_constant: 98,
                        best_from_mpc: 1,
                        best_from_tuned: 1,
                        best_from_uniform: 0,
                        beaten: 0,
                        beaten_margin: 0.005,
                    },
                    tuned_restarts_agree: 92,
                    goals: Goals::of(13.0, 13.0, 7.0, 6.0),
                })
                .collect(),
            wall_s: 1800.0,
        }
    }

    #[test]
    fn the_page_states_the_reports_figures_and_judges_the_goals() {
        let page = render(&report(&[600.0, 3600.0, 21600.0]), "x.json", "T");
        // The headline weight's tables first, then every weight in one table.
        let headline = page.find("## Harm weight 60 min per infarct (the headline)");
        assert!(headline.unwrap() < page.find("## Every harm weight").unwrap());
        assert!(
            page.contains("| MPC | 1 / 5 | 6 / 10 | 36 / 40 |"),
            "{page}"
        );
        // The goals as numbers, judged against their thresholds.
        assert!(page.contains(
            "The patient-tuned rule's median J (13 s) is 0.0% below the population rule's \
             (13 s): goal at least 10.0%, not met."
        ));
        assert!(page.contains(
            "The best constant hold's (7 s) is 16.7% above the oracle's (6 s): goal at least \
             15.0%, met."
        ));
        assert!(
            page.contains("| oracle | 10 | 5 / 6 / 36 | 10 | 1.000 | 0.000 |"),
            "{page}"
        );
        assert!(
            page.contains("| hold | 10 | 6 / 7 / 37 | 11 | 1.167 |"),
            "{page}"
        );
        assert!(page.contains("16.2-37.9 mmHg unrelaxed (p05 18.0, median 30.1, p95 35.5)"));
        assert!(page.contains("perfusion stays at 10.2 mmHg or more: the criterion's"));
        let mut deep = report(&[3600.0]);
        deep.exposure.ceiling_mmhg = 60.0;
        let deep = render(&deep, "x.json", "T");
        assert!(
            deep.contains("perfusion can fall to -9.8 mmHg, under the"),
            "{deep}"
        );
        assert!(page.contains("off the truth by 0.3% (median), 3.4% at p95."));
        assert!(!page.contains("A shorter run"));
        let mut short = report(&[3600.0]);
        short.searched_patients = 20;
        let short = render(&short, "x.json", "T");
        assert!(
            short.contains("this one held out 1000 and searched 20"),
            "{short}"
        );
        // A headline-only report has no table of weights.
        let one = render(&report(&[3600.0]), "x.json", "T");
        assert!(!one.contains("Every harm weight"));
        assert!(one.contains("(the headline)"));
    }

    #[test]
    fn the_goals_are_the_medians_ratios() {
        let g = Goals::of(90.0, 100.0, 115.0, 100.0);
        assert!((g.tuned_below_population - 0.1).abs() < 1e-12);
        assert!((g.constant_above_oracle - 0.15).abs() < 1e-12);
        assert!(g.tuned_met() && g.constant_met());
        let short = Goals::of(95.0, 100.0, 110.0, 100.0);
        assert!(!short.tuned_met() && !short.constant_met());
    }
}
