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

use serde::{Deserialize, Serialize};

use super::{sig, Provenance};
use crate::stats::percentile;
use crate::tissue::pa_to_mmhg;
use crate::Result;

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

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// The median of `v`: the middle value, or the mean of the two middle
/// values of an even count (NaN when empty).
fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    match s.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => s[n / 2],
        n => 0.5 * (s[n / 2 - 1] + s[n / 2]),
    }
}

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

// ---------------------------------------------------------------------
// The tilt control.
// ---------------------------------------------------------------------

/// The figures of `tilt_control`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TiltControlReport {
    /// Where it ran.
    pub provenance: Provenance,
    /// The fold's incline against the square blade on the single patient, rad.
    pub incline_rad: f64,
    /// The largest tilt the control may command, rad.
    pub tilt_max_rad: f64,
    /// The single patient's run, on the harm cell of the command line.
    pub single: SingleRun,
    /// The same patient on a finer harm cell (square, oracle, the chosen
    /// gain), when the command line's cell is not already it.
    pub fine: Option<SingleRun>,
    /// `eval --controller pressure --episodes N --randomize [--tilt-gain
    /// G]` on `clinical-robust` with the fixed incline.
    pub over_patients: OverPatients,
    /// `clinical-robust` patients with the incline drawn per patient.
    pub drawn: DrawnInclines,
    /// Eq. 1 through the rapier arm on `variational` (`None` with `--no-arm`).
    pub arm: Option<Vec<ArmRow>>,
    /// Wall time of the whole run, s.
    pub wall_s: f64,
}

/// One patient (seed 0) of the clinical task, the tuned pressure PI
/// regulator for the displacement.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SingleRun {
    /// The side of the cells the worst region's harm is scored on, m.
    pub harm_cell_m: f64,
    /// The square blade, the oracle, then the evener at each gain swept.
    pub rows: Vec<SingleRow>,
}

/// A blade's tilt rule on the single patient.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TiltRule {
    /// The blade held square.
    Square,
    /// The blade held at minus the incline (told the incline).
    Oracle,
    /// The tilt evener at this gain, rad/s per unit end-row imbalance.
    Evener {
        /// The gain, rad/s.
        gain_rad_s: f64,
    },
}

/// One episode's figures.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SingleRow {
    /// The tilt rule.
    pub rule: TiltRule,
    /// The episode's cost `J`, s.
    pub j_s: f64,
    /// The peak cell's largest pressure over the episode, Pa.
    pub peak_cell_max_pa: f64,
    /// The peak cell's mean pressure over the steps in contact, Pa.
    pub peak_cell_mean_pa: f64,
    /// The blade's tilt at the last step, rad.
    pub tilt_end_rad: f64,
    /// The end rows' imbalance `(tip - heel) / (tip + heel)` at the last step.
    pub imbalance_end: f64,
}

impl SingleRun {
    /// The row of `rule`.
    pub fn row(&self, rule: TiltRule) -> Option<&SingleRow> {
        self.rows.iter().find(|r| r.rule == rule)
    }

    /// The evener's rows, in the sweep's order.
    pub fn evener_rows(&self) -> impl Iterator<Item = (f64, &SingleRow)> {
        self.rows.iter().filter_map(|r| match r.rule {
            TiltRule::Evener { gain_rad_s } => Some((gain_rad_s, r)),
            _ => None,
        })
    }

    /// The gain chosen by the sweep: the least peak cell mean (to
    /// [`GAIN_TIE_MMHG`]), then the least peak cell maximum; the first of
    /// equals.
    pub fn best_gain_rad_s(&self) -> Option<f64> {
        let mut best: Option<((f64, f64), f64)> = None;
        for (gain, r) in self.evener_rows() {
            let key = (
                (pa_to_mmhg(r.peak_cell_mean_pa) / GAIN_TIE_MMHG).round(),
                r.peak_cell_max_pa,
            );
            if best.is_none_or(|(b, _)| key < b) {
                best = Some((key, gain));
            }
        }
        best.map(|(_, g)| g)
    }

    /// The evener's row at the chosen gain.
    pub fn best_evener(&self) -> Option<&SingleRow> {
        let g = self.best_gain_rad_s()?;
        self.row(TiltRule::Evener { gain_rad_s: g })
    }
}

/// `eval`'s aggregate over drawn patients, the blade square and with the
/// evener.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OverPatients {
    /// The patients (`--episodes`, seeds 0 on).
    pub episodes: u64,
    /// The side of the harm cells, m.
    pub harm_cell_m: f64,
    /// The evener's gain (`--tilt-gain`), rad/s.
    pub gain_rad_s: f64,
    /// The blade square.
    pub square: EvalFigures,
    /// With the evener.
    pub evener: EvalFigures,
}

/// The figures of one `eval` aggregate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalFigures {
    /// Mean `J`, s.
    pub j_mean_s: f64,
    /// Median `J`, s.
    pub j_p50_s: f64,
    /// 95th percentile of `J`, s.
    pub j_p95_s: f64,
    /// The worst episode's peak cell, Pa.
    pub peak_cell_max_pa: f64,
    /// The worst region's infarct probability, mean over the patients.
    pub worst_region_infarct_probability_mean: f64,
    /// The fraction of successes.
    pub success_rate: f64,
}

/// Patients whose fold inclines differently.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DrawnInclines {
    /// The incline's range, drawn uniformly per patient, rad.
    pub incline_range_rad: [f64; 2],
    /// The side of the harm cells, m.
    pub harm_cell_m: f64,
    /// The training patients the constant tilt is chosen on (`0..N`).
    pub training_patients: u64,
    /// The constant tilts tried on them and their mean `J`.
    pub tilt_sweep: Vec<TiltPoint>,
    /// The held-out patients' seeds (every row's figures follow them).
    pub held_out_seeds: Vec<u64>,
    /// The evener's gain, rad/s.
    pub evener_gain_rad_s: f64,
    /// The square blade, the best constant tilt, the evener, the oracle.
    pub rows: Vec<DrawnRow>,
}

/// A constant tilt's training mean.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TiltPoint {
    /// The tilt, rad.
    pub tilt_rad: f64,
    /// Mean `J` over the training patients, s.
    pub train_j_mean_s: f64,
}

/// A tilt rule over the held-out patients with drawn inclines.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DrawnRule {
    /// The blade square.
    Square,
    /// The best constant tilt of the training sweep.
    BestConstantTilt,
    /// The evener.
    Evener,
    /// Minus each patient's incline.
    Oracle,
}

/// One rule's held-out figures.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DrawnRow {
    /// The rule.
    pub rule: DrawnRule,
    /// `J` per held-out patient, s.
    pub j_s: Vec<f64>,
    /// The peak cell's episode maximum per held-out patient, Pa.
    pub peak_cell_max_pa: Vec<f64>,
}

impl DrawnInclines {
    /// The constant tilt chosen on the training patients.
    pub fn best_tilt(&self) -> Option<&TiltPoint> {
        first_min(&self.tilt_sweep, |p| p.train_j_mean_s)
    }

    /// The row of `rule`.
    pub fn row(&self, rule: DrawnRule) -> Option<&DrawnRow> {
        self.rows.iter().find(|r| r.rule == rule)
    }
}

/// Eq. 1 through the arm.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ArmRow {
    /// The controller, in words.
    pub name: String,
    /// The episode's cost `J` (the seed's task: dimensionless).
    pub j: f64,
    /// Success.
    pub success: bool,
    /// Why it terminated, if it did (the termination's name).
    pub termination: Option<String>,
    /// The blade face centre's displacement at the end, m.
    pub face_centre_end_m: f64,
    /// The fold's displacement at the end, m.
    pub fold_end_m: f64,
    /// The peak cell's largest pressure, Pa.
    pub peak_cell_max_pa: f64,
    /// The tilt measured from the blade's pose at the end, rad.
    pub tilt_end_rad: f64,
    /// The measured tilt minus the one the orientation loop held, rad.
    pub tilt_tracking_error_rad: f64,
    /// The end rows' imbalance at the end.
    pub imbalance_end: f64,
}

fn rule_name(rule: TiltRule, incline_rad: f64) -> String {
    match rule {
        TiltRule::Square => "pressure PI, blade square".into(),
        TiltRule::Oracle => format!(
            "pressure PI, blade held at minus the incline ({} deg; the oracle)",
            sig(-deg(incline_rad), 3)
        ),
        TiltRule::Evener { gain_rad_s } => {
            format!("pressure PI + tilt evener, gain {gain_rad_s} rad/s")
        }
    }
}

/// The single patient's table, as `tilt_control` prints it.
pub fn single_table(run: &SingleRun, incline_rad: f64) -> String {
    let mut s = String::from(
        "| controller | J (s) | peak cell max (mmHg) | peak cell mean in contact (mmHg) | tilt \
         at the end (deg) | imbalance at the end |\n|---|---:|---:|---:|---:|---:|\n",
    );
    for r in &run.rows {
        let _ = writeln!(
            s,
            "| {} | {:.1} | {:.1} | {:.1} | {:.3} | {:+.4} |",
            rule_name(r.rule, incline_rad),
            r.j_s,
            pa_to_mmhg(r.peak_cell_max_pa),
            pa_to_mmhg(r.peak_cell_mean_pa),
            deg(r.tilt_end_rad),
            r.imbalance_end
        );
    }
    s
}

fn drawn_name(d: &DrawnInclines, rule: DrawnRule) -> String {
    match rule {
        DrawnRule::Square => "blade square".into(),
        DrawnRule::BestConstantTilt => format!(
            "best constant tilt ({:.0} deg)",
            d.best_tilt().map_or(f64::NAN, |p| deg(p.tilt_rad))
        ),
        DrawnRule::Evener => format!("tilt evener, {} rad/s", d.evener_gain_rad_s),
        DrawnRule::Oracle => "oracle (minus each patient's incline)".into(),
    }
}

/// The drawn-incline table, as `tilt_control` prints it.
pub fn drawn_table(d: &DrawnInclines) -> String {
    let first = d.held_out_seeds.first().copied().unwrap_or(0);
    let last = d.held_out_seeds.last().copied().unwrap_or(0);
    let mut s = format!(
        "| controller (held-out patients {first}-{last}) | J mean (s) | J p50 (s) | peak cell, \
         mean of the episode maxima (mmHg) |\n|---|---:|---:|---:|\n"
    );
    for r in &d.rows {
        let _ = writeln!(
            s,
            "| {} | {:.1} | {:.1} | {:.1} |",
            drawn_name(d, r.rule),
            mean(&r.j_s),
            median(&r.j_s),
            pa_to_mmhg(mean(&r.peak_cell_max_pa))
        );
    }
    s
}

/// The arm's table, as `tilt_control` prints it.
pub fn arm_table(rows: &[ArmRow]) -> String {
    let mut s = String::from(
        "| controller | J | J / J (square) | success | blade face centre at the end (mm) | \
         fold at the end (mm) | peak cell max (mmHg) | tilt at the end (deg) | measured minus \
         held (deg) | imbalance at the end |\n|---|---:|---:|---|---:|---:|---:|---:|---:|---:|\n",
    );
    let square = rows.first().map_or(f64::NAN, |r| r.j);
    for r in rows {
        let _ = writeln!(
            s,
            "| {} | {:.4e} | {:.6} | {} | {:.3} | {:.3} | {:.2} | {:.3} | {:.1e} | {:+.4} |",
            r.name,
            r.j,
            r.j / square,
            match (&r.termination, r.success) {
                (None, true) => "yes".to_string(),
                (None, false) => "no".to_string(),
                (Some(t), _) => format!("no ({t})"),
            },
            r.face_centre_end_m * 1e3,
            r.fold_end_m * 1e3,
            pa_to_mmhg(r.peak_cell_max_pa),
            deg(r.tilt_end_rad),
            deg(r.tilt_tracking_error_rad),
            r.imbalance_end
        );
    }
    s
}

fn percent_change(from: f64, to: f64) -> String {
    format!("{:+.0}%", 100.0 * (to / from - 1.0))
}

/// The control report's section of the page.
pub fn render_control(r: &TiltControlReport) -> String {
    let mut s = String::from("## The tilt control\n\n");
    let _ = writeln!(
        s,
        "{}\n",
        r.provenance.line("bench/results/tilt_control.json")
    );
    let one = &r.single;
    let _ = writeln!(
        s,
        "One patient (seed 0) of the clinical task, the nominal tissue, the fold's surface \
         inclined {} deg against the square blade (hidden from the controller), the tilt up to \
         {} deg, the worst region's harm on {} mm cells; the tuned pressure PI regulator sets \
         the displacement. The evener's gain is swept and chosen by the peak cell's mean over \
         the steps in contact (to {GAIN_TIE_MMHG} mmHg), then its maximum. The whole run took \
         {:.1} min.\n",
        sig(deg(r.incline_rad), 3),
        sig(deg(r.tilt_max_rad), 3),
        sig(one.harm_cell_m * 1e3, 3),
        r.wall_s / 60.0
    );
    s += &single_table(one, r.incline_rad);
    let best = one.best_gain_rad_s();
    let square = one.row(TiltRule::Square);
    let oracle = one.row(TiltRule::Oracle);
    if let (Some(g), Some(ev), Some(sq), Some(or)) = (best, one.best_evener(), square, oracle) {
        let _ = writeln!(
            s,
            "\n- The sweep chooses {g} rad/s. Reading the end rows' imbalance alone, the evener \
             ends at {:.3} deg (the oracle holds {:.3}) and scores the oracle's `J` to {:.2}% \
             ({:.1} s against {:.1} s).\n- The square blade's tip region pays for the incline: \
             its `J` is {:.2} times the evened blade's, its peak cell {:.1} mmHg against {:.1}.",
            deg(ev.tilt_end_rad),
            deg(or.tilt_end_rad),
            100.0 * (ev.j_s / or.j_s - 1.0).abs(),
            ev.j_s,
            or.j_s,
            sq.j_s / ev.j_s,
            pa_to_mmhg(sq.peak_cell_max_pa),
            pa_to_mmhg(ev.peak_cell_max_pa),
        );
        let worst = one.evener_rows().max_by(|a, b| a.1.j_s.total_cmp(&b.1.j_s));
        if let Some((wg, w)) = worst {
            let at_bound = (w.tilt_end_rad.abs() - r.tilt_max_rad).abs() < 1e-9;
            let _ = writeln!(
                s,
                "- The sweep's worst gain is {wg} rad/s: `J` {:.1} s, ending at {:.3} deg{}.",
                w.j_s,
                deg(w.tilt_end_rad),
                if at_bound {
                    " (the bound: it rings)"
                } else {
                    ""
                }
            );
        }
    }
    if let Some(fine) = &r.fine {
        let _ = writeln!(
            s,
            "\nThe same patient with the harm on {} mm cells:\n",
            sig(fine.harm_cell_m * 1e3, 3)
        );
        s += &single_table(fine, r.incline_rad);
        let js: Vec<f64> = fine.rows.iter().map(|r| r.j_s).collect();
        let lo = js.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = js.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if let (Some(sq), Some(or), Some(ev)) = (
            fine.row(TiltRule::Square),
            fine.row(TiltRule::Oracle),
            fine.rows
                .iter()
                .find(|r| matches!(r.rule, TiltRule::Evener { .. })),
        ) {
            let _ = writeln!(
                s,
                "\nOn these cells `J` spans {lo:.1}-{hi:.1} s whatever the tilt ({:.2}% apart). \
                 The evener takes the peak cell from {:.1} mmHg (square) to {:.1} (the oracle's \
                 {:.1}).",
                100.0 * (hi / lo - 1.0),
                pa_to_mmhg(sq.peak_cell_max_pa),
                pa_to_mmhg(ev.peak_cell_max_pa),
                pa_to_mmhg(or.peak_cell_max_pa),
            );
        }
    }

    let o = &r.over_patients;
    let _ = writeln!(
        s,
        "\n### Over patients, through `eval`\n\n`eval --config F --controller pressure \
         --episodes {} --randomize --json [--tilt-gain {}]`, F holding `preset = \
         \"clinical-robust\"`, the tilt control, the {} deg incline and {} mm harm cells (the \
         library's `run::eval::eval`, as the command runs it):\n\n\
         | | blade square | tilt evener | change |\n|---|---:|---:|---:|",
        o.episodes,
        o.gain_rad_s,
        sig(deg(r.incline_rad), 3),
        sig(o.harm_cell_m * 1e3, 3),
    );
    let (a, b) = (&o.square, &o.evener);
    for (name, x, y, digits) in [
        ("J mean (s)", a.j_mean_s, b.j_mean_s, 1),
        ("J p50 (s)", a.j_p50_s, b.j_p50_s, 1),
        ("J p95 (s)", a.j_p95_s, b.j_p95_s, 1),
        (
            "worst peak cell (mmHg)",
            pa_to_mmhg(a.peak_cell_max_pa),
            pa_to_mmhg(b.peak_cell_max_pa),
            1,
        ),
        (
            "worst region's infarct probability, mean",
            a.worst_region_infarct_probability_mean,
            b.worst_region_infarct_probability_mean,
            3,
        ),
        ("success", a.success_rate, b.success_rate, 2),
    ] {
        let _ = writeln!(
            s,
            "| {name} | {x:.digits$} | {y:.digits$} | {} |",
            percent_change(x, y)
        );
    }

    let d = &r.drawn;
    let _ = writeln!(
        s,
        "\n### An incline drawn per patient\n\n`clinical-robust` tissues, the incline uniform in \
         [{}, {}] deg per patient, harm on the worst {} mm cell. The constant tilt is chosen on \
         training patients 0-{} from the grid below; everything is scored on the held-out \
         patients.\n\nConstant tilts on the training patients, mean `J` (s): {}.\n",
        sig(deg(d.incline_range_rad[0]), 3),
        sig(deg(d.incline_range_rad[1]), 3),
        sig(d.harm_cell_m * 1e3, 3),
        d.training_patients.saturating_sub(1),
        d.tilt_sweep
            .iter()
            .map(|p| format!("{:.0} deg {:.1}", deg(p.tilt_rad), p.train_j_mean_s))
            .collect::<Vec<_>>()
            .join(", ")
    );
    s += &drawn_table(d);
    if let (Some(sq), Some(c), Some(ev), Some(or)) = (
        d.row(DrawnRule::Square),
        d.row(DrawnRule::BestConstantTilt),
        d.row(DrawnRule::Evener),
        d.row(DrawnRule::Oracle),
    ) {
        let (sq, c, ev, or) = (mean(&sq.j_s), mean(&c.j_s), mean(&ev.j_s), mean(&or.j_s));
        let _ = writeln!(
            s,
            "\nThe best constant tilt on new patients scores {} of the square blade's mean `J`{}. \
             The evener reads each patient: {} of the square blade's mean, the oracle's to \
             {:.2}%.",
            percent_of(c, sq),
            if c > sq {
                " (worse: no one tilt suits folds that incline differently)"
            } else {
                ""
            },
            percent_of(ev, sq),
            100.0 * (ev / or - 1.0).abs()
        );
    }

    if let Some(arm) = &r.arm {
        s += "\n### Through the arm\n\nEq. 1 on `variational` (10 mm, 4 s), the arm's fold a \
              box square to the retraction axis (an inclined one is not built):\n\n";
        s += &arm_table(arm);
        if let [sq, ev, turned, ..] = arm.as_slice() {
            let _ = writeln!(
                s,
                "\n- On the square fold the evener keeps the blade square: `J` within {:.1e} \
                 of the square blade's.\n- A tilt the controller asks for is tracked by the \
                 orientation loop to {:.1e} deg. The map follows the pose: imbalance {:+.2}, \
                 peak cell {:.1} mmHg against {:.1} square.\n- The rigid box then meets the \
                 blade at its deeper end: the fold ends at {:.2} mm while the face centre is at \
                 {:.2} mm.",
                (ev.j / sq.j - 1.0).abs(),
                deg(turned.tilt_tracking_error_rad).abs(),
                turned.imbalance_end,
                pa_to_mmhg(turned.peak_cell_max_pa),
                pa_to_mmhg(sq.peak_cell_max_pa),
                turned.fold_end_m * 1e3,
                turned.face_centre_end_m * 1e3,
            );
        }
    }
    s
}

fn percent_of(x: f64, of: f64) -> String {
    format!("{:.0}%", 100.0 * x / of)
}

// ---------------------------------------------------------------------
// The learner.
// ---------------------------------------------------------------------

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
                let window = if self.history_steps > 0 {
                    format!(
                        ", window of {} samples {} s apart",
                        self.history_steps,
                        self.history_stride as f64 * self.ts_s
                    )
                } else {
                    String::new()
                };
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

fn range(v: &[f64], digits: usize) -> String {
    let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if format!("{lo:.digits$}") == format!("{hi:.digits$}") {
        format!("{lo:.digits$}")
    } else {
        format!("{lo:.digits$}-{hi:.digits$}")
    }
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
        if r.history_steps > 0 {
            format!(
                ", a memory window of {} samples {} s apart",
                r.history_steps,
                r.history_stride as f64 * r.ts_s
            )
        } else {
            String::new()
        },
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
