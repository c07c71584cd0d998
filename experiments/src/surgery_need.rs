//! The surgery benchmark's first measurement: before any learner, does the
//! task need one? On held-out patients it compares the best constant hold
//! position, the 20 mmHg rule, the reactive rule tuned over the patient
//! distribution (the population rule) and the MPC estimator; on the
//! searched patients (the first held-out ones) also the same rule tuned on
//! each known patient (the patient-tuned rule) and the per-patient oracle;
//! at three harm weights (`--headline`: the headline weight only). Writes
//! the typed report `bench/results/surgery_need.json` (`--deep`: the deep
//! variant, `surgery_need_deep.json`), which `neuroretract bench pages`
//! renders as `docs/results/surgery_need.md` (`surgery_need_deep.md`); the
//! full run on the defaults also draws `docs/surgery_tradeoff.png`. About
//! 30 min on 2 idle cores (the deep variant's headline: 15 min).
//!
//! `cargo run --release -p experiments -- surgery_need [--quick] [--deep]
//! [--headline] [--searched N] [--out FILE] [--force]` (`--searched`: the
//! per-patient searches on the first N held-out patients, 100 by default;
//! fewer for a shorter run, which the page then says).

use std::time::Instant;

use neuroretract::bench::results::surgery_need::{
    self as report, ControllerRow, EstimateError, ExposurePressures, Goals, OracleAgreement,
    SurgeryNeedReport, WeightResult,
};
use neuroretract::env::Env;
use neuroretract::surgery::rules::{
    tune, tune_hold, tune_mpc, ConstantPosition, Mpc, ReactiveRule, RuleParams, Search,
};
use neuroretract::surgery::{kinematic_env, par_map, percentile, SurgeryOutcome, SurgerySpec};

/// One controller's row over `o` (`reference`: the oracle's `J` on the
/// same patients), also printed as the log's table line.
fn summary(name: &str, o: &[SurgeryOutcome], reference: Option<&[f64]>) -> ControllerRow {
    let j: Vec<f64> = o.iter().map(|o| o.j_s).collect();
    let n = o.len() as f64;
    let ratio = reference.map(|r| {
        let v: Vec<f64> = j.iter().zip(r).map(|(a, b)| a / b.max(1.0)).collect();
        percentile(&v, 0.5)
    });
    let row = ControllerRow {
        controller: name.to_string(),
        patients: o.len() as u64,
        j_p05_s: percentile(&j, 0.05),
        j_p50_s: percentile(&j, 0.5),
        j_p95_s: percentile(&j, 0.95),
        j_mean_s: j.iter().sum::<f64>() / n,
        median_j_over_oracle: ratio,
        infarct_criterion: o.iter().map(|o| o.infarct_criterion).sum::<f64>() / n,
        infarct_p_dose_model: o.iter().map(|o| o.infarct_dose_model).sum::<f64>() / n,
        injury_dose_model: o.iter().filter(|o| o.infarct_dose_model > 0.5).count() as f64 / n,
        lost_s: o.iter().map(|o| o.lost_s).sum::<f64>() / n,
        releases: o.iter().map(|o| o.releases as f64).sum::<f64>() / n,
        breaches: o.iter().map(|o| u64::from(o.breaches)).sum(),
        nan: o.iter().filter(|o| o.nan).count() as u64,
    };
    println!(
        "| {name} | {} | {:.0} | {:.0} | {:.0} | {} | {:.3} | {:.3} | {:.3} | {:.0} | {:.1} | {} | {} |",
        row.patients,
        row.j_p05_s,
        row.j_p50_s,
        row.j_p95_s,
        ratio.map_or("-".into(), |r| format!("{r:.3}")),
        row.infarct_criterion,
        row.infarct_p_dose_model,
        row.injury_dose_model,
        row.lost_s,
        row.releases,
        row.breaches,
        row.nan,
    );
    row
}

/// Restarts agree when their best `J` are within this fraction of the
/// lowest... (modelling choice: the search's tolerance, not the model's).
const AGREE_FRACTION: f64 = 0.05;
/// ... or of this `J` when the lowest is smaller (so within 3 s), s
/// (modelling choice).
const AGREE_FLOOR_J_S: f64 = 60.0;
/// A yardstick beats the oracle when its `J` is lower by more than this
/// fraction (modelling choice: above the search's resolution).
const BEATEN_MARGIN: f64 = 0.005;

/// Whether a search's restarts agree: their best `J` within
/// [`AGREE_FRACTION`] of the lowest, or of [`AGREE_FLOOR_J_S`].
fn agree_j(restarts_j_s: &[f64]) -> bool {
    let (lo, hi) = restarts_j_s
        .iter()
        .fold((f64::INFINITY, 0.0_f64), |(a, b), &x| (a.min(x), b.max(x)));
    hi - lo <= AGREE_FRACTION * lo.max(AGREE_FLOOR_J_S)
}

/// The contact pressure of each held-out patient's deepest exposure (its
/// drawn tissue, unrelaxed and fully relaxed), and the lowest mean arterial
/// pressure drawn.
fn exposure_pressures(
    env: &mut neuroretract::env::KinematicEnv,
    spec: &SurgerySpec,
    seeds: &[u64],
) -> anyhow::Result<ExposurePressures> {
    use neuroretract::tissue::pa_to_mmhg;
    let (mut unrelaxed, mut relaxed) = (Vec::new(), Vec::new());
    let mut lowest_map_mmhg = f64::INFINITY;
    for &s in seeds {
        let _ = env.reset(s);
        let p = env
            .core()
            .procedure()
            .ok_or_else(|| anyhow::anyhow!("the surgery environment drew no procedure"))?
            .clone();
        let tissue = env
            .tissue()
            .ok_or_else(|| anyhow::anyhow!("the surgery environment has no tissue"))?;
        // The working phases are the even entries (the pauses' are unused).
        let deepest_m = p
            .exposures_m
            .iter()
            .step_by(2)
            .fold(0.0_f64, |a, &x| a.max(x));
        unrelaxed.push(pa_to_mmhg(
            tissue.pressure_pa(tissue.elastic_force_n(deepest_m)),
        ));
        relaxed.push(pa_to_mmhg(tissue.relaxed_pressure_pa(deepest_m)));
        let low = p.hypotension.map_or(f64::INFINITY, |h| h.depth_mmhg);
        lowest_map_mmhg = lowest_map_mmhg.min(p.mean_arterial_normal_mmhg.min(low));
    }
    let range = |v: &[f64]| {
        v.iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                (a.min(x), b.max(x))
            })
    };
    let (u_lo, u_hi) = range(&unrelaxed);
    let (r_lo, r_hi) = range(&relaxed);
    let ceiling_mmhg = pa_to_mmhg(spec.ceiling_pa);
    Ok(ExposurePressures {
        unrelaxed_min_mmhg: u_lo,
        unrelaxed_max_mmhg: u_hi,
        unrelaxed_p05_p50_p95_mmhg: [0.05, 0.5, 0.95].map(|q| percentile(&unrelaxed, q)),
        relaxed_min_mmhg: r_lo,
        relaxed_max_mmhg: r_hi,
        unrelaxed_over_ceiling: unrelaxed.iter().filter(|&&u| u > ceiling_mmhg).count() as u64,
        ceiling_mmhg,
        lowest_mean_arterial_mmhg: lowest_map_mmhg,
        rpp_threshold_mmhg: spec.rpp_threshold_mmhg,
    })
}

fn header() {
    println!("| controller | patients | J p05 (s) | J p50 (s) | J p95 (s) | median J / oracle | infarct (criterion) | infarct P (dose model) | injury (dose P > 0.5) | lost (s) | releases | breaches | NaN |");
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
}

pub fn main() -> anyhow::Result<()> {
    let quick = crate::args().any(|a| a == "--quick");
    let deep = crate::args().any(|a| a == "--deep");
    let (out, force, provenance) = crate::report_target(if deep {
        report::JSON_DEEP
    } else {
        report::JSON
    })?;
    let start = Instant::now();
    // `--deep`: exposures of 8-14 mm by phase under a 60 mmHg ceiling.
    let spec = if deep {
        SurgerySpec::deep_phases()
    } else {
        SurgerySpec::default()
    };
    let (n_train, n_test, n_tuned) = if quick {
        (20, 100, 10)
    } else {
        (
            100,
            report::FULL_HELD_OUT_PATIENTS,
            report::FULL_SEARCHED_PATIENTS,
        )
    };
    let n_tuned: u64 = crate::flag("--searched")?.unwrap_or(n_tuned);
    if n_tuned == 0 || n_tuned > n_test {
        anyhow::bail!("--searched {n_tuned}: must be 1 to {n_test} (the held-out patients)");
    }
    let train: Vec<u64> = (0..n_train).collect();
    let test: Vec<u64> = (1_000_000..1_000_000 + n_test).collect();
    let sample: Vec<u64> = test[..n_tuned as usize].to_vec();
    let mut env = kinematic_env(&spec)?;
    let exposure = exposure_pressures(&mut env, &spec, &test)?;
    eprintln!("{exposure:?}");
    let mut results: Vec<WeightResult> = Vec::new();
    let mut lines: Vec<neuroretract::record::plot::TradeOffLine> = Vec::new();
    let mut add = |name: &str, w_min: f64, o: &[SurgeryOutcome]| {
        let mean = o.iter().map(|o| o.j_s).sum::<f64>() / o.len().max(1) as f64;
        match lines.iter_mut().find(|l| l.0 == name) {
            Some(l) => l.1.push((w_min, mean)),
            None => lines.push((name.to_string(), vec![(w_min, mean)])),
        }
    };
    // `--headline`: the headline weight only (the per-patient searches are
    // the slow part: about 8 min per weight on two cores).
    let weights: &[f64] = if crate::args().any(|a| a == "--headline") {
        &[3600.0]
    } else {
        &[600.0, 3600.0, 21600.0]
    };
    for &harm_weight_s in weights {
        println!(
            "\n## harm weight {:.0} min per infarct{}\n",
            harm_weight_s / 60.0,
            if harm_weight_s == 3600.0 {
                " (headline)"
            } else {
                ""
            }
        );
        // Best constant action: a grid of hold positions, 0 to the window's
        // top (1.5 mm over its edge), on the training patients.
        let best_c = tune_hold(&spec, &train, harm_weight_s);
        // The population rule: tuned on the training patients.
        let pop = tune(
            &mut env,
            &train,
            harm_weight_s,
            Search {
                restarts: 3,
                samples: if quick { 20 } else { 40 },
                refine: 4,
                seed: 7,
            },
        );
        eprintln!(
            "population rule: {:?}, restarts' mean J {:?} s, {} procedures",
            pop.params, pop.restarts_j_s, pop.evaluations
        );
        // The patient-tuned rule, on the sample.
        let tuned: Vec<(SurgeryOutcome, Vec<f64>, RuleParams)> =
            par_map(&spec, &sample, |e, &s| {
                let t = tune(
                    e,
                    &[s],
                    harm_weight_s,
                    Search {
                        restarts: 2,
                        samples: if quick { 15 } else { 30 },
                        refine: 3,
                        seed: s,
                    },
                );
                let mut rule = ReactiveRule::new(t.params);
                (
                    neuroretract::surgery::run(e, &mut rule, s, harm_weight_s),
                    t.restarts_j_s,
                    t.params,
                )
            });
        let tuned_j: Vec<f64> = tuned.iter().map(|t| t.0.j_s).collect();
        let run_all = |c: &(dyn Fn() -> Box<dyn neuroretract::surgery::SurgeryController + Send>
                             + Sync),
                       seeds: &[u64]| {
            par_map(&spec, seeds, |e, &s| {
                let mut ctl = c();
                neuroretract::surgery::run(e, ctl.as_mut(), s, harm_weight_s)
            })
        };
        // The MPC estimator: its two freedoms (hold offset, perfusion
        // margin) on a grid over the training patients.
        let nominal = env.core().nominal_tissue().clone();
        let ((m_off, m_margin), _) = tune_mpc(&spec, &nominal, &train, harm_weight_s);
        // The oracle on the sample: the best open-loop schedule of hold
        // positions (one per segment), four restarts: from the best constant
        // action, from the MPC's and the patient-tuned rule's positions on
        // the same patient, and from a uniform draw.
        let hold = best_c.0;
        let oracles: Vec<neuroretract::surgery::OracleResult> = {
            let nominal = nominal.clone();
            let (sample, tuned) = (&sample, &tuned);
            par_map(&spec, sample, move |e, &s| {
                let k = sample.iter().position(|&x| x == s).expect("a sample seed");
                let mut warm_c = ConstantPosition(hold);
                let mut warm_m = Mpc::new(nominal.clone(), m_off, m_margin);
                let mut warm_t = ReactiveRule::new(tuned[k].2);
                neuroretract::surgery::oracle(
                    e,
                    s,
                    harm_weight_s,
                    &mut [&mut warm_c, &mut warm_m, &mut warm_t],
                    4,
                    if quick { 10 } else { 30 },
                    if quick { 10 } else { 30 },
                )
            })
        };
        let oracle_j: Vec<f64> = oracles.iter().map(|o| o.j_s).collect();
        let oracle_agree = oracles.iter().filter(|o| agree_j(&o.restarts_j_s)).count();
        // Which start the best schedule came from (constant, MPC, tuned
        // rule, uniform draw), and whether the warm restarts agree.
        let mut best_from = [0usize; 4];
        for o in &oracles {
            let k = (0..o.restarts_j_s.len())
                .min_by(|&a, &b| o.restarts_j_s[a].total_cmp(&o.restarts_j_s[b]))
                .unwrap_or(0);
            best_from[k.min(3)] += 1;
        }
        let warm_agree = oracles
            .iter()
            .filter(|o| agree_j(&o.restarts_j_s[..o.restarts_j_s.len().min(3)]))
            .count();
        let agree = tuned.iter().filter(|t| agree_j(&t.1)).count();

        let mpc_runs: Vec<(SurgeryOutcome, f64)> = {
            let nominal = nominal.clone();
            par_map(&spec, &test, move |e, &s| {
                let mut c = Mpc::new(nominal.clone(), m_off, m_margin);
                let o = neuroretract::surgery::run(e, &mut c, s, harm_weight_s);
                let model = nominal.pressure_pa(nominal.elastic_force_n(o.final_x_m.max(0.0)));
                let truth = if model > 1.0 {
                    o.final_pressure_pa / model
                } else {
                    f64::NAN
                };
                (o, (c.estimate - truth).abs() / truth)
            })
        };
        let mpc: Vec<SurgeryOutcome> = mpc_runs.iter().map(|r| r.0).collect();
        // The error where the truth is defined (the model's pressure at the
        // final position over 1 Pa).
        let est_err: Vec<f64> = mpc_runs
            .iter()
            .map(|r| r.1)
            .filter(|e| e.is_finite())
            .collect();
        let est_undefined = (mpc_runs.len() - est_err.len()) as u64;
        eprintln!(
            "MPC: hold offset {:.1} mm, margin {m_margin} mmHg; stiffness-scale error at the end: median {:.1}%, p95 {:.1}%",
            m_off * 1e3,
            100.0 * percentile(&est_err, 0.5),
            100.0 * percentile(&est_err, 0.95)
        );
        let constant = run_all(&|| Box::new(ConstantPosition(best_c.0)), &test);
        let rule20 = run_all(
            &|| Box::new(ReactiveRule::new(RuleParams::rule_20_mmhg())),
            &test,
        );
        let pop_p = pop.params;
        let population = run_all(&|| Box::new(ReactiveRule::new(pop_p)), &test);
        println!(
            "Held-out patients (seeds {}..{}):\n",
            test[0],
            test[test.len() - 1] + 1
        );
        header();
        let held_out = vec![
            summary(
                &format!("best constant hold ({:.2} mm)", best_c.0 * 1e3),
                &constant,
                None,
            ),
            summary("20 mmHg rule", &rule20, None),
            summary("population rule", &population, None),
            summary(
                &format!(
                    "MPC estimator (offset {:.1} mm, margin {m_margin:.0} mmHg)",
                    m_off * 1e3
                ),
                &mpc,
                None,
            ),
        ];
        println!(
            "\nMPC estimation error of the stiffness scale at the end (relaxation included): median {:.1}%, p95 {:.1}%",
            100.0 * percentile(&est_err, 0.5),
            100.0 * percentile(&est_err, 0.95)
        );
        let w_min = harm_weight_s / 60.0;
        add("best constant action", w_min, &constant);
        add("20 mmHg rule", w_min, &rule20);
        add("population rule", w_min, &population);
        add("MPC estimator", w_min, &mpc);
        println!(
            "\nThe sample of {} patients (the first held-out seeds):\n",
            sample.len()
        );
        header();
        let n = sample.len();
        let tuned_o: Vec<SurgeryOutcome> = tuned.iter().map(|t| t.0).collect();
        let oracle_o: Vec<SurgeryOutcome> = par_map(&spec, &sample, |e, &s| {
            let k = sample.iter().position(|&x| x == s).expect("a sample seed");
            let mut sch = oracles[k].schedule.clone();
            neuroretract::surgery::run(e, &mut sch, s, harm_weight_s)
        });
        let searched = vec![
            summary("best constant hold", &constant[..n], Some(&oracle_j)),
            summary("20 mmHg rule", &rule20[..n], Some(&oracle_j)),
            summary("population rule", &population[..n], Some(&oracle_j)),
            summary("patient-tuned rule", &tuned_o, Some(&oracle_j)),
            summary("MPC estimator", &mpc[..n], Some(&oracle_j)),
            summary("oracle", &oracle_o, Some(&oracle_j)),
        ];
        let beaten = (0..n)
            .filter(|&k| {
                [
                    constant[k].j_s,
                    rule20[k].j_s,
                    population[k].j_s,
                    tuned_j[k],
                    mpc[k].j_s,
                ]
                .iter()
                .any(|&j| j < oracle_j[k] * (1.0 - BEATEN_MARGIN))
            })
            .count();
        println!(
            "\nOracle: all four restarts agree within 5% (or 3 s) on {oracle_agree}/{n} patients, the three warm ones on {warm_agree}/{n}; \
             the best came from the constant action's start on {}, the MPC's on {}, the tuned rule's on {}, the uniform draw's on {}; \
             a yardstick beats it by more than 0.5% on {beaten}/{n}.",
            best_from[0], best_from[1], best_from[2], best_from[3]
        );
        let pj: Vec<f64> = population[..n].iter().map(|o| o.j_s).collect();
        let cj: Vec<f64> = constant[..n].iter().map(|o| o.j_s).collect();
        let goals = Goals::of(
            percentile(&tuned_j, 0.5),
            percentile(&pj, 0.5),
            percentile(&cj, 0.5),
            percentile(&oracle_j, 0.5),
        );
        println!(
            "\nGoals: patient-tuned median J {:.0} s vs population {:.0} s: {:.1}% below (goal >= 10%); \
             best constant {:.0} s: {:.1}% above the oracle's {:.0} s (goal >= 15%). \
             The patient-tuned rule's restarts agree within 5% on {agree}/{n} patients.",
            goals.tuned_median_j_s,
            goals.population_median_j_s,
            100.0 * goals.tuned_below_population,
            goals.constant_median_j_s,
            100.0 * goals.constant_above_oracle,
            goals.oracle_median_j_s,
        );
        results.push(WeightResult {
            harm_weight_s,
            headline: harm_weight_s == 3600.0,
            best_constant_hold_m: best_c.0,
            mpc_offset_m: m_off,
            mpc_margin_mmhg: m_margin,
            population_restarts_j_s: pop.restarts_j_s.clone(),
            held_out,
            searched,
            mpc_estimate: EstimateError {
                median: percentile(&est_err, 0.5),
                p95: percentile(&est_err, 0.95),
                undefined: est_undefined,
            },
            oracle: OracleAgreement {
                tolerance_fraction: AGREE_FRACTION,
                tolerance_floor_s: AGREE_FRACTION * AGREE_FLOOR_J_S,
                all_agree: oracle_agree as u64,
                warm_agree: warm_agree as u64,
                best_from_constant: best_from[0] as u64,
                best_from_mpc: best_from[1] as u64,
                best_from_tuned: best_from[2] as u64,
                best_from_uniform: best_from[3] as u64,
                beaten: beaten as u64,
                beaten_margin: BEATEN_MARGIN,
            },
            tuned_restarts_agree: agree as u64,
            goals,
        });
    }
    let png = if spec.exposure_m[0] == spec.exposure_m[1] {
        "docs/surgery_tradeoff.png"
    } else {
        "docs/surgery_tradeoff_deep.png"
    };
    if !quick && weights.len() > 1 {
        neuroretract::record::plot::surgery_figure(
            std::path::Path::new(png),
            "surgery: mean J against the harm weight (1000 held-out patients)",
            &lines,
        )?;
        eprintln!("wrote {png}");
    }
    let wall_s = start.elapsed().as_secs_f64();
    eprintln!("wall time {wall_s:.0} s");
    let report = SurgeryNeedReport {
        provenance,
        variant: if deep { "deep_phases" } else { "default" }.into(),
        training_patients: n_train,
        held_out_first_seed: test[0],
        held_out_patients: n_test,
        searched_patients: n_tuned,
        exposure,
        weights: results,
        wall_s,
    };
    neuroretract::bench::results::write(&out, &report, force, "--out")?;
    println!("wrote {}", out.display());
    Ok(())
}
