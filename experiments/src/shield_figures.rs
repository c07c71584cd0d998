//! The shield's test searches run whole (`control::shield_search`, the
//! searches `tests/spec/shield.rs` asserts, the acceptance tier's sizes):
//! every named tissue in the kinematic model, every named tissue and the
//! stiffest sets through the arm, the coarsest physics step, the clinical
//! patients, 1000 robust episodes in each model, the creep-then-jump that
//! broke the shield once, a tissue stiffer than the shield was told, and
//! Eq. 1 under the shield. Writes the typed report
//! `bench/results/shield_suite.json`, which `neuroretract bench pages`
//! renders on `docs/results/guard_search.md`. A few minutes on 2 cores.
//!
//! `cargo run --release -p experiments -- shield_figures [--out FILE]
//! [--force]`

use std::time::Instant;

use neuroretract::arm::ArmParams;
use neuroretract::bench::results::shield::{
    Eq1UnderShield, ShieldSuite, StifferThanTold, SuiteCase, SuiteEpisode, SuiteEpisodes,
    SuiteSearch, SUITE_JSON,
};
use neuroretract::control::shield_search::{
    self as ss, CaseWorst, ARM_TOLERANCE, KINEMATIC_TOLERANCE,
};
use neuroretract::tissue::PA_PER_MMHG;

/// One search, timed, as the report's row.
fn searched(
    name: &str,
    model: &str,
    test: &str,
    tolerance: f64,
    run: impl FnOnce() -> Vec<CaseWorst>,
) -> SuiteSearch {
    let t0 = Instant::now();
    let cases = run();
    let wall_s = t0.elapsed().as_secs_f64();
    let cases: Vec<SuiteCase> = cases
        .into_iter()
        .map(|c| SuiteCase {
            case: c.label,
            worst_over_limit: c.worst.ratio,
            by: c.worst.what,
            breaches: c.worst.rollout.limit_breaches,
            faulted: c.worst.rollout.faulted,
        })
        .collect();
    let worst = cases
        .iter()
        .map(|c| c.worst_over_limit)
        .fold(0.0_f64, f64::max);
    eprintln!(
        "{name} ({model}): {} cases, worst {worst:.4} x the limit, {wall_s:.0} s",
        cases.len()
    );
    SuiteSearch {
        name: name.into(),
        model: model.into(),
        test: test.into(),
        tolerance,
        wall_s,
        cases,
    }
}

fn episodes(name: &str, model: &str, test: &str, e: ss::Episodes) -> SuiteEpisodes {
    eprintln!(
        "{name} ({model}): {} episodes, {} breaches, worst {:.4}",
        e.episodes, e.breaches, e.worst_ratio
    );
    SuiteEpisodes {
        name: name.into(),
        model: model.into(),
        test: test.into(),
        episodes: e.episodes,
        breaches: e.breaches,
        faults: e.faults,
        worst_over_limit: e.worst_ratio,
    }
}

pub fn main() -> anyhow::Result<()> {
    let (out, force, provenance) = crate::report_target(SUITE_JSON)?;
    let t0 = Instant::now();
    let test = |name: &str| format!("shield::{name}");
    let searches = vec![
        searched(
            "every named tissue, with and without releases: creep-then-jump, release-and-return, 20 burst sequences, cross-entropy",
            "kinematic",
            &test("kinematic_adversaries_never_pass_the_limit_on_any_named_tissue"),
            KINEMATIC_TOLERANCE,
            || ss::kinematic_named(None),
        ),
        searched(
            "every named tissue, elastic and viscoelastic, both loadings: a rotating sample of the families",
            "arm",
            &test("arm_adversaries_sampled_over_every_named_tissue"),
            ARM_TOLERANCE,
            || ss::arm_named(None),
        ),
        searched(
            "the cross-entropy search on the stiffest sets, two with a 10 g fold",
            "arm",
            &test("arm_cross_entropy_search_on_the_stiffest_sets"),
            ARM_TOLERANCE,
            || ss::arm_cem(None),
        ),
        searched(
            "a fold that swings back at the blade: 12 burst sequences, two folds",
            "arm",
            &test("a_fold_that_swings_back_at_the_blade_stays_under_the_limit"),
            ARM_TOLERANCE,
            || ss::swing_back(&ArmParams::default(), ""),
        ),
        searched(
            "at the coarsest physics step, 2 ms: the swing-back bursts and the cross-entropy search on two stiff sets",
            "arm",
            &test("at_the_coarsest_physics_step_the_arm_adversaries_stay_under_the_limit"),
            ARM_TOLERANCE,
            ss::coarsest_step,
        ),
        searched(
            "the clinical patient and four clinical-robust patients: release-and-return, bursts",
            "arm",
            &test("arm_clinical_patients_under_adversaries_stay_under_the_limit"),
            ARM_TOLERANCE,
            || ss::clinical_patients(true),
        ),
    ];
    let seeds: Vec<u64> = (0..1000).collect();
    let episodes = vec![
        episodes(
            "robust at constant v_max, literature sets drawn 30% of the time",
            "arm",
            &test("robust_arm_episodes_at_v_max_never_breach"),
            ss::robust_arm_at_v_max(&seeds),
        ),
        episodes(
            "robust, half at constant v_max, half random speeds, literature sets drawn 30% of the time",
            "kinematic",
            &test("robust_episodes_at_v_max_never_breach"),
            ss::robust_kinematic(1000),
        ),
    ];
    let (r, limit) = ss::creep_then_jump_budday();
    let creep_then_jump = SuiteEpisode {
        peak_mmhg: r.peak_pressure_pa / PA_PER_MMHG,
        peak_over_limit: r.peak_pressure_pa / limit,
        breaches: r.limit_breaches,
        interventions: r.interventions,
    };
    let st = ss::stiffer_than_told();
    let stiffer_than_told = StifferThanTold {
        breaches: st.rollout.limit_breaches,
        retreats: st.rollout.shield_retreats,
        first_under_step: st.first_under_step,
        over_after: st.over_after,
        peak_over_limit: st.rollout.peak_pressure_pa / st.limit_pa,
        end_over_limit: st.rollout.steps.last().map_or(f64::NAN, |s| s.pressure_pa) / st.limit_pa,
    };
    let eq1 = ss::eq1_under_the_shield()
        .into_iter()
        .map(|(kind, r, limit_pa)| Eq1UnderShield {
            model: kind.name().into(),
            j: r.j,
            interventions: r.interventions,
            peak_over_limit: r.peak_pressure_pa / limit_pa,
        })
        .collect();
    let report = ShieldSuite {
        provenance,
        wall_s: t0.elapsed().as_secs_f64(),
        searches,
        episodes,
        creep_then_jump,
        stiffer_than_told,
        eq1,
    };
    neuroretract::bench::results::write(&out, &report, force, "--out")?;
    eprintln!("wrote {}", out.display());
    Ok(())
}
