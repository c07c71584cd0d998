//! The yardsticks: the Eq. 1 law against the dynamic-programming optimum,
//! and the optimum itself checked by grid refinement.

use neuroretract::config::Config;
use neuroretract::control::{optimum, rollout, DpGrid, Eq1};
use neuroretract::env::{Env, KinematicEnv};
use neuroretract::task::Preset;

fn variational() -> (neuroretract::task::Task, neuroretract::tissue::Tissue) {
    let c = Config::preset(Preset::Variational);
    let t = c.tissue.build().unwrap();
    (c.task, t)
}

#[test]
fn eq1_is_within_half_a_percent_of_the_dp_optimum() {
    let (task, tissue) = variational();
    let mut env = KinematicEnv::new(task.clone(), tissue.clone());
    let r = rollout(&mut env, &mut Eq1::new(task.weights), 0);
    assert!(r.success, "ends at {} m", r.x_end_m);
    assert!((r.x_end_m - 0.010).abs() < 1e-4);
    let dp = optimum(&task, &tissue, 0.010, DpGrid::default());
    let ratio = r.j / dp.j_opt;
    assert!((1.0..1.005).contains(&ratio), "J_eq1 / J_opt = {ratio}");
    // The discrete rollout is also close to the continuous optimum J*.
    let j_star = env.core().j_star();
    assert!(
        (r.j / j_star - 1.0).abs() < 0.01,
        "J_eq1 / J* = {}",
        r.j / j_star
    );
    // The DP trajectory satisfies the end condition.
    let end = *dp.x_m.last().unwrap();
    assert!((end - 0.010).abs() <= 1e-4 + 1e-12);
}

#[test]
fn eq1_peaks_near_35_mm_per_s_between_4_and_6_mm() {
    let (task, tissue) = variational();
    let mut env = KinematicEnv::new(task.clone(), tissue);
    let r = rollout(&mut env, &mut Eq1::new(task.weights), 0);
    let peak = r
        .steps
        .iter()
        .max_by(|a, b| a.v_m_s.total_cmp(&b.v_m_s))
        .unwrap();
    let x_at_peak = peak.x_m - 0.5 * peak.v_m_s * task.ts_s; // middle of the step
    assert!(
        (0.032..0.038).contains(&peak.v_m_s),
        "peak {} m/s",
        peak.v_m_s
    );
    assert!((0.004..0.006).contains(&x_at_peak), "at {} m", x_at_peak);
}

#[test]
fn refining_the_dp_grid_changes_the_optimum_by_under_a_tenth_of_a_percent() {
    let (task, tissue) = variational();
    let coarse = optimum(
        &task,
        &tissue,
        0.010,
        DpGrid {
            cells_to_target: 2000,
        },
    );
    let fine = optimum(
        &task,
        &tissue,
        0.010,
        DpGrid {
            cells_to_target: 4000,
        },
    );
    let change = (coarse.j_opt / fine.j_opt - 1.0).abs();
    assert!(
        change < 1e-3,
        "J_opt {} -> {} ({change})",
        coarse.j_opt,
        fine.j_opt
    );
    assert!(
        fine.j_opt <= coarse.j_opt * (1.0 + 1e-9),
        "a finer grid contains the coarse one"
    );
}

#[test]
fn eq1_adapts_to_other_tissues_and_targets_within_the_pressure_limit() {
    let (task, _) = variational();
    let mut reachable = 0;
    for set in neuroretract::tissue::ParameterSet::ALL {
        for x_d in [0.005, 0.010, 0.015] {
            let tissue = neuroretract::tissue::Tissue {
                law: neuroretract::tissue::TissueLaw::Ogden(set.ogden()),
                ..Default::default()
            };
            let task = neuroretract::task::Task {
                target: neuroretract::task::Target::Fixed { x_d_m: x_d },
                ..task.clone()
            };
            let mut env = KinematicEnv::new(task.clone(), tissue.clone());
            let r = rollout(&mut env, &mut Eq1::for_task(&task), 0);
            let p_target = tissue.pressure_pa(tissue.elastic_force_n(x_d));
            if p_target < 0.95 * task.pressure_limit_pa {
                reachable += 1;
                assert!(r.success, "{set:?} x_d={x_d}: ends at {}", r.x_end_m);
            } else {
                // The shield holds the pressure at the limit instead (within
                // 5% below it the blade may still arrive: Budday's corpus
                // callosum compression set, read in tension, needs 96% of
                // the limit at 10 mm).
                if p_target >= task.pressure_limit_pa {
                    assert!(!r.success, "{set:?} x_d={x_d}");
                }
                assert!(
                    r.peak_pressure_pa <= 1.02 * task.pressure_limit_pa,
                    "{set:?} x_d={x_d}: {} Pa",
                    r.peak_pressure_pa
                );
            }
        }
    }
    assert!(reachable >= 4, "only {reachable} reachable cases");
}
