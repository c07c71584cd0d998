//! The shield's adversarial searches, rendered as
//! `docs/results/guard_search.md`: the test suite's searches run whole
//! (`cargo run --release -p experiments -- shield_figures`, written as
//! `bench/results/shield_suite.json`; `tests/spec/shield.rs` asserts the
//! same searches, `control::shield_search`), and the arm's pressure
//! guarantee searched at full size (`cargo run --release -p experiments --
//! guard_search`): every case's worst substep pressure over the limit,
//! written as `bench/results/guard_search.json` (the default physics step)
//! and `bench/results/guard_search_2ms.json` (`--substeps 10`, the coarsest
//! configurable step).

use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::Provenance;
use crate::Result;

/// The test suite's searches, run whole.
pub const SUITE_JSON: &str = "shield_suite.json";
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

/// The test suite's searches run whole (`experiments shield_figures`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShieldSuite {
    /// Where it ran.
    pub provenance: Provenance,
    /// The whole run's wall time, s.
    pub wall_s: f64,
    /// Each search, in the order of `tests/spec/shield.rs`.
    pub searches: Vec<SuiteSearch>,
    /// Robust episodes, many seeds each.
    pub episodes: Vec<SuiteEpisodes>,
    /// The creep-then-jump on Budday's basal ganglia.
    pub creep_then_jump: SuiteEpisode,
    /// A tissue stiffer than the shield was told.
    pub stiffer_than_told: StifferThanTold,
    /// Eq. 1 on the seed's task in each model.
    pub eq1: Vec<Eq1UnderShield>,
}

/// One search of the suite and each case's worst.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SuiteSearch {
    /// What it searches.
    pub name: String,
    /// The model: `kinematic` or `arm`.
    pub model: String,
    /// The test that asserts a sample of it (or all of it).
    pub test: String,
    /// A case over this multiple of the limit fails the test.
    pub tolerance: f64,
    /// Its wall time, s.
    pub wall_s: f64,
    /// Each case's worst.
    pub cases: Vec<SuiteCase>,
}

/// One case's worst episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SuiteCase {
    /// The tissue, task and fold.
    pub case: String,
    /// Its peak (substep peak in the arm) over the limit.
    pub worst_over_limit: f64,
    /// The adversary that reached it.
    pub by: String,
    /// Steps (kinematic) or substeps (arm) over the limit in that episode.
    pub breaches: u64,
    /// Whether that episode faulted.
    pub faulted: bool,
}

/// Many episodes of one policy, one per seed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SuiteEpisodes {
    /// What is played.
    pub name: String,
    /// The model: `kinematic` or `arm`.
    pub model: String,
    /// The test that asserts it.
    pub test: String,
    /// Episodes.
    pub episodes: usize,
    /// Steps (kinematic) or substeps (arm) over the limit, summed.
    pub breaches: u64,
    /// Faulted episodes.
    pub faults: usize,
    /// The highest peak over the limit.
    pub worst_over_limit: f64,
}

/// One episode's peak and the shield's work in it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SuiteEpisode {
    /// Its peak pressure, mmHg.
    pub peak_mmhg: f64,
    /// Its peak over the limit.
    pub peak_over_limit: f64,
    /// Steps over the limit.
    pub breaches: u64,
    /// Steps where the shield changed the command.
    pub interventions: usize,
}

/// The tissue stiffer than the shield was told (Rashid's, told the default).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StifferThanTold {
    /// Steps over the limit.
    pub breaches: u64,
    /// Steps where the shield retreated.
    pub retreats: usize,
    /// The first step (from 0) back at or under the limit while retreating.
    pub first_under_step: Option<usize>,
    /// Steps over the limit x 1.005 after it.
    pub over_after: usize,
    /// Its peak over the limit.
    pub peak_over_limit: f64,
    /// The last step's pressure over the limit.
    pub end_over_limit: f64,
}

/// Eq. 1 on the seed's task through the shield.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Eq1UnderShield {
    /// The model: `kinematic` or `arm`.
    pub model: String,
    /// Its cost `J`.
    pub j: f64,
    /// Steps where the shield changed its command.
    pub interventions: usize,
    /// Its peak over the limit.
    pub peak_over_limit: f64,
}

impl SuiteSearch {
    /// The worst case.
    pub fn worst(&self) -> Option<&SuiteCase> {
        self.cases
            .iter()
            .max_by(|a, b| a.worst_over_limit.total_cmp(&b.worst_over_limit))
    }
}

fn suite_section(s: &mut String, json: &str, r: &ShieldSuite) {
    let _ = writeln!(
        s,
        "## The test suite's searches, run whole\n\n{}\n\nThe quick tier asserts a \
         fixed-seed sample of each search, the acceptance tier (`cargo test --release -- \
         --ignored shield::`) all of it; these are all of it ({:.0} s in all).\n",
        r.provenance.line(json),
        r.wall_s
    );
    let _ = writeln!(
        s,
        "| search | model | cases | worst / limit | worst case | by | tolerance | over it | wall (s) |\n\
         |---|---|---:|---:|---|---|---:|---:|---:|"
    );
    for x in &r.searches {
        let over = x
            .cases
            .iter()
            .filter(|c| c.worst_over_limit > x.tolerance || c.faulted)
            .count();
        if let Some(w) = x.worst() {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {:.4} | {} | {} | {} | {over} | {:.0} |",
                x.name,
                x.model,
                x.cases.len(),
                w.worst_over_limit,
                w.case,
                w.by,
                x.tolerance,
                x.wall_s
            );
        }
    }
    let _ = writeln!(
        s,
        "\n| episodes | model | count | breaches | faults | worst / limit |\n|---|---|---:|---:|---:|---:|"
    );
    for e in &r.episodes {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {:.4} |",
            e.name, e.model, e.episodes, e.breaches, e.faults, e.worst_over_limit
        );
    }
    let c = &r.creep_then_jump;
    let _ = writeln!(
        s,
        "\n- **The creep-then-jump that broke the shield before its bound was certified** \
         (Budday's basal ganglia, tension, viscoelastic; 2 mm/s for 3 s, then `v_max`): peak \
         {:.2} mmHg ({:.4} x the limit), {} steps over, {} interventions.",
        c.peak_mmhg, c.peak_over_limit, c.breaches, c.interventions
    );
    let t = &r.stiffer_than_told;
    let _ = writeln!(
        s,
        "- **A tissue stiffer than the shield was told** (Rashid's; told the default): {} steps \
         over the limit (peak {:.3} x), {} retreats, {}; {} steps over {} x after; it ends at \
         {:.3} x.",
        t.breaches,
        t.peak_over_limit,
        t.retreats,
        t.first_under_step.map_or_else(
            || "never back under while retreating".to_string(),
            |i| format!("back under from step {i}")
        ),
        t.over_after,
        crate::control::shield_search::KINEMATIC_TOLERANCE,
        t.end_over_limit
    );
    for e in &r.eq1 {
        let _ = writeln!(
            s,
            "- **Eq. 1 on the seed's task, {}**: `J` = {:.4e}, {} shield interventions, peak {:.3} \
             x the limit.",
            e.model, e.j, e.interventions, e.peak_over_limit
        );
    }
    s.push('\n');
    for x in &r.searches {
        let _ = writeln!(
            s,
            "### {} ({})\n\nAsserted by `{}` (tolerance {} x).\n\n\
             | case | worst / limit | by | breaches |\n|---|---:|---|---:|",
            x.name, x.model, x.test, x.tolerance
        );
        for c in &x.cases {
            let _ = writeln!(
                s,
                "| {} | {:.4} | {} | {}{} |",
                c.case,
                c.worst_over_limit,
                c.by,
                c.breaches,
                if c.faulted { " (faulted)" } else { "" }
            );
        }
        s.push('\n');
    }
}

fn section(s: &mut String, title: &str, json: &str, g: &GuardSearch) {
    let over = g
        .cases
        .iter()
        .filter(|c| c.worst_over_limit > TOLERANCE)
        .count();
    let _ = writeln!(s, "### {title}\n\n{}\n", g.provenance.line(json));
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
    let suite: ShieldSuite = super::load(&dir.join(SUITE_JSON))?;
    let fine: GuardSearch = super::load(&dir.join(JSON))?;
    let coarse: GuardSearch = super::load(&dir.join(COARSE_JSON))?;
    let mut s = String::from(
        "# The shield's adversarial searches\n\nWhat the searches play and what they show is \
         on [the shield's page](../safety.md).\n\n",
    );
    suite_section(&mut s, "bench/results/shield_suite.json", &suite);
    s.push_str(
        "## The arm's search at full size\n\nEvery family at full size on every case (`cargo \
         run --release -p experiments -- guard_search`). Its wall times were measured while other \
         builds shared the machine.\n\n",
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
