//! The arm environment against the kinematic one: Eq. 1 through the arm, the
//! physics settings against a fine reference.

use neuroretract::arm::{ArmModel, ArmParams};
use neuroretract::config::Config;
use neuroretract::control::{rollout, Eq1};
use neuroretract::env::{ArmEnv, Env, KinematicEnv};
use neuroretract::task::Preset;

fn arm_env(params: ArmParams) -> ArmEnv {
    let c = Config::preset(Preset::Variational);
    ArmEnv::new(c.task.clone(), c.tissue.build().expect("tissue"), ArmModel::default_arm(), params).expect("arm env")
}

#[test]
fn eq1_through_the_arm_succeeds_and_matches_the_kinematic_cost() {
    let c = Config::preset(Preset::Variational);
    let mut kin = KinematicEnv::new(c.task.clone(), c.tissue.build().expect("tissue"));
    let k = rollout(&mut kin, &mut Eq1::for_task(&c.task), 0);
    let mut arm = arm_env(ArmParams::default());
    let a = rollout(&mut arm, &mut Eq1::for_task(&c.task), 0);
    let gap = a.j / k.j - 1.0;
    let st = arm.stats();
    println!(
        "Eq.1 J arm {:.6e} kinematic {:.6e} gap {:+.3}% | arm success {} x_end {:.4} mm steps {} | kin success {} x_end {:.4} mm steps {} | track rms {:.4} mm/s lateral {:.5} mm force err {:.4}%",
        a.j,
        k.j,
        gap * 100.0,
        a.success,
        a.x_end_m * 1e3,
        a.steps.len(),
        k.success,
        k.x_end_m * 1e3,
        k.steps.len(),
        st.track_rms_mm_s,
        st.lateral_max_mm,
        st.force_sensor_err_rel * 100.0
    );
    assert!(k.success, "kinematic Eq. 1 succeeds");
    assert!(a.success, "arm Eq. 1 succeeds: {:?}", a.termination);
    assert!(gap.abs() < 0.05, "reality gap {gap}");
}

#[test]
fn default_physics_settings_match_a_2_khz_4_iteration_reference() {
    let task = Config::preset(Preset::Variational).task;
    let fine = ArmParams { substeps: 40, solver_iterations: 4, ..Default::default() };
    let mut reference = arm_env(fine);
    let r = rollout(&mut reference, &mut Eq1::for_task(&task), 0);
    let mut default = arm_env(ArmParams::default());
    let d = rollout(&mut default, &mut Eq1::for_task(&task), 0);
    let rel = d.j / r.j - 1.0;
    println!("J default {:.6e} reference (2 kHz, 4 it) {:.6e}: {:+.4}%", d.j, r.j, rel * 100.0);
    assert!(rel.abs() < 0.005, "default settings off the reference by {rel}");
}
