//! The learner with the blade's tilt as its second action. On the clinical
//! task with the tilt control, the fold's surface inclined per patient
//! (uniform in [-4, 4] deg, hidden; the observation carries the blade's
//! tilt and the imbalance of its two end rows), and the harm scored on the
//! worst 4 mm cell, DDPG sets the blade's position (the clinical action
//! map) and its tilt (`Task::tilt_of_action`: the middle is square). It is
//! scored on held-out patients beside:
//! - the policy as initialised;
//! - the best constant action of the same map (position and tilt), chosen
//!   on training patients from a grid;
//! - the tuned pressure PI regulator with the blade square, with the best
//!   constant tilt (chosen the same way), with the tilt evener (0.1 rad/s,
//!   the gain `experiments/src/tilt_control.rs` sweeps), and with each patient's
//!   own incline (the oracle).
//!
//! - the best constant action of each held-out patient, told its incline
//!   (a per-patient grid over holds and tilts about minus the incline);
//! - the reference optimum's family without releases (`Schedule`: ride a
//!   pressure while opening at a capped speed, hold under the exposure),
//!   its three numbers tuned on the training patients from a grid, with
//!   the evener and with each patient's incline; and the same grid's best
//!   for each held-out patient, told its incline;
//! - the reference optimum (`clinical_optimum`: that family with 0-3
//!   releases) searched on the fold without its incline, which is where
//!   each patient's oracle tilt puts the blade (the map reads the tilt
//!   relative to the surface; the tissue is the nominal one for every
//!   patient), with the evener and with each patient's incline.
//!
//! `cargo run --release -p experiments -- tilt_learner [--seeds N]
//! [--patients N] [--episodes N] [--history STEPS STRIDE] [--agents DIR
//! [--reuse]] [--out FILE] [--force]` (`--history`: the agent's memory
//! window; default 3 training seeds, 50 held-out patients, 300 episodes at
//! most, the clinical preset's budget). With `--agents` the kept agents are
//! saved there (`agent_seed<N>.safetensors`); `--reuse` scores the saved
//! ones instead of training again. The report
//! (`bench::results::tilt::TiltLearnerReport`) goes to `--out` (default
//! `bench/results/tilt_learner.json`, with `--history`
//! `bench/results/tilt_learner_history.json`; an existing file is refused
//! without `--force`); the table is printed as the page shows it.

use neuroretract::agent::{checkpoint, Ddpg, History, Policy};
use neuroretract::bench::results::tilt::{
    self, ConstantPoint, HoldPoint, LearnerController as C, LearnerRow, Optimum, PatientOutcome,
    SchedulePoint, TiltLearnerReport, TiltPoint,
};
use neuroretract::config::Config;
use neuroretract::control::{
    clinical_optimum, rollout, ClinicalGeometry, Controller, PressureRegulator, Rollout, Schedule,
    TiltEvener,
};
use neuroretract::env::{Env, KinematicEnv, Obs};
use neuroretract::task::{Preset, Task, TiltSpec};
use neuroretract::tissue::PA_PER_MMHG;
use neuroretract::train::{train, Quiet, TrainConfig, TrainState};

/// The largest tilt the control may command, rad (5 deg).
const TILT_MAX_RAD: f64 = 0.087_266_462_599_716_48;

/// The tilt evener's gain in every row that uses it, rad/s (the gain
/// `tilt_control` chooses by its sweep).
const EVENER_GAIN_RAD_S: f64 = 0.1;

/// First held-out patient (incline draw) seed.
const HELD_OUT: u64 = 1000;

fn arg(name: &str, default: u64) -> anyhow::Result<u64> {
    let args: Vec<String> = crate::args().collect();
    match args.iter().position(|a| a == name) {
        None => Ok(default),
        Some(i) => args
            .get(i + 1)
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| anyhow::anyhow!("{name}: needs a whole number")),
    }
}

/// A constant position action of the learner's map, the blade square.
#[derive(Clone)]
struct Hold {
    task: Task,
    a: f64,
}

impl Controller for Hold {
    fn act(&mut self, obs: &Obs) -> f64 {
        self.task.speed_of_action(self.a, obs.x_m, obs.x_d_m)
    }
}

/// A constant normalised action pair of the learner's map.
struct Constant {
    task: Task,
    a: [f64; 2],
}

impl Controller for Constant {
    fn act(&mut self, obs: &Obs) -> f64 {
        self.task.speed_of_action(self.a[0], obs.x_m, obs.x_d_m)
    }
    fn tilt_rad(&mut self, _obs: &Obs) -> Option<f64> {
        Some(self.task.tilt_of_action(self.a[1]))
    }
}

/// The learner's normalised tilt action of a tilt `t_rad` (clamped to the range).
fn tilt_action(t_rad: f64) -> f64 {
    (0.5 + 0.5 * t_rad / TILT_MAX_RAD).clamp(0.0, 1.0)
}

/// Patient `seed`'s episode under `inner` with the blade held at minus the
/// patient's incline (an oracle's tilt: it is told the incline).
fn told<C: Controller>(env: &mut KinematicEnv, task: &Task, inner: C, seed: u64) -> Rollout {
    let incline = task.incline_for_seed(seed);
    rollout(env, &mut TiltEvener::holding(inner, -incline, task), seed)
}

/// Mean `J` over the training patients 0-19 of the controller `make` builds
/// for each (fresh per patient).
fn train_mean<C: Controller>(env: &mut KinematicEnv, mut make: impl FnMut(u64) -> C) -> f64 {
    (0..20u64)
        .map(|s| rollout(env, &mut make(s), s).j)
        .sum::<f64>()
        / 20.0
}

/// A row in the making: the controller, its held-out rollouts, and (DDPG)
/// its training episodes and wall time, s.
type Row = (C, Vec<Rollout>, Option<usize>, Option<f64>);

/// Rollout `r` of held-out patient `seed` as the report keeps it.
fn outcome(task: &Task, r: &Rollout, seed: u64) -> PatientOutcome {
    PatientOutcome {
        j_s: r.j,
        success: r.success,
        lost_time_s: r.clinical.as_ref().map_or(f64::NAN, |c| c.lost_time_s),
        infarct_probability: r
            .clinical
            .as_ref()
            .map_or(f64::NAN, |c| c.infarct_probability),
        x_end_m: r.x_end_m,
        tilt_end_rad: r.steps.last().map_or(0.0, |st| st.tilt_rad),
        incline_rad: task.incline_for_seed(seed),
    }
}

pub fn main() -> anyhow::Result<()> {
    let seeds = arg("--seeds", 3)?;
    let patients = arg("--patients", 50)?;
    let max_episodes = arg("--episodes", 300)? as usize;
    let with_history = crate::args().any(|a| a == "--history");
    let json = if with_history {
        tilt::LEARNER_HISTORY_JSON
    } else {
        tilt::LEARNER_JSON
    };
    let (out_path, force, provenance) = crate::report_target(json)?;
    let t_run = std::time::Instant::now();

    let mut config = Config::preset(Preset::Clinical);
    if let Some(c) = &mut config.task.clinical {
        c.harm_cell_m = Some(4e-3);
    }
    let max_incline = 4f64.to_radians();
    config.task.tilt = Some(TiltSpec {
        surface_incline_range_rad: Some([-max_incline, max_incline]),
        ..TiltSpec::new(TILT_MAX_RAD)
    });
    config.validate()?;
    let task = config.task.clone();
    let mut env = KinematicEnv::new(task.clone(), config.tissue.build()?);
    let g = ClinicalGeometry::of(&task, config.tissue.area_m2)
        .ok_or_else(|| anyhow::anyhow!("the clinical task has a geometry"))?;
    println!(
        "clinical, nominal tissue, fold incline uniform in [-4, 4] deg per patient, harm on the worst 4 mm cell, tilt up to 5 deg; {patients} held-out patients (seeds {HELD_OUT}..)"
    );
    let held_out: Vec<u64> = (HELD_OUT..HELD_OUT + patients).collect();
    let score = |env: &mut KinematicEnv, c: &mut dyn Controller| -> Vec<Rollout> {
        held_out.iter().map(|&s| rollout(env, c, s)).collect()
    };
    let mut rows: Vec<Row> = Vec::new();

    // Constants chosen on training patients 0-19.
    let tilts: Vec<f64> = (-5..=5).map(|d| f64::from(d).to_radians()).collect();
    let mut tilt_sweep = Vec::new();
    for &t in &tilts {
        let j = train_mean(&mut env, |_| {
            TiltEvener::holding(PressureRegulator::tuned(g), t, &task)
        });
        tilt_sweep.push(TiltPoint {
            tilt_rad: t,
            train_j_mean_s: j,
        });
    }
    // The learner's map: position actions over the working window's upper
    // half (where a hold sits) and below, tilt actions every 1 deg.
    let positions: Vec<f64> = (0..=10).map(|k| 0.5 + 0.05 * f64::from(k)).collect();
    let mut constant_sweep = Vec::new();
    for &p in &positions {
        for &t in &tilts {
            let a = [p, tilt_action(t)];
            let j = train_mean(&mut env, |_| Constant {
                task: task.clone(),
                a,
            });
            constant_sweep.push(ConstantPoint {
                position: p,
                tilt_rad: t,
                train_j_mean_s: j,
            });
        }
    }
    // The best hold with each patient's own incline (an oracle's tilt).
    let mut hold_sweep = Vec::new();
    for &p in &positions {
        let j = train_mean(&mut env, |s| {
            let incline = task.incline_for_seed(s);
            TiltEvener::holding(
                Hold {
                    task: task.clone(),
                    a: p,
                },
                -incline,
                &task,
            )
        });
        hold_sweep.push(HoldPoint {
            position: p,
            train_j_mean_s: j,
        });
    }
    // The choices, as the report derives them from the sweeps.
    let pick = |points: &[f64]| -> usize {
        let mut k = 0;
        for (i, &j) in points.iter().enumerate() {
            if j < points[k] {
                k = i;
            }
        }
        k
    };
    let best_tilt = tilts[pick(
        &tilt_sweep
            .iter()
            .map(|p| p.train_j_mean_s)
            .collect::<Vec<_>>(),
    )];
    let kc = pick(
        &constant_sweep
            .iter()
            .map(|p| p.train_j_mean_s)
            .collect::<Vec<_>>(),
    );
    let best_const = [
        constant_sweep[kc].position,
        tilt_action(constant_sweep[kc].tilt_rad),
    ];
    let best_hold = positions[pick(
        &hold_sweep
            .iter()
            .map(|p| p.train_j_mean_s)
            .collect::<Vec<_>>(),
    )];
    let hold = Hold {
        task: task.clone(),
        a: best_hold,
    };

    rows.push((
        C::PiSquare,
        score(&mut env, &mut PressureRegulator::tuned(g)),
        None,
        None,
    ));
    rows.push((
        C::PiConstantTilt,
        score(
            &mut env,
            &mut TiltEvener::holding(PressureRegulator::tuned(g), best_tilt, &task),
        ),
        None,
        None,
    ));
    rows.push((
        C::PiEvener,
        score(
            &mut env,
            &mut TiltEvener::new(PressureRegulator::tuned(g), EVENER_GAIN_RAD_S, &task),
        ),
        None,
        None,
    ));
    let oracle: Vec<Rollout> = held_out
        .iter()
        .map(|&s| told(&mut env, &task, PressureRegulator::tuned(g), s))
        .collect();
    rows.push((C::PiOracle, oracle, None, None));
    rows.push((
        C::BestConstant,
        score(
            &mut env,
            &mut Constant {
                task: task.clone(),
                a: best_const,
            },
        ),
        None,
        None,
    ));

    rows.push((
        C::HoldSquare,
        score(&mut env, &mut hold.clone()),
        None,
        None,
    ));
    rows.push((
        C::HoldEvener,
        score(
            &mut env,
            &mut TiltEvener::new(hold.clone(), EVENER_GAIN_RAD_S, &task),
        ),
        None,
        None,
    ));
    let oracle_hold: Vec<Rollout> = held_out
        .iter()
        .map(|&s| told(&mut env, &task, hold.clone(), s))
        .collect();
    rows.push((C::HoldOracle, oracle_hold, None, None));

    // Each held-out patient's own best constant action, told its incline.
    let oracle_grid: Vec<Rollout> = held_out
        .iter()
        .map(|&s| {
            let incline = task.incline_for_seed(s);
            let mut best: Option<Rollout> = None;
            for k in 0..=10 {
                let p = 0.5 + 0.02 * f64::from(k);
                for d in -4..=4 {
                    let t = -incline + f64::from(d) * 0.5f64.to_radians();
                    let mut c = Constant {
                        task: task.clone(),
                        a: [p, tilt_action(t)],
                    };
                    let r = rollout(&mut env, &mut c, s);
                    if best.as_ref().is_none_or(|b| r.j < b.j) {
                        best = Some(r);
                    }
                }
            }
            best.expect("a grid")
        })
        .collect();
    rows.push((C::PatientBestConstant, oracle_grid, None, None));

    // The optimum's family without releases, tuned on training patients
    // with each one's own incline, then with the evener and the oracle.
    let schedule = |(p_mmhg, v_mm_s, off_mm): (f64, f64, f64)| {
        Schedule::new(
            g,
            p_mmhg * PA_PER_MMHG,
            v_mm_s * 1e-3,
            off_mm * 1e-3,
            0.0,
            Vec::new(),
        )
    };
    let mut grid = Vec::new();
    for p in [4.0, 6.0, 8.0, 10.0, 12.0, 14.0, 17.0, 20.0] {
        for v in [2.0, 1.0, 0.5, 0.25] {
            for off in [0.5, 0.25, 0.0] {
                grid.push((p, v, off));
            }
        }
    }
    let mut schedule_sweep = Vec::new();
    for &k in &grid {
        let j = train_mean(&mut env, |s| {
            TiltEvener::holding(schedule(k), -task.incline_for_seed(s), &task)
        });
        schedule_sweep.push(SchedulePoint {
            pressure_mmhg: k.0,
            speed_mm_s: k.1,
            offset_mm: k.2,
            train_j_mean_s: j,
        });
    }
    let best_schedule = grid[pick(
        &schedule_sweep
            .iter()
            .map(|p| p.train_j_mean_s)
            .collect::<Vec<_>>(),
    )];
    rows.push((
        C::ScheduleEvener,
        score(
            &mut env,
            &mut TiltEvener::new(schedule(best_schedule), EVENER_GAIN_RAD_S, &task),
        ),
        None,
        None,
    ));
    let runs = held_out
        .iter()
        .map(|&s| told(&mut env, &task, schedule(best_schedule), s))
        .collect();
    rows.push((C::ScheduleOracle, runs, None, None));
    let runs = held_out
        .iter()
        .map(|&s| {
            grid.iter()
                .map(|&k| told(&mut env, &task, schedule(k), s))
                .min_by(|a, b| a.j.total_cmp(&b.j))
                .expect("a grid")
        })
        .collect();
    rows.push((C::PatientBestSchedule, runs, None, None));

    // The reference optimum with releases, on the fold the oracle tilt
    // sees (no incline): one search serves every patient.
    let mut flat = task.clone();
    flat.tilt = None;
    let mut flat_env = KinematicEnv::new(flat, config.tissue.build()?);
    let opt = clinical_optimum(&mut flat_env, config.tissue.area_m2, 3, 4, 0)
        .ok_or_else(|| anyhow::anyhow!("the clinical task has an optimum"))?;
    rows.push((
        C::OptimumEvener,
        score(
            &mut env,
            &mut TiltEvener::new(opt.best.controller(g), EVENER_GAIN_RAD_S, &task),
        ),
        None,
        None,
    ));
    let runs = held_out
        .iter()
        .map(|&s| told(&mut env, &task, opt.best.controller(g), s))
        .collect();
    rows.push((C::OptimumOracle, runs, None, None));
    let yardsticks_wall_s = t_run.elapsed().as_secs_f64();

    let out_dir = crate::args()
        .position(|a| a == "--agents")
        .and_then(|i| crate::args().nth(i + 1))
        .map(std::path::PathBuf::from);
    let reuse = crate::args().any(|a| a == "--reuse");
    if let Some(d) = &out_dir {
        std::fs::create_dir_all(d)?;
    }
    let mut cfg = TrainConfig::preset(Preset::Clinical);
    cfg.max_episodes = max_episodes;
    // The kept agent is chosen on four patients' inclines, not one.
    cfg.eval_seeds = 4;
    let args: Vec<String> = crate::args().collect();
    if let Some(i) = args.iter().position(|a| a == "--history") {
        let n = |k: usize| -> anyhow::Result<usize> {
            args.get(i + k)
                .and_then(|s| s.parse().ok())
                .ok_or_else(|| anyhow::anyhow!("--history: needs STEPS and STRIDE"))
        };
        cfg.agent.history = neuroretract::agent::HistoryConfig {
            steps: n(1)?,
            stride: n(2)?,
        };
    }
    cfg.validate()?;
    for seed in 0..seeds {
        let mut init: Ddpg = TrainState::new(
            cfg.agent
                .history
                .input_dim_with(env.obs_dim(), task.action_dim()),
            task.action_dim(),
            &cfg,
            seed,
            None,
        )
        .agent;
        if seed == 0 {
            // As `train` starts it: every first-layer unit live at the reset.
            let o = env.reset(0);
            let mut h = History::with_actions(cfg.agent.history, env.obs_dim(), task.action_dim());
            h.reset(o.features());
            init.activate_at(h.input(o.features()));
            let mut p = Policy::of(&init, &task);
            rows.push((C::DdpgInitialised, score(&mut env, &mut p), None, None));
        }
        let saved = out_dir
            .as_ref()
            .map(|d| d.join(format!("agent_seed{seed}.safetensors")));
        let (kept, episodes, wall) = match &saved {
            Some(path) if reuse && path.exists() => {
                let actor = checkpoint::load_actor(path)?;
                let mut a = init.clone();
                a.actor = actor;
                (a, None, None)
            }
            _ => {
                let t0 = std::time::Instant::now();
                let out = train(&mut env, &cfg, seed, None, &mut Quiet);
                let wall = t0.elapsed().as_secs_f64();
                if let Some(path) = &saved {
                    checkpoint::save(out.kept(), path)?;
                }
                (out.kept().clone(), Some(out.summary.episodes), Some(wall))
            }
        };
        let mut p = Policy::of(&kept, &task);
        rows.push((C::Ddpg { seed }, score(&mut env, &mut p), episodes, wall));
    }

    let report = TiltLearnerReport {
        provenance,
        harm_cell_m: 4e-3,
        tilt_max_rad: TILT_MAX_RAD,
        incline_range_rad: [-max_incline, max_incline],
        ts_s: task.ts_s,
        training_patients: 20,
        held_out_seeds: held_out.clone(),
        evener_gain_rad_s: EVENER_GAIN_RAD_S,
        max_episodes,
        history_steps: cfg.agent.history.steps,
        history_stride: cfg.agent.history.stride,
        tilt_sweep,
        constant_sweep,
        hold_sweep,
        schedule_sweep,
        optimum: Optimum {
            j_s: opt.j_opt,
            j_by_releases_s: opt.j_by_releases.clone(),
            open_mmhg: opt.best.open_mmhg,
            open_speed_mm_s: opt.best.open_speed_mm_s,
            hold_offset_mm: opt.best.hold_offset_mm,
            depth_mm: opt.best.depth_mm,
            releases_s: opt.best.releases.iter().map(|&(a, b)| [a, b]).collect(),
        },
        rows: rows
            .iter()
            .map(|(c, runs, episodes, wall)| LearnerRow {
                controller: *c,
                outcomes: runs
                    .iter()
                    .zip(&held_out)
                    .map(|(r, &s)| outcome(&task, r, s))
                    .collect(),
                episodes: *episodes,
                training_wall_s: *wall,
            })
            .collect(),
        yardsticks_wall_s,
        wall_s: t_run.elapsed().as_secs_f64(),
    };
    print!("{}", tilt::render_learner(&report, json, "tilt_learner"));
    neuroretract::bench::results::write(&out_path, &report, force, "--out")?;
    println!("wrote {}", out_path.display());
    Ok(())
}
