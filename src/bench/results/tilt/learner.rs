//! The learner-with-the-tilt report and its part of the page.

use std::fmt::Write as _;

use serde::{Deserialize, Serialize};

use super::*;

/// The figures of `tilt_learner`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TiltLearnerReport {
    /// Where it ran.
    pub provenance: Provenance,
    /// The side of the harm cells, m.
    pub harm_cell_m: f64,
    /// The largest tilt the control may command, rad.
    pub tilt_max_rad: f64,
    /// The fold's incline range, drawn uniformly per patient, rad.
    pub incline_range_rad: [f64; 2],
    /// The control step, s.
    pub ts_s: f64,
    /// The training patients the yardsticks are tuned on (`0..N`).
    pub training_patients: u64,
    /// The held-out patients' seeds (every row's outcomes follow them).
    pub held_out_seeds: Vec<u64>,
    /// The evener's gain in every row that uses it, rad/s.
    pub evener_gain_rad_s: f64,
    /// Training episodes at most per seed.
    pub max_episodes: usize,
    /// The agent's memory window: samples (0: none).
    pub history_steps: usize,
    /// The agent's memory window: control steps between samples.
    pub history_stride: usize,
    /// The PI regulator with a constant tilt: the training sweep.
    pub tilt_sweep: Vec<TiltPoint>,
    /// The learner's map held constant: the training sweep.
    pub constant_sweep: Vec<ConstantPoint>,
    /// A constant position with each patient's incline: the training sweep.
    pub hold_sweep: Vec<HoldPoint>,
    /// The optimum's family without releases, told each training patient's
    /// incline: the training sweep.
    pub schedule_sweep: Vec<SchedulePoint>,
    /// The reference optimum on the fold without its incline.
    pub optimum: Optimum,
    /// Every controller on the held-out patients.
    pub rows: Vec<LearnerRow>,
    /// Wall time of the yardsticks (sweeps and held-out scores), s.
    pub yardsticks_wall_s: f64,
    /// Wall time of the whole run, s.
    pub wall_s: f64,
}

/// A constant action pair of the learner's map.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ConstantPoint {
    /// The normalised position action (0-1).
    pub position: f64,
    /// The tilt, rad.
    pub tilt_rad: f64,
    /// Mean `J` over the training patients, s.
    pub train_j_mean_s: f64,
}

/// A constant position action.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HoldPoint {
    /// The normalised position action (0-1).
    pub position: f64,
    /// Mean `J` over the training patients, s.
    pub train_j_mean_s: f64,
}

/// A schedule without releases.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SchedulePoint {
    /// The pressure it rides while opening, mmHg.
    pub pressure_mmhg: f64,
    /// Its opening speed cap, mm/s.
    pub speed_mm_s: f64,
    /// Its hold under the exposure, mm.
    pub offset_mm: f64,
    /// Mean `J` over the training patients, s.
    pub train_j_mean_s: f64,
}

/// The reference optimum (`clinical_optimum`, 0-3 releases).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Optimum {
    /// Its `J`, s.
    pub j_s: f64,
    /// The best `J` by number of releases (0, 1, ...), s.
    pub j_by_releases_s: Vec<f64>,
    /// Opening pressure, mmHg.
    pub open_mmhg: f64,
    /// Opening speed cap, mm/s.
    pub open_speed_mm_s: f64,
    /// Hold offset under the exposure, mm.
    pub hold_offset_mm: f64,
    /// Release depth, mm.
    pub depth_mm: f64,
    /// Release starts and durations, s.
    pub releases_s: Vec<[f64; 2]>,
}

/// A controller of the learner's table.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LearnerController {
    /// The pressure PI regulator, blade square.
    PiSquare,
    /// It with the best constant tilt of [`TiltLearnerReport::tilt_sweep`].
    PiConstantTilt,
    /// It with the evener.
    PiEvener,
    /// It with each patient's incline.
    PiOracle,
    /// The best constant action pair of [`TiltLearnerReport::constant_sweep`].
    BestConstant,
    /// The best hold of [`TiltLearnerReport::hold_sweep`], blade square.
    HoldSquare,
    /// It with the evener.
    HoldEvener,
    /// It with each patient's incline.
    HoldOracle,
    /// Each patient's best constant action, told its incline.
    PatientBestConstant,
    /// The best schedule of [`TiltLearnerReport::schedule_sweep`] with the evener.
    ScheduleEvener,
    /// It with each patient's incline.
    ScheduleOracle,
    /// Each patient's best schedule of the sweep, told its incline.
    PatientBestSchedule,
    /// The reference optimum's schedule with the evener.
    OptimumEvener,
    /// It with each patient's incline (the oracle).
    OptimumOracle,
    /// DDPG as initialised (seed 0).
    DdpgInitialised,
    /// DDPG trained from this seed.
    Ddpg {
        /// The training seed.
        seed: u64,
    },
}

/// One controller's held-out outcomes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LearnerRow {
    /// The controller.
    pub controller: LearnerController,
    /// One outcome per held-out patient.
    pub outcomes: Vec<PatientOutcome>,
    /// DDPG: the training episodes the kept agent's run took (`None` when
    /// a saved agent was scored).
    pub episodes: Option<usize>,
    /// DDPG: the training's wall time, s.
    pub training_wall_s: Option<f64>,
}

/// One held-out episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PatientOutcome {
    /// The episode's cost `J`, s.
    pub j_s: f64,
    /// Success.
    pub success: bool,
    /// The surgeon's lost time, s.
    pub lost_time_s: f64,
    /// The infarct probability.
    pub infarct_probability: f64,
    /// The displacement at the end, m.
    pub x_end_m: f64,
    /// The blade's tilt at the end, rad.
    pub tilt_end_rad: f64,
    /// The patient's fold incline, rad.
    pub incline_rad: f64,
}

impl PatientOutcome {
    /// How far the blade ends from minus the incline, rad.
    pub fn tilt_error_rad(&self) -> f64 {
        (self.tilt_end_rad + self.incline_rad).abs()
    }
}

impl TiltLearnerReport {
    /// The agents' memory window in words (`window of N samples S s
    /// apart`), if they had one.
    pub fn window(&self) -> Option<String> {
        (self.history_steps > 0).then(|| {
            format!(
                "window of {} samples {} s apart",
                self.history_steps,
                self.history_stride as f64 * self.ts_s
            )
        })
    }

    /// The constant tilt chosen for the PI regulator.
    pub fn best_tilt(&self) -> Option<&TiltPoint> {
        first_min(&self.tilt_sweep, |p| p.train_j_mean_s)
    }
    /// The constant action pair chosen.
    pub fn best_constant(&self) -> Option<&ConstantPoint> {
        first_min(&self.constant_sweep, |p| p.train_j_mean_s)
    }
    /// The hold chosen.
    pub fn best_hold(&self) -> Option<&HoldPoint> {
        first_min(&self.hold_sweep, |p| p.train_j_mean_s)
    }
    /// The schedule chosen.
    pub fn best_schedule(&self) -> Option<&SchedulePoint> {
        first_min(&self.schedule_sweep, |p| p.train_j_mean_s)
    }
    /// The row of `c`.
    pub fn row(&self, c: LearnerController) -> Option<&LearnerRow> {
        self.rows.iter().find(|r| r.controller == c)
    }
    /// The trained agents' rows.
    pub fn ddpg_rows(&self) -> impl Iterator<Item = (u64, &LearnerRow)> {
        self.rows.iter().filter_map(|r| match r.controller {
            LearnerController::Ddpg { seed } => Some((seed, r)),
            _ => None,
        })
    }

    /// A controller's name in the table.
    pub fn name(&self, c: LearnerController) -> String {
        let hold = self.best_hold().map_or(f64::NAN, |h| h.position);
        let g = self.evener_gain_rad_s;
        let sched = self.best_schedule().map_or("?".into(), |k| {
            format!(
                "({} mmHg, {} mm/s, {} mm)",
                k.pressure_mmhg, k.speed_mm_s, k.offset_mm
            )
        });
        match c {
            LearnerController::PiSquare => "pressure PI, blade square".into(),
            LearnerController::PiConstantTilt => format!(
                "pressure PI, best constant tilt ({:.0} deg)",
                self.best_tilt().map_or(f64::NAN, |p| deg(p.tilt_rad))
            ),
            LearnerController::PiEvener => format!("pressure PI + tilt evener, {g} rad/s"),
            LearnerController::PiOracle => "pressure PI, each patient's incline (oracle)".into(),
            LearnerController::BestConstant => {
                let (p, t) = self
                    .best_constant()
                    .map_or((f64::NAN, f64::NAN), |k| (k.position, k.tilt_rad));
                format!(
                    "best constant action (position {p:.2}, tilt {:.0} deg)",
                    deg(t)
                )
            }
            LearnerController::HoldSquare => format!("hold at position {hold:.2}, blade square"),
            LearnerController::HoldEvener => {
                format!("hold at position {hold:.2} + tilt evener, {g} rad/s")
            }
            LearnerController::HoldOracle => {
                format!("hold at position {hold:.2}, each patient's incline (oracle tilt)")
            }
            LearnerController::PatientBestConstant => {
                "each patient's best constant action, told its incline (holds 0.50-0.70, tilts \
                 within 2 deg of minus the incline)"
                    .into()
            }
            LearnerController::ScheduleEvener => {
                format!("schedule {sched} + tilt evener, {g} rad/s")
            }
            LearnerController::ScheduleOracle => {
                format!("schedule {sched}, each patient's incline (oracle tilt)")
            }
            LearnerController::PatientBestSchedule => format!(
                "each patient's best schedule of the {}-point grid, told its incline",
                self.schedule_sweep.len()
            ),
            LearnerController::OptimumEvener => format!(
                "**the reference optimum ({} releases) + tilt evener, {g} rad/s**",
                self.optimum.releases_s.len()
            ),
            LearnerController::OptimumOracle => {
                "the reference optimum, each patient's incline (the oracle)".into()
            }
            LearnerController::DdpgInitialised => "DDPG as initialised (seed 0)".into(),
            LearnerController::Ddpg { seed } => {
                let window = self.window().map_or(String::new(), |w| format!(", {w}"));
                let eps = self
                    .row(c)
                    .and_then(|r| r.episodes)
                    .map_or("saved".to_string(), |e| format!("{e} episodes"));
                format!("DDPG, speed and tilt{window}, seed {seed} ({eps})")
            }
        }
    }
}

/// One row's statistics: J mean, p50, p95 (s), success fraction, lost time
/// mean (s), infarct probability mean, hold at the end mean (m), tilt error
/// mean (rad).
pub struct RowStats {
    /// Mean `J`, s.
    pub j_mean_s: f64,
    /// Median `J`, s.
    pub j_p50_s: f64,
    /// 95th percentile of `J`, s.
    pub j_p95_s: f64,
    /// Fraction of successes.
    pub success: f64,
    /// Mean lost time, s.
    pub lost_time_mean_s: f64,
    /// Mean infarct probability.
    pub infarct_probability_mean: f64,
    /// Mean displacement at the end, m.
    pub x_end_mean_m: f64,
    /// Mean distance of the end tilt from minus the incline, rad.
    pub tilt_error_mean_rad: f64,
}

impl RowStats {
    /// The statistics of `outcomes`.
    pub fn of(outcomes: &[PatientOutcome]) -> Self {
        let j: Vec<f64> = outcomes.iter().map(|o| o.j_s).collect();
        let avg = |f: fn(&PatientOutcome) -> f64| mean(&outcomes.iter().map(f).collect::<Vec<_>>());
        RowStats {
            j_mean_s: mean(&j),
            j_p50_s: percentile(&j, 0.5),
            j_p95_s: percentile(&j, 0.95),
            success: avg(|o| f64::from(u8::from(o.success))),
            lost_time_mean_s: avg(|o| o.lost_time_s),
            infarct_probability_mean: avg(|o| o.infarct_probability),
            x_end_mean_m: avg(|o| o.x_end_m),
            tilt_error_mean_rad: avg(PatientOutcome::tilt_error_rad),
        }
    }
}

/// The learner's table, as `tilt_learner` prints it.
pub fn learner_table(r: &TiltLearnerReport) -> String {
    let mut s = String::from(
        "| controller | J mean (s) | J p50 (s) | J p95 (s) | success | lost time mean (s) | \
         infarct probability mean | hold at the end mean (mm) | tilt at the end minus the \
         incline's, mean abs (deg) | training (s) |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for row in &r.rows {
        let t = RowStats::of(&row.outcomes);
        let _ = writeln!(
            s,
            "| {} | {:.1} | {:.1} | {:.1} | {:.0}% | {:.1} | {:.4} | {:.2} | {:.2} | {} |",
            r.name(row.controller),
            t.j_mean_s,
            t.j_p50_s,
            t.j_p95_s,
            100.0 * t.success,
            t.lost_time_mean_s,
            t.infarct_probability_mean,
            t.x_end_mean_m * 1e3,
            deg(t.tilt_error_mean_rad),
            row.training_wall_s
                .map_or(String::new(), |w| format!("{w:.0}"))
        );
    }
    s
}

/// The learner report's section of the page (`title`: its heading).
pub fn render_learner(r: &TiltLearnerReport, json: &str, title: &str) -> String {
    let mut s = format!("## {title}\n\n");
    let _ = writeln!(
        s,
        "{}\n",
        r.provenance.line(&format!("bench/results/{json}"))
    );
    let first = r.held_out_seeds.first().copied().unwrap_or(0);
    let last = r.held_out_seeds.last().copied().unwrap_or(0);
    let seeds = r.ddpg_rows().count();
    let _ = writeln!(
        s,
        "The clinical task with the nominal tissue, the harm on the worst {} mm cell, the tilt \
         up to {} deg, the fold's incline drawn per patient uniformly in [{}, {}] deg (hidden; \
         the observation carries the blade's tilt and its end rows' imbalance). Every yardstick \
         is tuned on training patients 0-{}, and all are scored on {} held-out patients (seeds \
         {first}-{last}). DDPG sets the blade's position and its tilt, {seeds} training seeds of \
         at most {} episodes{}. The yardsticks took {:.0} s, the whole run {:.1} min.\n",
        sig(r.harm_cell_m * 1e3, 3),
        sig(deg(r.tilt_max_rad), 3),
        sig(deg(r.incline_range_rad[0]), 3),
        sig(deg(r.incline_range_rad[1]), 3),
        r.training_patients.saturating_sub(1),
        r.held_out_seeds.len(),
        r.max_episodes,
        r.window()
            .map_or(String::new(), |w| format!(", a memory {w}")),
        r.yardsticks_wall_s,
        r.wall_s / 60.0,
    );
    // The tuning.
    let _ = writeln!(s, "Tuned on the training patients (mean `J`):\n");
    if let Some(t) = r.best_tilt() {
        let _ = writeln!(
            s,
            "- the PI regulator's constant tilt, from {} tilts ({:.0} to {:.0} deg): {:.0} deg \
             ({:.1} s);",
            r.tilt_sweep.len(),
            r.tilt_sweep.first().map_or(f64::NAN, |p| deg(p.tilt_rad)),
            r.tilt_sweep.last().map_or(f64::NAN, |p| deg(p.tilt_rad)),
            deg(t.tilt_rad),
            t.train_j_mean_s
        );
    }
    if let Some(k) = r.best_constant() {
        let _ = writeln!(
            s,
            "- the learner's map held constant, from {} position and tilt pairs: position {:.2}, \
             tilt {:.0} deg ({:.1} s);",
            r.constant_sweep.len(),
            k.position,
            deg(k.tilt_rad),
            k.train_j_mean_s
        );
    }
    if let Some(h) = r.best_hold() {
        let _ = writeln!(
            s,
            "- the hold told each patient's incline, from {} positions: {:.2} ({:.1} s);",
            r.hold_sweep.len(),
            h.position,
            h.train_j_mean_s
        );
    }
    if let Some(k) = r.best_schedule() {
        let _ = writeln!(
            s,
            "- the optimum's family without releases told each patient's incline, from a \
             {}-point grid: ride {} mmHg at up to {} mm/s, hold {} mm under the exposure ({:.1} \
             s).",
            r.schedule_sweep.len(),
            k.pressure_mmhg,
            k.speed_mm_s,
            k.offset_mm,
            k.train_j_mean_s
        );
    }
    let o = &r.optimum;
    let _ = writeln!(
        s,
        "\nThe reference optimum (`clinical_optimum`, the schedule family with 0-{} releases) is \
         searched on the fold without its incline, which is where each patient's oracle tilt \
         puts the blade (the map reads the tilt relative to the surface; every patient shares \
         the nominal tissue). Its search gives `J` {} s with {} releases; it keeps {} \
         (ride {:.1} mmHg at up to {:.2} mm/s, hold {:.2} mm under the exposure, releases {:.2} \
         mm deep at {}).\n",
        o.j_by_releases_s.len().saturating_sub(1),
        o.j_by_releases_s
            .iter()
            .map(|j| format!("{j:.1}"))
            .collect::<Vec<_>>()
            .join(" / "),
        (0..o.j_by_releases_s.len())
            .map(|k| k.to_string())
            .collect::<Vec<_>>()
            .join(" / "),
        o.releases_s.len(),
        o.open_mmhg,
        o.open_speed_mm_s,
        o.hold_offset_mm,
        o.depth_mm,
        if o.releases_s.is_empty() {
            "none".to_string()
        } else {
            o.releases_s
                .iter()
                .map(|[t, d]| format!("{t:.0} s for {d:.0} s"))
                .collect::<Vec<_>>()
                .join(", ")
        }
    );
    s += &learner_table(r);

    // The comparisons.
    let ddpg: Vec<(u64, RowStats)> = r
        .ddpg_rows()
        .map(|(seed, row)| (seed, RowStats::of(&row.outcomes)))
        .collect();
    let stat = |c: LearnerController| r.row(c).map(|row| RowStats::of(&row.outcomes));
    s += "\nWhat the numbers say:\n\n";
    if !ddpg.is_empty() {
        let js: Vec<f64> = ddpg.iter().map(|(_, t)| t.j_mean_s).collect();
        let errs: Vec<f64> = ddpg
            .iter()
            .map(|(_, t)| deg(t.tilt_error_mean_rad))
            .collect();
        let lost: Vec<f64> = ddpg.iter().map(|(_, t)| t.lost_time_mean_s).collect();
        let inf: Vec<f64> = ddpg
            .iter()
            .map(|(_, t)| t.infarct_probability_mean)
            .collect();
        if let Some(sq) = stat(LearnerController::HoldSquare) {
            let _ = writeln!(
                s,
                "- The agents end {} deg from minus the incline on average (the square hold: \
                 {:.2} deg); they lose {} s of the surgeon's time and take the infarct \
                 probability to {} (the hold told the incline: {:.1} s and {:.3}).",
                range(&errs, 2),
                deg(sq.tilt_error_mean_rad),
                range(&lost, 0),
                range(&inf, 3),
                stat(LearnerController::HoldOracle).map_or(f64::NAN, |t| t.lost_time_mean_s),
                stat(LearnerController::HoldOracle)
                    .map_or(f64::NAN, |t| t.infarct_probability_mean),
            );
        }
        // Every yardstick that is neither an optimum-with-releases row nor DDPG.
        let memoryless = [
            LearnerController::PiSquare,
            LearnerController::PiConstantTilt,
            LearnerController::PiEvener,
            LearnerController::PiOracle,
            LearnerController::BestConstant,
            LearnerController::HoldSquare,
            LearnerController::HoldEvener,
            LearnerController::HoldOracle,
            LearnerController::PatientBestConstant,
            LearnerController::ScheduleEvener,
            LearnerController::ScheduleOracle,
            LearnerController::PatientBestSchedule,
        ];
        let best_rule = memoryless
            .iter()
            .filter_map(|&c| stat(c).map(|t| (c, t.j_mean_s)))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((c, j)) = best_rule {
            let worst_agent = js.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let best_agent = js.iter().copied().fold(f64::INFINITY, f64::min);
            let beaten = js.iter().filter(|&&x| x < j).count();
            let _ = writeln!(
                s,
                "- The best rule without releases is \"{}\", mean `J` {j:.1} s. {beaten} of {} \
                 agents beat it (mean `J` {}; the best agent's {:.1} s is {:.2} times the rule's, \
                 the worst's {:.2}).",
                r.name(c),
                js.len(),
                range(&js, 1),
                best_agent,
                best_agent / j,
                worst_agent / j
            );
        }
        if let Some(opt) = stat(LearnerController::OptimumEvener) {
            let ratios: Vec<f64> = js.iter().map(|j| j / opt.j_mean_s).collect();
            let _ = writeln!(
                s,
                "- The reference optimum's releases with the evener score {:.1} s mean ({:.1} \
                 p95); the agents' mean `J` is {}x that. The optimum's row is a designed \
                 controller (a schedule tuned to the shared tissue, plus integral action on \
                 the imbalance), and it is what to beat.",
                opt.j_mean_s,
                opt.j_p95_s,
                range(&ratios, 2)
            );
        }
        if let (Some(init), Some(w)) = (
            stat(LearnerController::DdpgInitialised),
            r.ddpg_rows()
                .filter_map(|(_, row)| row.training_wall_s)
                .reduce(f64::max),
        ) {
            let eps: Vec<String> = r
                .ddpg_rows()
                .map(|(_, row)| row.episodes.map_or("saved".into(), |e| e.to_string()))
                .collect();
            let _ = writeln!(
                s,
                "- As initialised the policy scores {:.1} s mean. The training runs took {} \
                 episodes (each keeps its best-evaluated agent), at most {w:.0} s each.",
                init.j_mean_s,
                eps.join(", ")
            );
        }
    }
    s
}
