//! Why no controller's median `J` over the best baseline's falls below 1 on
//! `clinical-robust`, and where its failures come from: on the drawn
//! patients, how often the best successful baseline (Eq. 1 through the
//! shield, the PI regulator, practice) pays (almost) no ischaemic harm, so
//! that its `J` is its lost time alone; how many patients can hold the
//! working window's lower edge under the limit even fully relaxed; and the
//! PI regulator's success with longer horizons. Written by `cargo run
//! --release -p experiments -- clinical_robust_bounds`
//! (`bench/results/clinical_bounds.json`); rendered as
//! `docs/results/clinical_bounds.md`.

use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::Provenance;
use crate::Result;

/// The report's file name in `bench/results/`.
pub const JSON: &str = "clinical_bounds.json";

/// The drawn patients' bounds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClinicalBoundsReport {
    /// Where it ran.
    pub provenance: Provenance,
    /// Drawn patients (`clinical-robust`, episode seeds 0 on).
    pub patients: usize,
    /// The task's horizon, control steps (1 s each).
    pub horizon_steps: usize,
    /// Each baseline's successes at the task's horizon: Eq. 1, the PI
    /// regulator, practice.
    pub baselines: Vec<BaselineSuccesses>,
    /// Patients on which some baseline succeeds.
    pub baseline_successes: usize,
    /// The best successful baseline's harm (`J` minus lost time) on those
    /// patients, s.
    pub harm: HarmSummary,
    /// Patients whose fully relaxed pressure at the working window's lower
    /// edge is within the limit (`Tissue::relaxed_pressure_pa`: a floor for
    /// any opening that only advances).
    pub relaxed_openable: usize,
    /// Patients outside `relaxed_openable` on which some baseline succeeds.
    pub baseline_successes_not_relaxed_openable: usize,
    /// The PI regulator's successes on the same patients with other
    /// horizons (the task's own first).
    pub pi_by_horizon: Vec<HorizonRow>,
}

/// One baseline's successes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BaselineSuccesses {
    /// The baseline.
    pub controller: String,
    /// Its successful episodes.
    pub successes: usize,
}

/// The best baseline's harm over the patients it succeeds on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HarmSummary {
    /// The threshold the count uses, s.
    pub threshold_s: f64,
    /// Patients whose harm is below `threshold_s`.
    pub below_threshold: usize,
    /// Median, s.
    pub p50_s: f64,
    /// 75th percentile, s.
    pub p75_s: f64,
    /// 90th percentile, s.
    pub p90_s: f64,
    /// Largest, s.
    pub max_s: f64,
}

/// The PI regulator at one horizon.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HorizonRow {
    /// `task.horizon_steps`, control steps of 1 s.
    pub horizon_steps: usize,
    /// Successful episodes.
    pub successes: usize,
}

/// The page, from `clinical_bounds.json` in `dir`.
pub fn page(dir: &Path) -> Result<String> {
    let r: ClinicalBoundsReport = super::load(&dir.join(JSON))?;
    Ok(render(&r))
}

/// `part` of `whole` as a percentage with one decimal.
fn pct(part: usize, whole: usize) -> String {
    format!("{:.1}%", 100.0 * part as f64 / whole.max(1) as f64)
}

/// The page of report `r`.
pub fn render(r: &ClinicalBoundsReport) -> String {
    let mut s = String::from("# The clinical-robust bounds\n\n");
    let _ = writeln!(
        s,
        "{}\n",
        r.provenance.line("bench/results/clinical_bounds.json")
    );
    let h = &r.harm;
    let _ = writeln!(
        s,
        "{} drawn patients of `clinical-robust` (episode seeds 0 to {}), kinematic model, the \
         task's horizon of {} steps ({:.0} min) unless said; what the task is: [the clinical \
         task](../task_clinical.md), the controllers' own scores on the same patients: [the \
         clinical baselines' page](clinical.md).\n\n\
         ## The best baseline's harm\n\n\
         Some baseline succeeds on {} patients ({}). The best successful one's harm (`J` minus \
         its lost time) is below {} s on {} of them ({}); median {:.3} s, 75th percentile \
         {:.3} s, 90th percentile {:.3} s, largest {:.1} s. Where the harm is nil the `J` is \
         the lost time, the time to open the window, which riding the limit makes as short as \
         the limit allows.\n\n\
         | baseline | successes |\n|---|---:|",
        r.patients,
        r.patients.saturating_sub(1),
        r.horizon_steps,
        r.horizon_steps as f64 / 60.0,
        r.baseline_successes,
        pct(r.baseline_successes, r.patients),
        h.threshold_s,
        h.below_threshold,
        pct(h.below_threshold, r.baseline_successes),
        h.p50_s,
        h.p75_s,
        h.p90_s,
        h.max_s
    );
    for b in &r.baselines {
        let _ = writeln!(
            s,
            "| {} | {} ({}) |",
            b.controller,
            b.successes,
            pct(b.successes, r.patients)
        );
    }
    let _ = writeln!(
        s,
        "\n## The patients no opening can serve\n\n\
         {} patients ({}) can hold the working window's lower edge under the limit fully \
         relaxed (`Tissue::relaxed_pressure_pa`); the other {} cannot, whatever the controller, \
         and some baseline succeeds on {} of those.\n\n\
         ## Longer horizons\n\n\
         The PI regulator on the same patients with other `task.horizon_steps`:\n\n\
         | horizon (steps of 1 s) | horizon (min) | successes |\n|---:|---:|---:|",
        r.relaxed_openable,
        pct(r.relaxed_openable, r.patients),
        r.patients - r.relaxed_openable.min(r.patients),
        r.baseline_successes_not_relaxed_openable
    );
    for x in &r.pi_by_horizon {
        let _ = writeln!(
            s,
            "| {} | {:.0} | {} ({}) |",
            x.horizon_steps,
            x.horizon_steps as f64 / 60.0,
            x.successes,
            pct(x.successes, r.patients)
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_page_derives_its_shares_from_the_counts() {
        let r = ClinicalBoundsReport {
            provenance: Provenance::fixture("c"),
            patients: 200,
            horizon_steps: 2400,
            baselines: vec![BaselineSuccesses {
                controller: "Eq. 1".into(),
                successes: 150,
            }],
            baseline_successes: 160,
            harm: HarmSummary {
                threshold_s: 0.5,
                below_threshold: 120,
                p50_s: 0.0,
                p75_s: 0.001,
                p90_s: 0.004,
                max_s: 30.0,
            },
            relaxed_openable: 170,
            baseline_successes_not_relaxed_openable: 0,
            pi_by_horizon: vec![HorizonRow {
                horizon_steps: 3600,
                successes: 183,
            }],
        };
        let page = render(&r);
        // 160 of 200, 120 of 160, 150 of 200, 183 of 200; 30 not openable.
        for want in [
            "160 patients (80.0%)",
            "on 120 of them (75.0%)",
            "| Eq. 1 | 150 (75.0%) |",
            "the other 30 cannot",
            "| 3600 | 60 | 183 (91.5%) |",
        ] {
            assert!(page.contains(want), "{want:?} in {page}");
        }
    }
}
