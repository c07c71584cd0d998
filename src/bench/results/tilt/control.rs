//! The tilt control's report and its part of the page.

use std::fmt::Write as _;

use serde::{Deserialize, Serialize};

use super::*;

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
