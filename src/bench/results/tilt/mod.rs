//! The blade's tilt as a control and as the learner's second action: two
//! reports and one page.
//!
//! - [`TiltControlReport`], written by `cargo run --release -p experiments
//!   -- tilt_control --harm-cell-mm 4` (`bench/results/tilt_control.json`):
//!   the clinical task on one patient whose fold is inclined, the square
//!   blade, the oracle and the tilt evener with its gain sweep; the same on
//!   the finer harm cells; `eval`'s over-patients figures with and without
//!   the evener; the per-patient incline with the best constant tilt; and
//!   the arm.
//! - [`TiltLearnerReport`], written by `cargo run --release -p experiments
//!   -- tilt_learner` (`bench/results/tilt_learner.json`; with `--history
//!   STEPS STRIDE`, `tilt_learner_history.json`): the yardsticks tuned on
//!   training patients, the reference optimum and three DDPG seeds, every
//!   held-out patient's outcome.
//!
//! The page (`docs/results/tilt.md`) derives its tables and comparisons
//! from them.

use std::fmt::Write as _;
use std::path::Path;

use super::{sig, Provenance};
use crate::stats::{mean, median, percentile};
use crate::tissue::pa_to_mmhg;
use crate::Result;

mod control;
mod learner;
pub use control::*;
pub use learner::*;

/// The control report's file name in `bench/results/`.
pub const CONTROL_JSON: &str = "tilt_control.json";
/// The learner report's file name in `bench/results/`.
pub const LEARNER_JSON: &str = "tilt_learner.json";
/// The learner report with a memory window (`--history`), if it was run.
pub const LEARNER_HISTORY_JSON: &str = "tilt_learner_history.json";

/// Two gains whose peak cell means round to the same 0.1 mmHg are a tie,
/// settled by the peak cell's maximum (modelling choice: 0.1 mmHg is the
/// tables' resolution).
pub const GAIN_TIE_MMHG: f64 = 0.1;

fn deg(rad: f64) -> f64 {
    rad.to_degrees()
}

/// The first point of `points` with the least `key` (the experiments'
/// choice: a later point replaces the best only when strictly better).
fn first_min<T>(points: &[T], key: impl Fn(&T) -> f64) -> Option<&T> {
    let mut best: Option<&T> = None;
    for p in points {
        if best.is_none_or(|b| key(p) < key(b)) {
            best = Some(p);
        }
    }
    best
}

fn range(v: &[f64], digits: usize) -> String {
    let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if format!("{lo:.digits$}") == format!("{hi:.digits$}") {
        format!("{lo:.digits$}")
    } else {
        format!("{lo:.digits$}-{hi:.digits$}")
    }
}

fn percent_of(x: f64, of: f64) -> String {
    format!("{:.0}%", 100.0 * x / of)
}

/// The page, from the reports in `dir`: the control's and the learner's
/// are required, the memory variant's is rendered when present.
pub fn page(dir: &Path) -> Result<String> {
    let control: TiltControlReport = super::load(&dir.join(CONTROL_JSON))?;
    let learner: TiltLearnerReport = super::load(&dir.join(LEARNER_JSON))?;
    let history_path = dir.join(LEARNER_HISTORY_JSON);
    let history: Option<TiltLearnerReport> = if history_path.exists() {
        Some(super::load(&history_path)?)
    } else {
        None
    };
    Ok(render(&control, &learner, history.as_ref()))
}

/// The page of the reports.
pub fn render(
    control: &TiltControlReport,
    learner: &TiltLearnerReport,
    history: Option<&TiltLearnerReport>,
) -> String {
    let mut s = String::from(
        "# The blade's tilt: control and learner\n\nThe figures of the tilt control and of the \
         learner with the tilt as its second action. What the tilt control is and how it works \
         is on [the blade's tilt](../tilt.md).\n\n",
    );
    s += &render_control(control);
    s += "\n";
    s += &render_learner(
        learner,
        LEARNER_JSON,
        "The learner with the tilt as its second action",
    );
    match history {
        Some(h) => {
            s += "\n";
            s += &render_learner(h, LEARNER_HISTORY_JSON, "The learner with a memory window");
            let base: Vec<f64> = learner
                .ddpg_rows()
                .map(|(_, r)| RowStats::of(&r.outcomes).j_mean_s)
                .collect();
            let with: Vec<f64> = h
                .ddpg_rows()
                .map(|(_, r)| RowStats::of(&r.outcomes).j_mean_s)
                .collect();
            let _ = writeln!(
                s,
                "- With the window the agents' mean `J` is {} s, without it {} s.",
                range(&with, 1),
                range(&base, 1)
            );
        }
        None => {
            s += "\nThe memory variant (`-- --history STEPS STRIDE`) has no report here: it \
                  was not run for this page.\n";
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tissue::PA_PER_MMHG;

    fn row(rule: TiltRule, j_s: f64, max_mmhg: f64, mean_mmhg: f64, tilt_deg: f64) -> SingleRow {
        SingleRow {
            rule,
            j_s,
            peak_cell_max_pa: max_mmhg * PA_PER_MMHG,
            peak_cell_mean_pa: mean_mmhg * PA_PER_MMHG,
            tilt_end_rad: tilt_deg.to_radians(),
            imbalance_end: 0.0,
        }
    }

    fn ev(gain_rad_s: f64) -> TiltRule {
        TiltRule::Evener { gain_rad_s }
    }

    fn figures(j: f64) -> EvalFigures {
        EvalFigures {
            j_mean_s: j,
            j_p50_s: j / 2.0,
            j_p95_s: 2.0 * j,
            peak_cell_max_pa: 30.0 * PA_PER_MMHG,
            worst_region_infarct_probability_mean: 0.1,
            success_rate: 0.9,
        }
    }

    fn control() -> TiltControlReport {
        let single = SingleRun {
            harm_cell_m: 0.004,
            rows: vec![
                row(TiltRule::Square, 2000.0, 40.0, 27.0, 0.0),
                row(TiltRule::Oracle, 1000.0, 30.0, 22.0, -3.0),
                // 21.96 and 22.04 round to the same 0.1 mmHg: a tie, settled
                // by the maximum (0.1 rad/s's 30.0 under 0.01's 31.0).
                row(ev(0.01), 1010.0, 31.0, 21.96, -3.0),
                row(ev(0.1), 1000.2, 30.0, 22.04, -3.0),
                row(ev(1.0), 3000.0, 45.0, 29.0, -5.0),
            ],
        };
        TiltControlReport {
            provenance: Provenance::here("test"),
            incline_rad: 3f64.to_radians(),
            tilt_max_rad: 5f64.to_radians(),
            single,
            fine: None,
            over_patients: OverPatients {
                episodes: 20,
                harm_cell_m: 0.004,
                gain_rad_s: 0.1,
                square: figures(600.0),
                evener: figures(300.0),
            },
            drawn: DrawnInclines {
                incline_range_rad: [-4f64.to_radians(), 4f64.to_radians()],
                harm_cell_m: 0.004,
                training_patients: 20,
                tilt_sweep: vec![
                    TiltPoint {
                        tilt_rad: 0.0,
                        train_j_mean_s: 500.0,
                    },
                    TiltPoint {
                        tilt_rad: 3f64.to_radians(),
                        train_j_mean_s: 400.0,
                    },
                    TiltPoint {
                        tilt_rad: 4f64.to_radians(),
                        train_j_mean_s: 400.0,
                    },
                ],
                held_out_seeds: vec![1000, 1001],
                evener_gain_rad_s: 0.1,
                rows: vec![
                    DrawnRow {
                        rule: DrawnRule::Square,
                        j_s: vec![100.0, 300.0],
                        peak_cell_max_pa: vec![30.0 * PA_PER_MMHG; 2],
                    },
                    DrawnRow {
                        rule: DrawnRule::BestConstantTilt,
                        j_s: vec![200.0, 400.0],
                        peak_cell_max_pa: vec![35.0 * PA_PER_MMHG; 2],
                    },
                    DrawnRow {
                        rule: DrawnRule::Evener,
                        j_s: vec![50.0, 150.0],
                        peak_cell_max_pa: vec![25.0 * PA_PER_MMHG; 2],
                    },
                    DrawnRow {
                        rule: DrawnRule::Oracle,
                        j_s: vec![50.0, 150.0],
                        peak_cell_max_pa: vec![25.0 * PA_PER_MMHG; 2],
                    },
                ],
            },
            arm: None,
            wall_s: 60.0,
        }
    }

    fn outcomes(j: &[f64], tilt_err_deg: f64) -> Vec<PatientOutcome> {
        j.iter()
            .map(|&j_s| PatientOutcome {
                j_s,
                success: true,
                lost_time_s: 100.0,
                infarct_probability: 0.05,
                x_end_m: 0.012,
                tilt_end_rad: (-2.0 + tilt_err_deg).to_radians(),
                incline_rad: 2f64.to_radians(),
            })
            .collect()
    }

    fn learner_row(controller: LearnerController, j: &[f64]) -> LearnerRow {
        LearnerRow {
            controller,
            outcomes: outcomes(j, 0.0),
            episodes: None,
            training_wall_s: None,
        }
    }

    fn learner() -> TiltLearnerReport {
        let mut agent = learner_row(LearnerController::Ddpg { seed: 0 }, &[500.0, 700.0]);
        agent.outcomes = outcomes(&[500.0, 700.0], 1.0);
        agent.episodes = Some(120);
        agent.training_wall_s = Some(200.0);
        TiltLearnerReport {
            provenance: Provenance::here("test"),
            harm_cell_m: 0.004,
            tilt_max_rad: 5f64.to_radians(),
            incline_range_rad: [-4f64.to_radians(), 4f64.to_radians()],
            ts_s: 1.0,
            training_patients: 20,
            held_out_seeds: vec![1000, 1001],
            evener_gain_rad_s: 0.1,
            max_episodes: 300,
            history_steps: 0,
            history_stride: 1,
            tilt_sweep: vec![TiltPoint {
                tilt_rad: 0.0,
                train_j_mean_s: 1.0,
            }],
            constant_sweep: vec![],
            hold_sweep: vec![
                HoldPoint {
                    position: 0.5,
                    train_j_mean_s: 900.0,
                },
                HoldPoint {
                    position: 0.6,
                    train_j_mean_s: 800.0,
                },
            ],
            schedule_sweep: vec![],
            optimum: Optimum {
                j_s: 250.0,
                j_by_releases_s: vec![600.0, 250.0],
                open_mmhg: 10.0,
                open_speed_mm_s: 1.0,
                hold_offset_mm: 0.5,
                depth_mm: 2.0,
                releases_s: vec![[1000.0, 60.0]],
            },
            rows: vec![
                learner_row(LearnerController::HoldSquare, &[1500.0, 1700.0]),
                learner_row(LearnerController::HoldOracle, &[600.0, 800.0]),
                learner_row(LearnerController::OptimumEvener, &[250.0, 250.0]),
                agent,
            ],
            yardsticks_wall_s: 240.0,
            wall_s: 840.0,
        }
    }

    #[test]
    fn the_gain_sweep_breaks_a_tie_on_the_mean_by_the_maximum() {
        let r = control();
        assert_eq!(r.single.best_gain_rad_s(), Some(0.1));
        // The first of equal training means is the best constant tilt.
        assert_eq!(
            r.drawn.best_tilt().map(|p| p.tilt_rad),
            Some(3f64.to_radians())
        );
    }

    #[test]
    fn the_page_derives_its_comparisons_from_the_numbers() {
        let page = render(&control(), &learner(), None);
        // 1000.2 against the oracle's 1000.0: 0.02%; the square 2000 over
        // the evener's 1000.2: 2.00 times.
        assert!(page.contains("scores the oracle's `J` to 0.02%"), "{page}");
        assert!(
            page.contains("its `J` is 2.00 times the evened blade's"),
            "{page}"
        );
        assert!(page.contains("worst gain is 1 rad/s"), "{page}");
        assert!(page.contains("(the bound: it rings)"), "{page}");
        // eval: 600 -> 300 s is -50%.
        assert!(
            page.contains("| J mean (s) | 600.0 | 300.0 | -50% |"),
            "{page}"
        );
        // Drawn: the constant's mean 300 is 150% of the square's 200; the
        // evener's 100 is 50% and the oracle's to 0.00%.
        assert!(
            page.contains("scores 150% of the square blade's mean `J` (worse"),
            "{page}"
        );
        assert!(
            page.contains("| best constant tilt (3 deg) | 300.0 | 300.0 | 35.0 |"),
            "{page}"
        );
        // The learner: mean 600 against the optimum's 250 is 2.40x; the
        // best rule is the hold told the incline (700), which the agent beats.
        assert!(
            page.contains("the agents' mean `J` is 2.40x that"),
            "{page}"
        );
        assert!(page.contains("1 of 1 agents beat it"), "{page}");
        assert!(
            page.contains("hold at position 0.60, each patient's incline"),
            "{page}"
        );
        assert!(
            page.contains("end 1.00 deg from minus the incline"),
            "{page}"
        );
        assert!(
            page.contains("DDPG, speed and tilt, seed 0 (120 episodes)"),
            "{page}"
        );
        assert!(page.contains("has no report here"), "{page}");
    }
}
