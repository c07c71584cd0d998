//! The blade's tilt as a control (`[task] tilt_max_rad`): on a fold whose
//! surface is inclined against the blade held square (`surface_incline_rad`,
//! hidden from the controller), the square blade loads its tip; the
//! `TiltEvener` reads the imbalance of the blade's two end rows and turns
//! the blade until they press alike. Measured beside the square blade and
//! an oracle that holds the incline, on the clinical task (the tuned
//! pressure PI regulator for the displacement, the worst region's harm on
//! 2 mm cells scored) and through the rapier arm (Eq. 1 on `variational`).
//! The evener's one gain is chosen by a printed sweep.
//!
//! `cargo run --release -p experiments -- tilt_control [--incline-deg D]
//! [--harm-cell-mm C] [--no-arm]` (default 3 deg, 2 mm).

use neuroretract::config::Config;
use neuroretract::control::{
    rollout, ClinicalGeometry, Controller, Eq1, PressureRegulator, Rollout, TiltEvener,
};
use neuroretract::env::KinematicEnv;
use neuroretract::task::{Preset, TiltSpec};
use neuroretract::tissue::pa_to_mmhg;

/// The largest tilt the control may command, rad (5 deg).
const TILT_MAX_RAD: f64 = 0.087_266_462_599_716_48;

fn arg(name: &str) -> Option<String> {
    let args: Vec<String> = crate::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1).cloned())
}

/// Peak cell over the episode (mmHg), its mean over the steps in contact
/// (mmHg), the last step's tilt (deg) and end-row imbalance.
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
    (
        pa_to_mmhg(peak),
        pa_to_mmhg(mean),
        last.to_degrees(),
        imbalance,
    )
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

    // The clinical task, its harm on the worst 2 mm cell, with the tilt.
    let mut config = Config::preset(Preset::Clinical);
    if let Some(c) = &mut config.task.clinical {
        c.harm_cell_m = Some(harm_cell_mm * 1e-3);
    }
    config.task.tilt = Some(TiltSpec {
        surface_incline_rad: Some(incline),
        ..TiltSpec::new(TILT_MAX_RAD)
    });
    config.validate()?;
    let t0 = std::time::Instant::now();
    let mut env = KinematicEnv::new(config.task.clone(), config.tissue.build()?);
    println!(
"clinical, fold inclined {incline_deg} deg, harm on the worst {harm_cell_mm} mm cell (tilt table solved in {:.1} s)",
        t0.elapsed().as_secs_f64()
    );
    let g = ClinicalGeometry::of(&config.task, config.tissue.area_m2)
        .ok_or_else(|| anyhow::anyhow!("the clinical task has a geometry"))?;
    println!(
        "| controller | J (s) | peak cell max (mmHg) | peak cell mean in contact (mmHg) | tilt at the end (deg) | imbalance at the end |"
    );
    println!("|---|---:|---:|---:|---:|---:|");
    let row = |name: String, c: &mut dyn Controller, env: &mut KinematicEnv| {
        let r = rollout(env, c, 0);
        let (peak, mean, tilt, imb) = figures(&r);
        println!(
            "| {name} | {:.1} | {peak:.1} | {mean:.1} | {tilt:.3} | {imb:+.4} |",
            r.j
        );
        (mean, peak)
    };
    row(
        "pressure PI, blade square".into(),
        &mut PressureRegulator::tuned(g),
        &mut env,
    );
    row(
        format!(
            "pressure PI, blade held at minus the incline ({} deg; the oracle)",
            -incline_deg
        ),
        &mut TiltEvener::holding(PressureRegulator::tuned(g), -incline, &config.task),
        &mut env,
    );
    // The gain by the peak cell's mean over the retraction (the worst
    // region's harm follows it; J moves little once that region infarcts),
    // then its maximum.
    let mut best = ((f64::INFINITY, f64::INFINITY), 0.0);
    for gain in [0.001, 0.003, 0.01, 0.03, 0.1, 0.3, 1.0] {
        let (mean, peak) = row(
            format!("pressure PI + tilt evener, gain {gain} rad/s"),
            &mut TiltEvener::new(PressureRegulator::tuned(g), gain, &config.task),
            &mut env,
        );
        // Equal to 0.1 mmHg is a tie, settled by the maximum.
        let key = ((mean * 10.0).round(), peak);
        if key < best.0 {
            best = (key, gain);
        }
    }
    println!(
        "best gain by the peak cell's mean (then its maximum): {} rad/s",
        best.1
    );

    drawn_inclines(harm_cell_mm)?;

    if no_arm {
        return Ok(());
    }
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
    println!("| controller | J | J / J (square) | success | blade face centre at the end (mm) | fold at the end (mm) | peak cell max (mmHg) | tilt at the end (deg) | measured minus held (deg) | imbalance at the end |");
    println!("|---|---:|---:|---|---:|---:|---:|---:|---:|---:|");
    let mut square_j = None;
    let ctls: Vec<(String, Box<dyn Controller>)> = vec![
        (
            "Eq. 1, blade square".into(),
            Box::new(Eq1::for_task(&arm_cfg.task)),
        ),
        (
            format!("Eq. 1 + tilt evener, gain {} rad/s", best.1),
            Box::new(TiltEvener::new(
                Eq1::for_task(&arm_cfg.task),
                best.1,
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
    for (name, mut c) in ctls {
        let r = rollout(&mut arm, c.as_mut(), 0);
        let (peak, _, tilt, imb) = figures(&r);
        let held = arm.world().held_tilt_rad().0.to_degrees();
        let sn = *arm.world().sensing();
        let sq = *square_j.get_or_insert(r.j);
        println!(
            "| {name} | {:.4e} | {:.4} | {} | {:.3} | {:.3} | {peak:.2} | {tilt:.3} | {:.4} | {imb:+.4} |",
            r.j,
            r.j / sq,
            match r.termination {
                None if r.success => "yes".to_string(),
                None => "no".to_string(),
                Some(t) => format!("no ({t:?})"),
            },
            sn.x_true_m * 1e3,
            sn.fold_x_m * 1e3,
            tilt - held
        );
    }
    Ok(())
}

/// Patients whose fold inclines differently: `clinical-robust` tissues and
/// an incline drawn per patient in [-4, 4] deg. The best constant tilt is
/// chosen on training patients (seeds 0-19) from a 1-deg grid and scored,
/// with the square blade, the evener and the oracle (minus each patient's
/// incline), on 20 held-out patients (seeds 1000-1019).
fn drawn_inclines(harm_cell_mm: f64) -> anyhow::Result<()> {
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
    let (best_k, _) = train_j
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))
        .expect("a grid");
    let best = grid[best_k];
    println!(
        "\npatients with drawn inclines (clinical-robust, incline uniform in [-4, 4] deg, harm on the worst {harm_cell_mm} mm cell)"
    );
    println!(
        "constant tilts on training patients 0-19, mean J (s): {}",
        grid.iter()
            .zip(&train_j)
            .map(|(t, j)| format!("{:.0} deg {j:.1}", t.to_degrees()))
            .collect::<Vec<_>>()
            .join(", ")
    );
    println!("| controller (held-out patients 1000-1019) | J mean (s) | J p50 (s) | peak cell mean of the episode maxima (mmHg) |");
    println!("|---|---:|---:|---:|");
    let names = [
        "blade square".to_string(),
        format!("best constant tilt ({:.0} deg)", best.to_degrees()),
        "tilt evener, 0.1 rad/s".to_string(),
        "oracle (minus each patient's incline)".to_string(),
    ];
    let mut js = vec![Vec::new(); names.len()];
    let mut peaks = vec![0.0; names.len()];
    for seed in 1000..1020u64 {
        let incline = c.task.incline_for_seed(seed);
        for (k, js_k) in js.iter_mut().enumerate() {
            let mut ctl: Box<dyn Controller> = match k {
                0 => Box::new(PressureRegulator::tuned(g)),
                1 => Box::new(TiltEvener::holding(
                    PressureRegulator::tuned(g),
                    best,
                    &c.task,
                )),
                2 => Box::new(TiltEvener::new(PressureRegulator::tuned(g), 0.1, &c.task)),
                _ => Box::new(TiltEvener::holding(
                    PressureRegulator::tuned(g),
                    -incline,
                    &c.task,
                )),
            };
            let r = rollout(&mut env, ctl.as_mut(), seed);
            peaks[k] += figures(&r).0 / 20.0;
            js_k.push(r.j);
        }
    }
    for ((name, j), peak) in names.iter().zip(&mut js).zip(&peaks) {
        j.sort_by(f64::total_cmp);
        let mean = j.iter().sum::<f64>() / j.len() as f64;
        println!(
            "| {name} | {mean:.1} | {:.1} | {peak:.1} |",
            0.5 * (j[9] + j[10])
        );
    }
    Ok(())
}
