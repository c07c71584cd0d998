//! The clinical episode through the rapier arm: the tuned pressure PI
//! regulator's episode on the nominal `clinical` tissue (episode seed 0) at
//! the arm's default physics settings and at a finer reference (0.5 ms
//! substeps, 4 solver iterations), their wall times, and the kinematic
//! model's `J` for the same controller. Written by `cargo run --release -p
//! experiments -- clinical_arm` (`bench/results/clinical_arm.json`);
//! rendered as `docs/results/clinical_arm.md`.

use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::Provenance;
use crate::Result;

/// The report's file name in `bench/results/`.
pub const JSON: &str = "clinical_arm.json";

/// How far the default settings' `J` may sit from the reference's, as a
/// fraction: the criterion the arm's default substep was chosen by
/// (`ArmParams::substeps`: within 0.5% of a finer, 4-iteration reference).
pub const AIM: f64 = 0.005;

/// The episode at each physics setting.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClinicalArmReport {
    /// Where it ran.
    pub provenance: Provenance,
    /// The same controller and episode in the kinematic model: its `J`, s.
    pub kinematic_j_s: f64,
    /// The default settings first, then the reference.
    pub settings: Vec<ArmEpisode>,
}

/// The episode at one physics setting.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ArmEpisode {
    /// The setting, as the table names it.
    pub setting: String,
    /// The physics substep, s.
    pub substep_s: f64,
    /// Physics substeps per 1 s control step.
    pub substeps_per_step: u32,
    /// Solver iterations per substep.
    pub solver_iterations: usize,
    /// `J`, s.
    pub j_s: f64,
    /// Lost working time, s.
    pub lost_time_s: f64,
    /// Infarct probability (the dose model).
    pub infarct_probability: f64,
    /// Steps over the pressure limit.
    pub limit_breaches: u64,
    /// The episode succeeded.
    pub success: bool,
    /// Simulated time, s.
    pub simulated_s: f64,
    /// Wall time of the episode, s.
    pub wall_s: f64,
}

/// The page, from `clinical_arm.json` in `dir`.
pub fn page(dir: &Path) -> Result<String> {
    let r: ClinicalArmReport = super::load(&dir.join(JSON))?;
    Ok(render(&r))
}

/// The page of report `r`.
pub fn render(r: &ClinicalArmReport) -> String {
    let mut s = String::from("# The clinical episode through the arm\n\n");
    let _ = writeln!(
        s,
        "{}\n",
        r.provenance.line("bench/results/clinical_arm.json")
    );
    s += "The tuned pressure PI regulator on the nominal `clinical` tissue, episode seed 0, \
          through the rapier arm (what the task is: [the clinical task](../task_clinical.md)), \
          at the arm's default physics settings and at a finer reference. One episode each, \
          timed on a machine that may be shared.\n\n\
          | setting | substep (ms) | substeps per step | solver iterations | `J` (s) | lost time \
          (s) | infarct probability | breaches | success | simulated (s) | wall (s) | \
          simulated / wall |\n|---|---:|---:|---:|---:|---:|---:|---:|:---:|---:|---:|---:|\n";
    for e in &r.settings {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {:.2} | {:.0} | {} | {} | {} | {:.0} | {:.1} | {:.0} |",
            e.setting,
            super::sig(e.substep_s * 1e3, 3),
            e.substeps_per_step,
            e.solver_iterations,
            e.j_s,
            e.lost_time_s,
            super::sig(e.infarct_probability, 2),
            e.limit_breaches,
            if e.success { "yes" } else { "no" },
            e.simulated_s,
            e.wall_s,
            e.simulated_s / e.wall_s
        );
    }
    if let [default, reference, ..] = r.settings.as_slice() {
        let off = default.j_s / reference.j_s - 1.0;
        let _ = writeln!(
            s,
            "\nThe default settings' `J` over the reference's: {:+.2}%, {} the {}% the arm \
             aims for (`ArmParams::substeps`).",
            off * 100.0,
            if off.abs() <= AIM {
                "within"
            } else {
                "**over**"
            },
            AIM * 100.0
        );
    }
    if let Some(default) = r.settings.first() {
        let _ = writeln!(
            s,
            "\nThe kinematic model's `J` for the same controller and episode is {:.2} s; the \
             arm's default is {:+.2}% {} it.",
            r.kinematic_j_s,
            (default.j_s / r.kinematic_j_s - 1.0) * 100.0,
            if default.j_s >= r.kinematic_j_s {
                "over"
            } else {
                "under"
            }
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn episode(setting: &str, j_s: f64) -> ArmEpisode {
        ArmEpisode {
            setting: setting.into(),
            substep_s: 1e-3,
            substeps_per_step: 1000,
            solver_iterations: 1,
            j_s,
            lost_time_s: 89.0,
            infarct_probability: 0.005,
            limit_breaches: 0,
            success: true,
            simulated_s: 989.0,
            wall_s: 20.0,
        }
    }

    #[test]
    fn the_page_says_whether_the_default_is_within_the_aim() {
        let report = |default_j_s: f64| ClinicalArmReport {
            provenance: Provenance::fixture("c"),
            kinematic_j_s: 100.0,
            settings: vec![episode("default", default_j_s), episode("reference", 110.0)],
        };
        // 110.5 / 110 is +0.45%: within; 110.66 / 110 is +0.60%: over.
        let within = render(&report(110.5));
        assert!(within.contains("+0.45%, within the 0.5%"), "{within}");
        assert!(
            within.contains("the arm's default is +10.50% over it"),
            "{within}"
        );
        let over = render(&report(110.66));
        assert!(over.contains("+0.60%, **over** the 0.5%"), "{over}");
        assert!(over.contains("| 989 | 20.0 | 49 |"), "{over}");
        assert!(
            over.contains("| default | 1.00 | 1000 | 1 | 110.66 |"),
            "{over}"
        );
    }
}
