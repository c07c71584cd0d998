//! The blade's tilt as a control (`[task] tilt_max_rad`): on a fold whose
//! surface is inclined against the blade held square (`surface_incline_rad`,
//! hidden from the controller), the square blade loads its tip; the
//! `TiltEvener` reads the imbalance of the blade's two end rows and turns
//! the blade until they press alike. Measured beside the square blade and
//! an oracle that holds the incline, on the clinical task (the tuned
//! pressure PI regulator for the displacement, the worst region's harm on
//! 2 mm cells scored) and through the rapier arm (Eq. 1 on `variational`).
//! The evener's one gain is chosen by a printed sweep. Then the same
//! patient on 2 mm harm cells, `eval`'s figures over 20 drawn
//! `clinical-robust` patients with and without the evener (through the
//! library's `run::eval::eval`), and patients whose incline is drawn.
//!
//! `cargo run --release -p experiments -- tilt_control [--incline-deg D]
//! [--harm-cell-mm C] [--no-arm] [--out FILE] [--force]` (default 3 deg,
//! 2 mm). The report (`bench::results::tilt::TiltControlReport`) goes to
//! `--out` (default `bench/results/tilt_control.json`; an existing file is
//! refused without `--force`); the tables are printed as the page shows
//! them.

use neuroretract::bench::results::tilt::{
    self, ArmRow, DrawnInclines, DrawnRow, DrawnRule, EvalFigures, OverPatients, SingleRow,
    SingleRun, TiltControlReport, TiltPoint, TiltRule,
};
use neuroretract::config::Config;
use neuroretract::control::{
    rollout, ClinicalGeometry, Controller, Eq1, PressureRegulator, Rollout, TiltEvener,
};
use neuroretract::env::KinematicEnv;
use neuroretract::run::eval::{self as evaluation, ControllerKind, ReportBody};
use neuroretract::task::{Preset, TiltSpec};

/// The largest tilt the control may command, rad (5 deg).
const TILT_MAX_RAD: f64 = 0.087_266_462_599_716_48;

/// The evener's gains swept on the single patient, rad/s.
const GAINS_RAD_S: [f64; 7] = [0.001, 0.003, 0.01, 0.03, 0.1, 0.3, 1.0];

/// The finer harm cell the single patient is also scored on, mm.
const FINE_CELL_MM: f64 = 2.0;

/// The patients of `eval`'s over-patients figures (seeds 0 on).
const EVAL_EPISODES: u64 = 20;

fn arg(name: &str) -> Option<String> {
    let args: Vec<String> = crate::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1).cloned())
}

/// Peak cell over the episode (Pa), its mean over the steps in contact
/// (Pa), the last step's tilt (rad) and end-row imbalance.
fn figures(r: &Rollout) -> (f64, f64, f64, f64) {
    let peaks: Vec<f64> = r
        .steps
        .iter()
        .filter_map(|s| s.peak_cell_pa)
        .filter(|p| *p > 0.0)
        .collect();
    let peak = peaks.iter().fold(0.0_f64, |m, p| m.max(*p));
    let mean = peaks.iter().sum::<f64>() / peaks.len().max(1) as f64;
    let last = r.steps.last().map_or(0.0, |s| s.tilt_rad);
    let imbalance = r.steps.last().and_then(|s| s.end_imbalance).unwrap_or(0.0);
    (peak, mean, last, imbalance)
}

/// The single-patient row of `rule` from its rollout.
fn single_row(rule: TiltRule, r: &Rollout) -> SingleRow {
    let (peak, mean, tilt, imbalance) = figures(r);
    SingleRow {
        rule,
        j_s: r.j,
        peak_cell_max_pa: peak,
        peak_cell_mean_pa: mean,
        tilt_end_rad: tilt,
        imbalance_end: imbalance,
    }
}

/// The clinical task on the nominal tissue, its harm on cells of side
/// `harm_cell_mm`, the fold inclined `incline_rad`, with the tilt control.
fn inclined_clinical(harm_cell_mm: f64, incline_rad: f64) -> anyhow::Result<Config> {
    let mut config = Config::preset(Preset::Clinical);
    if let Some(c) = &mut config.task.clinical {
        c.harm_cell_m = Some(harm_cell_mm * 1e-3);
    }
    config.task.tilt = Some(TiltSpec {
        surface_incline_rad: Some(incline_rad),
        ..TiltSpec::new(TILT_MAX_RAD)
    });
    config.validate()?;
    Ok(config)
}

/// Patient 0 under the square blade, the oracle and the evener at each of
/// `gains_rad_s`.
fn single(config: &Config, incline_rad: f64, gains_rad_s: &[f64]) -> anyhow::Result<SingleRun> {
    let mut env = KinematicEnv::new(config.task.clone(), config.tissue.build()?);
    let g = ClinicalGeometry::of(&config.task, config.tissue.area_m2)
        .ok_or_else(|| anyhow::anyhow!("the clinical task has a geometry"))?;
    let mut rows = vec![
        single_row(
            TiltRule::Square,
            &rollout(&mut env, &mut PressureRegulator::tuned(g), 0),
        ),
        single_row(
            TiltRule::Oracle,
            &rollout(
                &mut env,
                &mut TiltEvener::holding(PressureRegulator::tuned(g), -incline_rad, &config.task),
                0,
            ),
        ),
    ];
    for &gain in gains_rad_s {
        let r = rollout(
            &mut env,
            &mut TiltEvener::new(PressureRegulator::tuned(g), gain, &config.task),
            0,
        );
        rows.push(single_row(TiltRule::Evener { gain_rad_s: gain }, &r));
    }
    let harm_cell_m = config
        .task
        .clinical
        .as_ref()
        .and_then(|c| c.harm_cell_m)
        .unwrap_or(f64::NAN);
    Ok(SingleRun { harm_cell_m, rows })
}

/// `eval`'s aggregate figures of `config` over [`EVAL_EPISODES`] drawn
/// patients with the pressure PI regulator, the evener at `gain` if any.
fn eval_figures(config: &Config, gain: Option<f64>) -> anyhow::Result<EvalFigures> {
    let mut request = evaluation::Request::new(ControllerKind::Pressure);
    request.episodes = EVAL_EPISODES;
    request.randomize = true;
    request.tilt_gain = gain;
    let e = evaluation::eval(config.clone(), &request)?;
    let ReportBody::Aggregate(a) = &e.report.body else {
        anyhow::bail!("eval over {EVAL_EPISODES} episodes gives an aggregate");
    };
    let clinical = a
        .clinical
        .as_ref()
        .ok_or_else(|| anyhow::anyhow!("a clinical task has clinical books"))?;
    Ok(EvalFigures {
        j_mean_s: a.j_mean,
        j_p50_s: a.j_p50,
        j_p95_s: a.j_p95,
        peak_cell_max_pa: a.map.peak_cell_pressure_pa,
        worst_region_infarct_probability_mean: clinical.worst_region.infarct_probability_mean,
        success_rate: a.success_rate,
    })
}

/// A displacement controller whose blade turns towards `tilt_rad` from
/// step `from_step` on, at `rate_rad_per_step` (square before).
struct TiltFrom<C> {
    inner: C,
    from_step: usize,
    tilt_rad: f64,
    rate_rad_per_step: f64,
    step: usize,
}

impl<C: Controller> Controller for TiltFrom<C> {
    fn act(&mut self, obs: &neuroretract::env::Obs) -> f64 {
        self.inner.act(obs)
    }
    fn reset(&mut self) {
        self.step = 0;
        self.inner.reset();
    }
    fn tilt_rad(&mut self, _obs: &neuroretract::env::Obs) -> Option<f64> {
        self.step += 1;
        let turned = self.step.saturating_sub(self.from_step) as f64 * self.rate_rad_per_step;
        Some(turned.min(self.tilt_rad.abs()).copysign(self.tilt_rad))
    }
}

pub fn main() -> anyhow::Result<()> {
    let incline_deg: f64 = match arg("--incline-deg") {
        None => 3.0,
        Some(s) => s
            .parse()
            .map_err(|_| anyhow::anyhow!("--incline-deg: `{s}` is not a number"))?,
    };
    let incline = incline_deg.to_radians();
    let no_arm = crate::args().any(|a| a == "--no-arm");
    let harm_cell_mm: f64 = match arg("--harm-cell-mm") {
        None => 2.0,
        Some(s) => s
            .parse()
            .map_err(|_| anyhow::anyhow!("--harm-cell-mm: `{s}` is not a number"))?,
    };

    let (out_path, force, provenance) = crate::report_target(tilt::CONTROL_JSON)?;
    let t_run = std::time::Instant::now();

    // The clinical task, its harm on the worst cell, with the tilt.
    let config = inclined_clinical(harm_cell_mm, incline)?;
    let t0 = std::time::Instant::now();
    let one = single(&config, incline, &GAINS_RAD_S)?;
    println!(
        "clinical, fold inclined {incline_deg} deg, harm on the worst {harm_cell_mm} mm cell ({:.1} s with the tilt tables)",
        t0.elapsed().as_secs_f64()
    );
    print!("{}", tilt::single_table(&one, incline));
    // The gain by the peak cell's mean over the retraction (the worst
    // region's harm follows it; J moves little once that region infarcts),
    // then its maximum.
    let best_gain = one
        .best_gain_rad_s()
        .ok_or_else(|| anyhow::anyhow!("a sweep of gains"))?;
    println!("best gain by the peak cell's mean (then its maximum): {best_gain} rad/s");

    let fine = if (harm_cell_mm - FINE_CELL_MM).abs() > 1e-9 {
        let fine = single(
            &inclined_clinical(FINE_CELL_MM, incline)?,
            incline,
            &[best_gain],
        )?;
        println!("\nthe same patient, harm on the worst {FINE_CELL_MM} mm cell");
        print!("{}", tilt::single_table(&fine, incline));
        Some(fine)
    } else {
        None
    };

    // Over drawn clinical-robust patients, the fold inclined the same.
    let mut robust = Config::preset(Preset::ClinicalRobust);
    if let Some(c) = &mut robust.task.clinical {
        c.harm_cell_m = Some(harm_cell_mm * 1e-3);
    }
    robust.task.tilt = Some(TiltSpec {
        surface_incline_rad: Some(incline),
        ..TiltSpec::new(TILT_MAX_RAD)
    });
    robust.validate()?;
    let over_patients = OverPatients {
        episodes: EVAL_EPISODES,
        harm_cell_m: harm_cell_mm * 1e-3,
        gain_rad_s: best_gain,
        square: eval_figures(&robust, None)?,
        evener: eval_figures(&robust, Some(best_gain))?,
    };
    println!(
        "\neval over {EVAL_EPISODES} clinical-robust patients, fold inclined {incline_deg} deg: J mean {:.1} -> {:.1} s with the evener",
        over_patients.square.j_mean_s, over_patients.evener.j_mean_s
    );

    let drawn = drawn_inclines(harm_cell_mm, best_gain)?;

    let arm = if no_arm {
        None
    } else {
        Some(arm_rows(best_gain)?)
    };
    let report = TiltControlReport {
        provenance,
        incline_rad: incline,
        tilt_max_rad: TILT_MAX_RAD,
        single: one,
        fine,
        over_patients,
        drawn,
        arm,
        wall_s: t_run.elapsed().as_secs_f64(),
    };
    neuroretract::bench::results::write(&out_path, &report, force, "--out")?;
    println!("wrote {}", out_path.display());
    Ok(())
}

/// Eq. 1 through the arm on `variational`, square, with the evener at
/// `gain_rad_s`, and with a tilt asked for.
fn arm_rows(gain_rad_s: f64) -> anyhow::Result<Vec<ArmRow>> {
    // Through the arm: Eq. 1 on the seed's task. The arm's fold is a box
    // square to the retraction axis (an inclined one is not built), so the
    // evener must keep the blade square, and a tilt the controller asks for
    // (turning to -3 deg from 0.5 s, in the fold) is tracked by the
    // orientation loop.
    let mut arm_cfg = Config::preset(Preset::Variational);
    arm_cfg.task.tilt = Some(TiltSpec::new(TILT_MAX_RAD));
    arm_cfg.validate()?;
    let mut arm = neuroretract::env::build::arm(&arm_cfg, None)?;
    println!("\nthrough the arm: Eq. 1 on `variational` (10 mm, 4 s), a square fold");
    let ctls: Vec<(String, Box<dyn Controller>)> = vec![
        (
            "Eq. 1, blade square".into(),
            Box::new(Eq1::for_task(&arm_cfg.task)),
        ),
        (
            format!("Eq. 1 + tilt evener, gain {gain_rad_s} rad/s"),
            Box::new(TiltEvener::new(
                Eq1::for_task(&arm_cfg.task),
                gain_rad_s,
                &arm_cfg.task,
            )),
        ),
        (
            "Eq. 1, blade turned to -3 deg at 1 deg/s from 0.5 s".into(),
            Box::new(TiltFrom {
                inner: Eq1::for_task(&arm_cfg.task),
                from_step: 25,
                tilt_rad: -3f64.to_radians(),
                rate_rad_per_step: 1f64.to_radians() * arm_cfg.task.ts_s,
                step: 0,
            }),
        ),
    ];
    let mut rows = Vec::new();
    for (name, mut c) in ctls {
        let r = rollout(&mut arm, c.as_mut(), 0);
        let (peak, _, tilt, imb) = figures(&r);
        let held = arm.world().held_tilt_rad().0;
        let sn = *arm.world().sensing();
        rows.push(ArmRow {
            name,
            j: r.j,
            success: r.success,
            termination: r.termination.map(|t| format!("{t:?}")),
            face_centre_end_m: sn.x_true_m,
            fold_end_m: sn.fold_x_m,
            peak_cell_max_pa: peak,
            tilt_end_rad: tilt,
            tilt_tracking_error_rad: tilt - held,
            imbalance_end: imb,
        });
    }
    print!("{}", tilt::arm_table(&rows));
    Ok(rows)
}

/// Patients whose fold inclines differently: `clinical-robust` tissues and
/// an incline drawn per patient in [-4, 4] deg. The best constant tilt is
/// chosen on training patients (seeds 0-19) from a 1-deg grid and scored,
/// with the square blade, the evener and the oracle (minus each patient's
/// incline), on 20 held-out patients (seeds 1000-1019).
fn drawn_inclines(harm_cell_mm: f64, gain_rad_s: f64) -> anyhow::Result<DrawnInclines> {
    let max_incline = 4f64.to_radians();
    let mut c = Config::preset(Preset::ClinicalRobust);
    if let Some(cl) = &mut c.task.clinical {
        cl.harm_cell_m = Some(harm_cell_mm * 1e-3);
    }
    c.task.tilt = Some(TiltSpec {
        surface_incline_range_rad: Some([-max_incline, max_incline]),
        ..TiltSpec::new(TILT_MAX_RAD)
    });
    c.validate()?;
    let mut env = KinematicEnv::new(c.task.clone(), c.tissue.build()?)
        .with_randomization(c.randomization.clone());
    let g = ClinicalGeometry::of(&c.task, c.tissue.area_m2)
        .ok_or_else(|| anyhow::anyhow!("the clinical task has a geometry"))?;
    let grid: Vec<f64> = (-4..=4).map(|d| f64::from(d).to_radians()).collect();
    // Seed by seed, so each patient's tilt table is solved once.
    let mut train_j = vec![0.0; grid.len()];
    for seed in 0..20 {
        for (k, &t) in grid.iter().enumerate() {
            let mut ctl = TiltEvener::holding(PressureRegulator::tuned(g), t, &c.task);
            train_j[k] += rollout(&mut env, &mut ctl, seed).j / 20.0;
        }
    }
    let mut d = DrawnInclines {
        incline_range_rad: [-max_incline, max_incline],
        harm_cell_m: harm_cell_mm * 1e-3,
        training_patients: 20,
        tilt_sweep: grid
            .iter()
            .zip(&train_j)
            .map(|(&t, &j)| TiltPoint {
                tilt_rad: t,
                train_j_mean_s: j,
            })
            .collect(),
        held_out_seeds: (1000..1020).collect(),
        evener_gain_rad_s: gain_rad_s,
        rows: Vec::new(),
    };
    let best = d
        .best_tilt()
        .ok_or_else(|| anyhow::anyhow!("a grid of tilts"))?
        .tilt_rad;
    println!(
        "\npatients with drawn inclines (clinical-robust, incline uniform in [-4, 4] deg, harm on the worst {harm_cell_mm} mm cell)"
    );
    let rules = [
        DrawnRule::Square,
        DrawnRule::BestConstantTilt,
        DrawnRule::Evener,
        DrawnRule::Oracle,
    ];
    let mut js = vec![Vec::new(); rules.len()];
    let mut peaks = vec![Vec::new(); rules.len()];
    for &seed in &d.held_out_seeds {
        let incline = c.task.incline_for_seed(seed);
        for (k, js_k) in js.iter_mut().enumerate() {
            let mut ctl: Box<dyn Controller> = match k {
                0 => Box::new(PressureRegulator::tuned(g)),
                1 => Box::new(TiltEvener::holding(
                    PressureRegulator::tuned(g),
                    best,
                    &c.task,
                )),
                2 => Box::new(TiltEvener::new(
                    PressureRegulator::tuned(g),
                    gain_rad_s,
                    &c.task,
                )),
                _ => Box::new(TiltEvener::holding(
                    PressureRegulator::tuned(g),
                    -incline,
                    &c.task,
                )),
            };
            let r = rollout(&mut env, ctl.as_mut(), seed);
            peaks[k].push(figures(&r).0);
            js_k.push(r.j);
        }
    }
    d.rows = rules
        .iter()
        .zip(js)
        .zip(peaks)
        .map(|((&rule, j_s), peak_cell_max_pa)| DrawnRow {
            rule,
            j_s,
            peak_cell_max_pa,
        })
        .collect();
    print!("{}", tilt::drawn_table(&d));
    Ok(d)
}
