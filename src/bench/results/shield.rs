//! The arm's pressure guarantee searched for its violation at full size
//! (`cargo run --release -p experiments -- guard_search`): every case's
//! worst substep pressure over the limit. Written as
//! `bench/results/guard_search.json` (the default physics step) and
//! `bench/results/guard_search_2ms.json` (`--substeps 10`, the coarsest
//! configurable step); rendered as `docs/results/guard_search.md`.

use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::Provenance;
use crate::Result;

/// The report at the default physics step.
pub const JSON: &str = "guard_search.json";
/// The report at the coarsest configurable step, 2 ms.
pub const COARSE_JSON: &str = "guard_search_2ms.json";
/// A case over this multiple of the limit counts as a violation.
pub const TOLERANCE: f64 = 1.01;

/// One run of the search.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GuardSearch {
    /// Where it ran.
    pub provenance: Provenance,
    /// The arm's physics substeps per 20 ms control step.
    pub substeps: u32,
    /// Its solver iterations per substep.
    pub solver_iterations: usize,
    /// A tenth of the search (`--quick`).
    pub quick: bool,
    /// Worker threads.
    pub threads: usize,
    /// The whole search's wall time, s.
    pub wall_s: f64,
    /// Each case's worst, in the cases' order.
    pub cases: Vec<GuardCase>,
}

/// One case's worst episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GuardCase {
    /// The tissue and task.
    pub case: String,
    /// Its largest substep pressure over the limit.
    pub worst_over_limit: f64,
    /// The adversary that reached it.
    pub by: String,
    /// Substeps over the limit in that episode.
    pub breaching_substeps: u64,
    /// The case's wall time, s.
    pub wall_s: f64,
}

impl GuardSearch {
    /// The worst case.
    pub fn worst(&self) -> Option<&GuardCase> {
        self.cases
            .iter()
            .max_by(|a, b| a.worst_over_limit.total_cmp(&b.worst_over_limit))
    }
}

fn section(s: &mut String, title: &str, json: &str, g: &GuardSearch) {
    let over = g
        .cases
        .iter()
        .filter(|c| c.worst_over_limit > TOLERANCE)
        .count();
    let _ = writeln!(s, "## {title}\n\n{}\n", g.provenance.line(json));
    if let Some(w) = g.worst() {
        let _ =
            writeln!(
            s,
            "{} cases{}, {} physics substeps per 20 ms step ({} solver iteration{}), {} threads: \
             worst {:.4} x the limit ({}: {}) in {:.0} s; {over} over {TOLERANCE} x.\n",
            g.cases.len(),
            if g.quick { " (a tenth of the search)" } else { "" },
            g.substeps,
            g.solver_iterations,
            if g.solver_iterations == 1 { "" } else { "s" },
            g.threads,
            w.worst_over_limit,
            w.case,
            w.by,
            g.wall_s
        );
    }
    let _ = writeln!(
        s,
        "| case | worst / limit | by | breaching substeps | wall (s) |\n|---|---:|---|---:|---:|"
    );
    for c in &g.cases {
        let _ = writeln!(
            s,
            "| {} | {:.4} | {} | {} | {:.0} |",
            c.case, c.worst_over_limit, c.by, c.breaching_substeps, c.wall_s
        );
    }
    s.push('\n');
}

/// The page, from `guard_search.json` and `guard_search_2ms.json` in `dir`.
pub fn page(dir: &Path) -> Result<String> {
    let fine: GuardSearch = super::load(&dir.join(JSON))?;
    let coarse: GuardSearch = super::load(&dir.join(COARSE_JSON))?;
    let mut s = String::from(
        "# The shield's adversarial search through the arm\n\nWhat the search plays and what \
         it shows is on [the shield's page](../safety.md). The wall times are of a machine \
         other builds shared.\n\n",
    );
    section(
        &mut s,
        "At the default physics step",
        "bench/results/guard_search.json",
        &fine,
    );
    section(
        &mut s,
        "At the coarsest configurable physics step, 2 ms",
        "bench/results/guard_search_2ms.json",
        &coarse,
    );
    Ok(s.trim_end().to_string() + "\n")
}
