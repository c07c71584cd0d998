//! The clinical baselines tuned by a sweep of their own parameters on the
//! nominal `clinical` tissue (kinematic model), against the reference
//! optimum and the learner; then, on `clinical-robust`, the agent
//! fine-tuned from the nominal one beside Eq. 1 and the PI regulator on
//! 1000 drawn patients. Writes the typed report
//! `bench/results/clinical.json`
//! ([`neuroretract::bench::results::clinical`]), whose page it also prints.
//! About eight minutes on 2 cores, the six nominal seeds' and the robust
//! agent's training included.
//!
//! `cargo run --release -p experiments -- clinical_baselines [--out FILE]
//! [--runs DIR] [--seeds N] [--figures DIR] [--force]`
//!
//! The agents are trained here, by the command line's own path:
//! `neuroretract train --preset clinical --seed 0 --out RUNS/clinical-seed0`,
//! then `neuroretract train --preset clinical-robust --resume
//! RUNS/clinical-seed0 --out RUNS/clinical-robust` (`--runs`, default
//! `runs/clinical_baselines`; `--force` also lets `train` write over them).
//! The nominal agent is also trained with seeds 1 to N-1 by the same
//! command (`--seeds N`, default 6; `RUNS/clinical-seedK`), each scored on
//! the nominal tissue: about a minute each.
//!
//! With `--figures DIR` it also writes `DIR/controllers.png` (the optimum,
//! the agent and the tuned baselines) and `DIR/recording.rrd` (their
//! episodes on `sim_time`, with the `clinical` tab: pressure and limit,
//! perfusion, ischaemic load and dose, the working window and the
//! releases); the folder must be new or empty unless `--force`.
//!
//! The tuned constants in `src/control/clinical.rs`
//! (`PressureRegulator::TUNED`, `Schedule::PRACTICE_TUNED`) are this sweep's
//! best; the page says whether they still are.

use std::path::{Path, PathBuf};

use clap::Parser;
use neuroretract::bench::results::clinical::{
    AgentRun, AgentSeed, ClinicalReport, NominalRow, PiPoint, PracticePoint, RobustRow,
};
use neuroretract::config::Config;
use neuroretract::control::{
    rollout, ClinicalGeometry, Controller, Eq1, PressureRegulator, Rollout, Schedule,
};
use neuroretract::env::KinematicEnv;
use neuroretract::record::{RecordOptions, Recorder, Scene, Sink};
use neuroretract::run::eval::{clinical_reference, eval, ControllerKind, Request};
use neuroretract::task::Preset;
use neuroretract::tissue::PA_PER_MMHG;

use crate::flag;

/// The drawn patients of the robust comparison.
const ROBUST_EPISODES: u64 = 1000;

/// `neuroretract ARGV...` (a `train` command), and its run's
/// `summary.json`.
fn train(argv: &[&str], dir: &Path) -> anyhow::Result<AgentRun> {
    let cli = neuroretract::cli::Cli::try_parse_from(argv)?;
    neuroretract::cli::run(cli)?;
    let path = dir.join("summary.json");
    let text =
        std::fs::read_to_string(&path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let v: serde_json::Value = serde_json::from_str(&text)?;
    let num = |k: &str| {
        v[k].as_f64()
            .ok_or_else(|| anyhow::anyhow!("{}: no number `{k}`", path.display()))
    };
    let shown: Vec<&str> = argv.iter().copied().filter(|a| *a != "--force").collect();
    Ok(AgentRun {
        command: shown.join(" "),
        episodes: num("episodes")? as usize,
        stopped_by: match &v["stopped_by"] {
            serde_json::Value::String(s) => s.clone(),
            other => other.to_string(),
        },
        wall_s: num("wall_s")?,
    })
}

/// `eval --preset clinical-robust --episodes N --json` of `controller`.
fn robust_eval(
    controller: ControllerKind,
    agent: Option<&Path>,
    label: &str,
) -> anyhow::Result<RobustRow> {
    let request = Request {
        agent: agent.map(Path::to_path_buf),
        episodes: ROBUST_EPISODES,
        ..Request::new(controller)
    };
    let e = eval(Config::preset(Preset::ClinicalRobust), &request)?;
    let v = serde_json::to_value(&e.report)?;
    let num = |k: &str| {
        v[k].as_f64()
            .ok_or_else(|| anyhow::anyhow!("eval's report has no number `{k}`"))
    };
    let ratio = match (
        v["J_over_best_baseline_p05"].as_f64(),
        v["J_over_best_baseline_p50"].as_f64(),
        v["J_over_best_baseline_p95"].as_f64(),
    ) {
        (Some(a), Some(b), Some(c)) => Some([a, b, c]),
        _ => None,
    };
    let row = RobustRow {
        controller: label.into(),
        episodes: num("episodes")? as usize,
        success_rate: num("success_rate")?,
        relaxed_openable_episodes: num("relaxed_openable_episodes")? as usize,
        success_rate_relaxed_openable: num("success_rate_relaxed_openable")?,
        baseline_episodes: num("baseline_episodes")? as usize,
        j_over_best_baseline: ratio,
        beats_best_baseline_fraction: num("beats_best_baseline_fraction")?,
        injury_rate: num("injury_rate")?,
        lost_time_s_mean: num("lost_time_s_mean")?,
        limit_breaches: num("limit_breaches")? as u64,
        nan_actions: num("nan_actions")? as usize,
        shield_retreats: num("shield_retreats")? as usize,
    };
    eprintln!("{row:?}");
    Ok(row)
}

fn nominal_row(controller: &str, r: &Rollout) -> anyhow::Result<NominalRow> {
    let c = r
        .clinical
        .as_ref()
        .ok_or_else(|| anyhow::anyhow!("{controller}: the episode has no clinical books"))?;
    Ok(NominalRow {
        controller: controller.into(),
        j_s: r.j,
        lost_time_s: c.lost_time_s,
        releases: c.releases,
        infarct_probability: c.infarct_probability,
        success: r.success,
        limit_breaches: r.limit_breaches,
    })
}

pub fn main() -> anyhow::Result<()> {
    let (out, force, provenance) =
        crate::report_target(neuroretract::bench::results::clinical::JSON)?;
    let runs: PathBuf = flag("--runs")?.unwrap_or_else(|| PathBuf::from("runs/clinical_baselines"));
    let figures: Option<PathBuf> = flag("--figures")?;
    let seeds: u64 = flag("--seeds")?.unwrap_or(6);
    if seeds == 0 {
        anyhow::bail!("--seeds 0: at least seed 0 is trained");
    }
    if let Some(dir) = &figures {
        neuroretract::run::dir::prepare(dir, force)?;
    }
    let config = Config::preset(Preset::Clinical);
    let tissue = config.tissue.build()?;
    let mut env = KinematicEnv::new(config.task.clone(), tissue);
    let g = ClinicalGeometry::of(&config.task, config.tissue.area_m2)
        .ok_or_else(|| anyhow::anyhow!("not a clinical task"))?;
    let horizon_s = config.task.horizon_steps as f64 * config.task.ts_s;
    let mut run = |c: &mut dyn Controller| {
        let r = rollout(&mut env, c, 0);
        (r.j, r.success)
    };
    let mut pi_sweep = Vec::new();
    for set in [10.0, 12.0, 14.0, 16.0, 18.0, 19.0, 20.0] {
        for kp in [2e-7, 5e-7, 1e-6, 2e-6, 5e-6] {
            for ki in [0.0, 1e-9, 1e-8, 1e-7] {
                let (j, ok) = run(&mut PressureRegulator::new(g, set * PA_PER_MMHG, kp, ki));
                pi_sweep.push(PiPoint {
                    set_point_mmhg: set,
                    kp_m_s_per_pa: kp,
                    ki_m_s_per_pa_s: ki,
                    j_s: j,
                    success: ok,
                });
            }
        }
    }
    let mut practice_sweep = Vec::new();
    for speed_mm_s in [0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0] {
        for release_s in [30.0, 60.0, 120.0] {
            for depth_mm in [1.0, 2.0, 3.0, 5.0] {
                let (speed_m_s, depth_m) = (speed_mm_s * 1e-3, depth_mm * 1e-3);
                let mut c = Schedule::practice(g, speed_m_s, 300.0, release_s, depth_m, horizon_s);
                let (j, ok) = run(&mut c);
                practice_sweep.push(PracticePoint {
                    open_speed_m_s: speed_m_s,
                    period_s: 300.0,
                    release_s,
                    depth_m,
                    j_s: j,
                    success: ok,
                });
            }
        }
    }
    let best_pi = pi_sweep
        .iter()
        .filter(|p| p.success)
        .min_by(|a, b| a.j_s.total_cmp(&b.j_s))
        .ok_or_else(|| anyhow::anyhow!("no PI setting succeeds"))?
        .clone();
    let best_pr = practice_sweep
        .iter()
        .filter(|p| p.success)
        .min_by(|a, b| a.j_s.total_cmp(&b.j_s))
        .ok_or_else(|| anyhow::anyhow!("no practice setting succeeds"))?
        .clone();
    let started = std::time::Instant::now();
    let o = clinical_reference(&config)?;
    let optimum_wall_s = started.elapsed().as_secs_f64();
    let j_opt_restarts_s: Vec<Vec<f64>> = o.restarts_by_releases().map(<[f64]>::to_vec).collect();
    eprintln!(
        "J_opt {:.3} s (0-3 releases: {:?}; restarts {:?}; {optimum_wall_s:.1} s)",
        o.j_opt, o.j_by_releases, j_opt_restarts_s
    );

    // The agents.
    let nominal_dir = runs.join("clinical-seed0");
    let robust_dir = runs.join("clinical-robust");
    let (nominal_s, robust_s) = (
        nominal_dir.display().to_string(),
        robust_dir.display().to_string(),
    );
    let mut argv = vec![
        "neuroretract",
        "train",
        "--preset",
        "clinical",
        "--seed",
        "0",
        "--out",
        &nominal_s,
    ];
    if force {
        argv.push("--force");
    }
    let agent = train(&argv, &nominal_dir)?;
    let mut argv = vec![
        "neuroretract",
        "train",
        "--preset",
        "clinical-robust",
        "--resume",
        &nominal_s,
        "--out",
        &robust_s,
    ];
    if force {
        argv.push("--force");
    }
    let robust_agent = train(&argv, &robust_dir)?;

    // The nominal agent's other training seeds, by the same command.
    let mut agent_seeds = Vec::new();
    for seed in 0..seeds {
        let dir = runs.join(format!("clinical-seed{seed}"));
        let run = if seed == 0 {
            agent.clone()
        } else {
            let (dir_s, seed_s) = (dir.display().to_string(), seed.to_string());
            let mut argv = vec![
                "neuroretract",
                "train",
                "--preset",
                "clinical",
                "--seed",
                &seed_s,
                "--out",
                &dir_s,
            ];
            if force {
                argv.push("--force");
            }
            train(&argv, &dir)?
        };
        let actor = neuroretract::agent::checkpoint::load_actor(&dir.join("agent.safetensors"))?;
        let mut policy = neuroretract::agent::Policy::new(actor, &config.task);
        let r = rollout(&mut env, &mut policy, 0);
        eprintln!("seed {seed}: J {:.3} s ({:.4} J_opt)", r.j, r.j / o.j_opt);
        agent_seeds.push(AgentSeed {
            seed,
            run,
            j_s: r.j,
            success: r.success,
        });
    }

    // Each episode's name in the figure, in the table, and the episode.
    let mut entries: Vec<(&str, String, Rollout)> = Vec::new();
    entries.push((
        "optimum",
        "reference optimum".into(),
        rollout(&mut env, &mut o.best.controller(g), 0),
    ));
    let actor =
        neuroretract::agent::checkpoint::load_actor(&nominal_dir.join("agent.safetensors"))?;
    let mut policy = neuroretract::agent::Policy::new(actor, &config.task);
    entries.push((
        "agent",
        "agent (`train --preset clinical --seed 0`)".into(),
        rollout(&mut env, &mut policy, 0),
    ));
    entries.push((
        "pressure PI",
        format!(
            "pressure PI (tuned: {} mmHg, kp {:e} (m/s)/Pa, ki {:e})",
            best_pi.set_point_mmhg, best_pi.kp_m_s_per_pa, best_pi.ki_m_s_per_pa_s
        ),
        rollout(
            &mut env,
            &mut PressureRegulator::new(
                g,
                best_pi.set_point_mmhg * PA_PER_MMHG,
                best_pi.kp_m_s_per_pa,
                best_pi.ki_m_s_per_pa_s,
            ),
            0,
        ),
    ));
    entries.push((
        "Eq. 1",
        "Eq. 1 (through the shield)".into(),
        rollout(&mut env, &mut Eq1::for_task(&config.task), 0),
    ));
    entries.push((
        "practice",
        format!(
            "practice (tuned: {} mm/s, release every {} s for {} s by {} mm)",
            best_pr.open_speed_m_s * 1e3,
            best_pr.period_s,
            best_pr.release_s,
            best_pr.depth_m * 1e3
        ),
        rollout(
            &mut env,
            &mut Schedule::practice(
                g,
                best_pr.open_speed_m_s,
                best_pr.period_s,
                best_pr.release_s,
                best_pr.depth_m,
                horizon_s,
            ),
            0,
        ),
    ));
    let nominal = entries
        .iter()
        .map(|(_, name, r)| nominal_row(name, r))
        .collect::<anyhow::Result<Vec<_>>>()?;

    let agent_file = robust_dir.join("agent.safetensors");
    let robust = vec![
        robust_eval(ControllerKind::Agent, Some(&agent_file), "agent")?,
        robust_eval(ControllerKind::Eq1, None, "Eq. 1")?,
        robust_eval(ControllerKind::Pressure, None, "pressure PI (tuned)")?,
    ];

    let (set, kp, ki) = PressureRegulator::TUNED;
    let (sp, period, rel, dep) = Schedule::PRACTICE_TUNED;
    let report = ClinicalReport {
        provenance,
        j_opt_s: o.j_opt,
        j_opt_by_releases_s: o.j_by_releases.clone(),
        j_opt_restarts_s,
        optimum_evaluations: o.evaluations,
        optimum_wall_s,
        pi_sweep,
        practice_sweep,
        pi_shipped: [set, kp, ki],
        practice_shipped: [sp, period, rel, dep],
        nominal,
        agent,
        robust_agent,
        agent_seeds,
        robust,
    };
    neuroretract::bench::results::write(&out, &report, force, "--out")?;
    println!(
        "{}",
        neuroretract::bench::results::clinical::render(&report)
    );
    eprintln!("wrote {}", out.display());

    let Some(dir) = figures else {
        return Ok(());
    };
    std::fs::create_dir_all(&dir)?;
    let refs: Vec<(&str, &Rollout)> = entries.iter().map(|(l, _, r)| (*l, r)).collect();
    let spec = config
        .task
        .clinical
        .ok_or_else(|| anyhow::anyhow!("not a clinical task"))?;
    let png = dir.join("controllers.png");
    neuroretract::record::plot::clinical_figure(&png, &refs, &spec, config.task.pressure_limit_pa)?;
    let mut recorder = Recorder::open(
        Sink::File(dir.join("recording.rrd")),
        Scene::kinematic(),
        RecordOptions::for_task(&config.task),
    )?;
    for (k, (_, _, r)) in (0_u64..).zip(&entries) {
        recorder.record_episode(k, r, None)?;
    }
    let rrd = recorder.finish()?;
    eprintln!("wrote {} and {rrd:?}", png.display());
    Ok(())
}
