//! The arm's pressure guarantee, searched for its violation at full size:
//! every named tissue set, elastic and viscoelastic, in tension and in
//! compression, on the seed's 15 mm task and on an 18 mm task with releases,
//! plus the `clinical` patient and `clinical-robust` patients, each against
//! creep-then-jump, release-and-return, 50 burst sequences (each 20 ms step
//! at `v_max` with probability 0.3, else a slow speed) and a cross-entropy
//! search for the largest substep pressure. Prints the worst per case and
//! overall, as a multiple of the 20 mmHg limit.
//!
//! `cargo run --release -p experiments -- guard_search` (two worker threads;
//! `-- --quick` for a tenth of the search; `-- --substeps N` for the arm's
//! physics substeps per control step, default `ArmParams::default()`'s).
//! Writes the typed report `--out FILE` (default
//! `bench/results/guard_search.json`; refused if it exists, unless
//! `--force`), which `neuroretract bench pages` renders with the 2 ms run's
//! (`-- --substeps 10 --out bench/results/guard_search_2ms.json`) as
//! `docs/results/guard_search.md`.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use neuroretract::arm::{ArmModel, ArmParams};
use neuroretract::config::Config;
use neuroretract::control::adversary::{named_tissue, search, SearchPlan, WorstEpisode};
use neuroretract::env::{ArmEnv, Env};
use neuroretract::task::{Preset, Target, Task};
use neuroretract::tissue::{Loading, ParameterSet, Prony, Randomization, Tissue};

/// One environment to attack.
struct Case {
    label: String,
    task: Task,
    tissue: Tissue,
    randomization: Randomization,
    plan: SearchPlan,
    seeds: Vec<u64>,
}

fn cases(quick: bool) -> Vec<Case> {
    let plan = if quick {
        SearchPlan {
            creep_speeds_m_s: &[0.5e-3, 5e-3],
            creep_steps: &[10, 50],
            release_and_return: &[(5, 2), (20, 5)],
            bursts: 5,
            cem: (6, 2, 6),
            seed: 7,
            episode_seed: None,
        }
    } else {
        SearchPlan::FULL
    };
    let mut out = Vec::new();
    for set in ParameterSet::ALL {
        for visco in [false, true] {
            for loading in [Loading::Tension, Loading::Compression] {
                for (x_d, releases) in [(0.015, false), (0.018, true)] {
                    out.push(Case {
                        label: format!(
                            "{set:?}{} {} x_d {} mm{}",
                            if visco { " QLV" } else { "" },
                            loading.name(),
                            x_d * 1e3,
                            if releases { ", releases" } else { "" }
                        ),
                        task: Task {
                            target: Target::Fixed { x_d_m: x_d },
                            releases_allowed: releases,
                            ..Task::preset(Preset::Variational)
                        },
                        tissue: named_tissue(set, visco.then(Prony::miller_chinzei), loading),
                        randomization: Randomization::default(),
                        plan,
                        seeds: vec![0],
                    });
                }
            }
        }
    }
    // The clinical patients: 1 s steps, 2 mm/s, opening over the first
    // minutes; the adversaries play the first 90 s.
    let clinical_plan = SearchPlan {
        creep_speeds_m_s: &[0.1e-3, 0.5e-3],
        creep_steps: &[5, 30],
        release_and_return: &[(10, 3), (30, 10)],
        bursts: if quick { 2 } else { 10 },
        cem: if quick { (6, 1, 4) } else { (6, 3, 6) },
        seed: 7,
        episode_seed: None,
    };
    let robust_patients = if quick { 2 } else { 8 };
    let patients = std::iter::once((Preset::Clinical, 0))
        .chain((0..robust_patients).map(|seed| (Preset::ClinicalRobust, seed)));
    for (preset, seed) in patients {
        let mut config = Config::preset(preset);
        config.task.horizon_steps = 90;
        out.push(Case {
            label: format!("{} patient {seed} (first 90 s)", preset.name()),
            tissue: config.tissue.build().expect("preset tissue"),
            task: config.task,
            randomization: config.randomization,
            plan: clinical_plan,
            seeds: vec![seed],
        });
    }
    out
}

pub fn main() -> anyhow::Result<()> {
    let args: Vec<String> = crate::args().collect();
    let (out, force, provenance) =
        crate::report_target(neuroretract::bench::results::shield::JSON)?;
    let quick = args.iter().any(|a| a == "--quick");
    let mut params = ArmParams::default();
    if let Some(i) = args.iter().position(|a| a == "--substeps") {
        let text = args.get(i + 1).map(String::as_str).unwrap_or("");
        match text.parse::<u32>() {
            Ok(n) if n > 0 => params.substeps = n,
            _ => anyhow::bail!("--substeps: expected a positive integer, got {text:?}"),
        }
    }
    println!(
        "arm: {} substeps x {} solver iterations per control step",
        params.substeps, params.solver_iterations
    );
    let cases = cases(quick);
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<(usize, String, WorstEpisode, f64)>> = Mutex::new(Vec::new());
    let started = Instant::now();
    std::thread::scope(|s| {
        for _ in 0..2 {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(case) = cases.get(i) else { break };
                let t0 = Instant::now();
                let mut worst: Option<WorstEpisode> = None;
                for &seed in &case.seeds {
                    let mut env = ArmEnv::new(
                        case.task.clone(),
                        case.tissue.clone(),
                        ArmModel::default_arm(),
                        params.clone(),
                    )
                    .expect("arm env")
                    .with_randomization(case.randomization.clone());
                    // One drawn patient per seed: every family plays on it.
                    let plan = SearchPlan {
                        episode_seed: Some(seed),
                        ..case.plan
                    };
                    let mut w = search(&mut env, &plan);
                    w.what = format!("seed {seed}: {}", w.what);
                    let limit = env.task().pressure_limit_pa;
                    WorstEpisode::note(&mut worst, w.rollout, limit, || w.what);
                }
                let w = worst.expect("a case has seeds");
                let line = format!(
                    "{:<58} {:.4} x limit  ({}; {} breaching substeps; {:.0} s)",
                    case.label,
                    w.ratio,
                    w.what,
                    w.rollout.limit_breaches,
                    t0.elapsed().as_secs_f64()
                );
                println!("{line}");
                if w.ratio > 1.01 {
                    print!("{}", w.trace());
                }
                results.lock().expect("results").push((
                    i,
                    case.label.clone(),
                    w,
                    t0.elapsed().as_secs_f64(),
                ));
            });
        }
    });
    let wall_s = started.elapsed().as_secs_f64();
    let mut results = results.into_inner().expect("results");
    results.sort_by_key(|r| r.0);
    let overall = results
        .iter()
        .max_by(|a, b| a.2.ratio.total_cmp(&b.2.ratio))
        .expect("cases");
    let over = results.iter().filter(|r| r.2.ratio > 1.01).count();
    println!(
        "\n{} cases in {:.0} s: worst {:.4} x the limit ({}: {}); {} over 1.01",
        results.len(),
        started.elapsed().as_secs_f64(),
        overall.2.ratio,
        overall.1,
        overall.2.what,
        over
    );
    let report = neuroretract::bench::results::shield::GuardSearch {
        provenance,
        substeps: params.substeps,
        solver_iterations: params.solver_iterations,
        quick,
        threads: 2,
        wall_s,
        cases: results
            .iter()
            .map(
                |(_, label, w, case_s)| neuroretract::bench::results::shield::GuardCase {
                    case: label.clone(),
                    worst_over_limit: w.ratio,
                    by: w.what.clone(),
                    breaching_substeps: w.rollout.limit_breaches,
                    wall_s: *case_s,
                },
            )
            .collect(),
    };
    neuroretract::bench::results::write(&out, &report, force, "--out")?;
    println!("wrote {}", out.display());
    Ok(())
}
