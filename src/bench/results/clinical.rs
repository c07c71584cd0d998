//! The clinical baselines against the reference optimum and the learner:
//! the pressure PI regulator's and accepted practice's sweeps of their own
//! parameters on the nominal `clinical` tissue (kinematic model), the best
//! of each, Eq. 1, the reference optimum, the agent of `train --preset
//! clinical --seed 0`, and on `clinical-robust` the agent fine-tuned from
//! it (`train --preset clinical-robust --resume RUN`) beside Eq. 1 and the
//! PI regulator on 1000 drawn patients. Written by `cargo run --release -p
//! experiments -- clinical_baselines` (`bench/results/clinical.json`);
//! rendered as `docs/results/clinical.md`.

use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::Provenance;
use crate::control::INADMISSIBLE_PENALTY_S;
use crate::Result;

/// The report's file name in `bench/results/`.
pub const JSON: &str = "clinical.json";

/// The sweeps, the nominal comparison and the drawn patients.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClinicalReport {
    /// Where it ran.
    pub provenance: Provenance,
    /// The reference optimum's `J` on the nominal tissue, s.
    pub j_opt_s: f64,
    /// The optimum's best `J` with 0, 1, 2, 3 performed releases, s.
    pub j_opt_by_releases_s: Vec<f64>,
    /// The optimum's search, each restart's `J` (after its coordinate
    /// search), per number of performed releases (0, 1, 2, 3), s: the
    /// agreement of the restarts is the evidence of convergence.
    pub j_opt_restarts_s: Vec<Vec<f64>>,
    /// Schedules the optimum's search ran.
    pub optimum_evaluations: usize,
    /// The optimum's search, wall time, s (on the machine's cores, up to 4).
    pub optimum_wall_s: f64,
    /// The pressure PI regulator's grid, every point.
    pub pi_sweep: Vec<PiPoint>,
    /// Accepted practice's grid, every point (release every 5 min).
    pub practice_sweep: Vec<PracticePoint>,
    /// The constants shipped in `src/control/clinical.rs`
    /// (`PressureRegulator::TUNED`): set point mmHg, kp (m/s)/Pa, ki
    /// (m/s)/(Pa s).
    pub pi_shipped: [f64; 3],
    /// `Schedule::PRACTICE_TUNED`: opening speed m/s, period s, release s,
    /// depth m.
    pub practice_shipped: [f64; 4],
    /// The nominal tissue's episode (seed 0) of each controller: the
    /// optimum, the agent, the best PI, Eq. 1, the best practice.
    pub nominal: Vec<NominalRow>,
    /// The training run of the nominal agent.
    pub agent: AgentRun,
    /// The training run of the robust agent, resumed from `agent`.
    pub robust_agent: AgentRun,
    /// The nominal agent trained with each seed by the same command
    /// (`train --preset clinical --seed K`), seed 0 being `agent`, and
    /// its episode on the nominal tissue (episode seed 0).
    pub agent_seeds: Vec<AgentSeed>,
    /// `clinical-robust`, drawn patients: the robust agent, Eq. 1 and the
    /// pressure PI regulator on the same seeds.
    pub robust: Vec<RobustRow>,
}

/// One point of the PI grid.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PiPoint {
    /// Set point, mmHg.
    pub set_point_mmhg: f64,
    /// Proportional gain, (m/s)/Pa.
    pub kp_m_s_per_pa: f64,
    /// Integral gain, (m/s)/(Pa s).
    pub ki_m_s_per_pa_s: f64,
    /// `J`, s.
    pub j_s: f64,
    /// The episode succeeded.
    pub success: bool,
}

/// One point of the practice grid.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PracticePoint {
    /// Opening speed, m/s.
    pub open_speed_m_s: f64,
    /// Release period, s.
    pub period_s: f64,
    /// Release duration, s.
    pub release_s: f64,
    /// Release depth, m.
    pub depth_m: f64,
    /// `J`, s.
    pub j_s: f64,
    /// The episode succeeded.
    pub success: bool,
}

/// One controller's episode on the nominal tissue.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NominalRow {
    /// The controller, as the table names it.
    pub controller: String,
    /// `J`, s.
    pub j_s: f64,
    /// Lost working time, s.
    pub lost_time_s: f64,
    /// Releases performed.
    pub releases: usize,
    /// Infarct probability (the dose model).
    pub infarct_probability: f64,
    /// The episode succeeded.
    pub success: bool,
    /// Steps over the pressure limit.
    pub limit_breaches: u64,
}

/// A training run (`summary.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgentRun {
    /// The command that trained it.
    pub command: String,
    /// Episodes run.
    pub episodes: usize,
    /// Why it stopped.
    pub stopped_by: String,
    /// Its wall time, s.
    pub wall_s: f64,
}

/// One training seed of the nominal agent.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgentSeed {
    /// The training seed (`--seed`).
    pub seed: u64,
    /// Its training run.
    pub run: AgentRun,
    /// Its `J` on the nominal tissue, episode seed 0, s.
    pub j_s: f64,
    /// The episode succeeded.
    pub success: bool,
}

/// One controller's `eval --episodes N --json` on `clinical-robust`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RobustRow {
    /// The controller.
    pub controller: String,
    /// Episodes (drawn patients, seeds 0 on).
    pub episodes: usize,
    /// Fraction of successes.
    pub success_rate: f64,
    /// Patients whose fully relaxed pressure at the window's lower edge is
    /// within the limit.
    pub relaxed_openable_episodes: usize,
    /// The fraction of successes among them.
    pub success_rate_relaxed_openable: f64,
    /// Patients on which some baseline succeeds.
    pub baseline_episodes: usize,
    /// `J` over the best successful baseline's on the same patient: 5th
    /// percentile, median, 95th percentile.
    pub j_over_best_baseline: Option<[f64; 3]>,
    /// Fraction of patients cheaper than the best baseline.
    pub beats_best_baseline_fraction: f64,
    /// Fraction of patients injured.
    pub injury_rate: f64,
    /// Mean lost time, s.
    pub lost_time_s_mean: f64,
    /// Steps over the limit, all episodes.
    pub limit_breaches: u64,
    /// Non-finite actions, all episodes.
    pub nan_actions: usize,
    /// Steps the shield retreated, all episodes.
    pub shield_retreats: usize,
}

/// The page, from `clinical.json` in `dir`.
pub fn page(dir: &Path) -> Result<String> {
    let r: ClinicalReport = super::load(&dir.join(JSON))?;
    Ok(render(&r))
}

/// The best successful point of a sweep by `J` (the first on a tie).
fn best<T>(points: &[T], j: fn(&T) -> (f64, bool)) -> Option<&T> {
    points
        .iter()
        .filter(|p| j(p).1)
        .fold(None, |b: Option<&T>, p| match b {
            Some(q) if j(q).0 <= j(p).0 => Some(q),
            _ => Some(p),
        })
}

/// The restarts' agreement the page counts: within 0.05% of the best, the
/// tolerance `tests/spec/clinical.rs` holds three of the four restarts
/// without releases to.
const RESTART_AGREEMENT: f64 = 5e-4;

/// The band around `J_opt` the page counts the seeds within: 2.5%, a
/// modelling choice of the page (the seeds' spread, not a goal).
const SEED_BAND: f64 = 0.025;

/// The optimum's restarts, per number of performed releases.
fn optimum_section(r: &ClinicalReport) -> String {
    let mut s = format!(
        "\n## The reference optimum\n\n`neuroretract optimum --preset clinical`'s search \
         (`run::eval::clinical_reference`): {} schedules in {:.1} s of wall time. Each restart's \
         `J` after its coordinate search, per number of performed releases (\"none \
         admissible\": the restart found no schedule that succeeds and performs them all):\n\n\
         | releases | best `J` (s) | `J` of each restart (s) |\n|---:|---:|---|\n",
        r.optimum_evaluations, r.optimum_wall_s
    );
    for (n, (best, restarts)) in r
        .j_opt_by_releases_s
        .iter()
        .zip(&r.j_opt_restarts_s)
        .enumerate()
    {
        let js: Vec<String> = restarts
            .iter()
            .map(|&j| {
                if j >= INADMISSIBLE_PENALTY_S {
                    "none admissible".to_string()
                } else {
                    format!("{j:.4}")
                }
            })
            .collect();
        let _ = writeln!(s, "| {n} | {best:.4} | {} |", js.join(", "));
    }
    if let Some(first) = r.j_opt_restarts_s.first().filter(|v| !v.is_empty()) {
        let (agree, rest): (Vec<f64>, Vec<f64>) = first
            .iter()
            .partition(|&&j| j <= r.j_opt_s * (1.0 + RESTART_AGREEMENT));
        let lo = agree.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = agree.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let _ = write!(
            s,
            "\nWithout releases, {} of {} restarts are within {}% of the best",
            agree.len(),
            first.len(),
            RESTART_AGREEMENT * 100.0
        );
        if !agree.is_empty() {
            let _ = write!(
                s,
                " ({lo:.4}-{hi:.4} s, a spread of {:.4}%)",
                (hi / lo - 1.0) * 100.0
            );
        }
        if !rest.is_empty() {
            let others: Vec<String> = rest.iter().map(|j| format!("{j:.2} s")).collect();
            let _ = write!(s, "; the others stall at {}", others.join(", "));
        }
        s += ".\n";
    }
    s += "\n";
    s
}

/// The nominal agent's training seeds.
fn seeds_section(r: &ClinicalReport) -> String {
    if r.agent_seeds.is_empty() {
        return String::new();
    }
    let mut s = String::from(
        "## The agent's training seeds\n\nThe nominal agent trained by the same command with \
         each seed, each scored on the nominal tissue (episode seed 0):\n\n\
         | seed | episodes | stopped by | wall time (s) | `J` (s) | `J/J_opt` | success |\n\
         |---:|---:|---|---:|---:|---:|:---:|\n",
    );
    for a in &r.agent_seeds {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.0} | {:.2} | {:.3} | {} |",
            a.seed,
            a.run.episodes,
            a.run.stopped_by,
            a.run.wall_s,
            a.j_s,
            a.j_s / r.j_opt_s,
            if a.success { "yes" } else { "no" }
        );
    }
    let ratios: Vec<f64> = r.agent_seeds.iter().map(|a| a.j_s / r.j_opt_s).collect();
    let lo = ratios.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = ratios.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let within = ratios.iter().filter(|&&x| x <= 1.0 + SEED_BAND).count();
    let successes = r.agent_seeds.iter().filter(|a| a.success).count();
    let _ = writeln!(
        s,
        "\n{} seeds: `J/J_opt` from {lo:.3} to {hi:.3}; {within} of {} within {}% of `J_opt`; \
         {successes} of {} succeed.\n",
        ratios.len(),
        ratios.len(),
        SEED_BAND * 100.0,
        ratios.len()
    );
    s
}

/// The page of report `r`.
pub fn render(r: &ClinicalReport) -> String {
    let mut s = String::from("# The clinical baselines, the optimum and the learner\n\n");
    let _ = writeln!(s, "{}\n", r.provenance.line("bench/results/clinical.json"));
    let _ = writeln!(
        s,
        "The `clinical` task's nominal tissue in the kinematic model, episode seed 0 (what the \
         task is: [the clinical task](../task_clinical.md)). The reference optimum is \
         `neuroretract optimum --preset clinical`'s search; the baselines are tuned by a sweep of \
         their own parameters (below); the agent is `{}` ({} episodes, stopped by {}, {:.0} s of \
         wall time).\n\n\
         | controller | `J` (s) | `J/J_opt` | lost time (s) | releases | infarct probability | \
         success | breaches |\n|---|---:|---:|---:|---:|---:|:---:|---:|",
        r.agent.command, r.agent.episodes, r.agent.stopped_by, r.agent.wall_s
    );
    for n in &r.nominal {
        let _ = writeln!(
            s,
            "| {} | {:.2} | {:.3} | {:.0} | {} | {} | {} | {} |",
            n.controller,
            n.j_s,
            n.j_s / r.j_opt_s,
            n.lost_time_s,
            n.releases,
            super::sig(n.infarct_probability, 2),
            if n.success { "yes" } else { "no" },
            n.limit_breaches
        );
    }
    s += &optimum_section(r);
    s += &seeds_section(r);
    let pi_best = best(&r.pi_sweep, |p| (p.j_s, p.success));
    let pr_best = best(&r.practice_sweep, |p| (p.j_s, p.success));
    let [set, kp, ki] = r.pi_shipped;
    let [sp, period, rel, dep] = r.practice_shipped;
    let same_pi = pi_best
        .is_some_and(|b| [b.set_point_mmhg, b.kp_m_s_per_pa, b.ki_m_s_per_pa_s] == r.pi_shipped);
    let same_pr = pr_best.is_some_and(|b| {
        [b.open_speed_m_s, b.period_s, b.release_s, b.depth_m] == r.practice_shipped
    });
    let _ = writeln!(
        s,
        "## The sweeps\n\nThe constants shipped in `src/control/clinical.rs`: \
         `PressureRegulator::TUNED` {set} mmHg, kp {kp:e} (m/s)/Pa, ki {ki:e} (m/s)/(Pa s) ({} \
         the sweep's best); `Schedule::PRACTICE_TUNED` {} mm/s, release every {period} s for \
         {rel} s by {} mm ({} the sweep's best). Failed episodes are marked and never the best.\n",
        if same_pi { "equal to" } else { "NOT" },
        sp * 1e3,
        dep * 1e3,
        if same_pr { "equal to" } else { "NOT" },
    );
    s += "The pressure PI regulator:\n\n\
          | set point (mmHg) | kp ((m/s)/Pa) | ki ((m/s)/(Pa s)) | `J` (s) |\n|---:|---:|---:|---:|\n";
    for p in &r.pi_sweep {
        let mark = if pi_best.is_some_and(|b| std::ptr::eq(b, p)) {
            " (best)"
        } else if p.success {
            ""
        } else {
            " (fails)"
        };
        let _ = writeln!(
            s,
            "| {} | {:e} | {:e} | {:.3}{mark} |",
            p.set_point_mmhg, p.kp_m_s_per_pa, p.ki_m_s_per_pa_s, p.j_s
        );
    }
    s += "\nAccepted practice:\n\n\
          | opening speed (mm/s) | release every (s) | release for (s) | depth (mm) | `J` (s) |\n\
          |---:|---:|---:|---:|---:|\n";
    for p in &r.practice_sweep {
        let mark = if pr_best.is_some_and(|b| std::ptr::eq(b, p)) {
            " (best)"
        } else if p.success {
            ""
        } else {
            " (fails)"
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {:.3}{mark} |",
            p.open_speed_m_s * 1e3,
            p.period_s,
            p.release_s,
            p.depth_m * 1e3,
            p.j_s
        );
    }
    let episodes = r.robust.first().map_or(0, |x| x.episodes);
    let _ = writeln!(
        s,
        "\n## clinical-robust: drawn patients\n\n\
         `eval --preset clinical-robust --episodes {episodes} --json` for each controller on the \
         same seeds; the agent is `{}` ({} episodes, stopped by {}, {:.0} s of wall time). The \
         ratio's yardstick is the best successful baseline (Eq. 1, pressure PI, practice) on \
         the same patient.\n\n\
         | controller | success | success among the relaxed-openable | `J` / best baseline, p05 \
         / p50 / p95 | beats the best baseline | injured | lost time mean (s) | breaches | NaN \
         actions | shield retreats |\n|---|---:|---:|---|---:|---:|---:|---:|---:|---:|",
        r.robust_agent.command,
        r.robust_agent.episodes,
        r.robust_agent.stopped_by,
        r.robust_agent.wall_s
    );
    for x in &r.robust {
        let ratio = x.j_over_best_baseline.map_or("-".into(), |[a, b, c]| {
            format!(
                "{a:.4} / {b:.4} / {c:.4} ({} patients with a successful baseline)",
                x.baseline_episodes
            )
        });
        let _ = writeln!(
            s,
            "| {} | {:.1}% | {:.1}% of {} | {ratio} | {:.1}% | {:.1}% | {:.1} | {} | {} | {} |",
            x.controller,
            100.0 * x.success_rate,
            100.0 * x.success_rate_relaxed_openable,
            x.relaxed_openable_episodes,
            100.0 * x.beats_best_baseline_fraction,
            100.0 * x.injury_rate,
            x.lost_time_s_mean,
            x.limit_breaches,
            x.nan_actions,
            x.shield_retreats
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_best_point_is_the_cheapest_success() {
        let p = |j_s: f64, success: bool| PiPoint {
            set_point_mmhg: j_s,
            kp_m_s_per_pa: 1e-6,
            ki_m_s_per_pa_s: 0.0,
            j_s,
            success,
        };
        let sweep = [p(90.0, true), p(80.0, false), p(85.0, true), p(85.0, true)];
        let b = best(&sweep, |x| (x.j_s, x.success)).unwrap();
        // The failed 80 s is never the best; of the two 85 s the first.
        assert!(std::ptr::eq(b, &sweep[2]));
        assert!(best(&[p(1.0, false)], |x| (x.j_s, x.success)).is_none());
    }

    #[test]
    fn the_page_derives_the_restarts_and_seeds_sentences() {
        let run = |seed: u64| AgentRun {
            command: format!("neuroretract train --preset clinical --seed {seed}"),
            episodes: 100,
            stopped_by: "stale_evals".into(),
            wall_s: 60.0,
        };
        let seed = |k: u64, j_s: f64| AgentSeed {
            seed: k,
            run: run(k),
            j_s,
            success: true,
        };
        let r = ClinicalReport {
            provenance: Provenance::fixture("c"),
            j_opt_s: 100.0,
            j_opt_by_releases_s: vec![100.0, 120.0],
            j_opt_restarts_s: vec![vec![100.0, 100.04, 110.0], vec![1e6 + 130.0, 120.0, 125.0]],
            optimum_evaluations: 3000,
            optimum_wall_s: 6.0,
            pi_sweep: vec![],
            practice_sweep: vec![],
            pi_shipped: [20.0, 1e-6, 0.0],
            practice_shipped: [2e-3, 300.0, 30.0, 2e-3],
            nominal: vec![],
            agent: run(0),
            robust_agent: run(0),
            agent_seeds: vec![seed(0, 102.0), seed(1, 101.0), seed(2, 110.0)],
            robust: vec![],
        };
        let page = render(&r);
        for want in [
            "| 0 | 100.0000 | 100.0000, 100.0400, 110.0000 |",
            "| 1 | 120.0000 | none admissible, 120.0000, 125.0000 |",
            // 100.04 is within 0.05% of 100, 110 is not.
            "Without releases, 2 of 3 restarts are within 0.05% of the best \
             (100.0000-100.0400 s, a spread of 0.0400%); the others stall at 110.00 s.",
            "| 2 | 100 | stale_evals | 60 | 110.00 | 1.100 | yes |",
            "3 seeds: `J/J_opt` from 1.010 to 1.100; 2 of 3 within 2.5% of `J_opt`; 3 of 3 succeed.",
        ] {
            assert!(page.contains(want), "{want:?} in {page}");
        }
    }
}
