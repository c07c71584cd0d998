//! Solid links: an arm link other than the blade that reaches the skull
//! plate or the fold is a collision fault. The episode ends with it, and
//! training skips and counts it.

use crate::common;

use std::path::Path;

use neuroretract::arm::{ArmModel, ArmParams, ArmWorld, NoTissue, DEFAULT_URDF};
use neuroretract::config::Config;
use neuroretract::control::{rollout, Eq1};
use neuroretract::env::{ArmEnv, Env, Fault};
use neuroretract::task::Preset;
use neuroretract::train::{train, Quiet, TrainConfig};

fn world() -> ArmWorld {
    common::default_arm_world()
}

#[test]
fn the_start_pose_and_a_retraction_touch_nothing_but_the_fold_with_the_blade() {
    let mut w = world();
    assert_eq!(w.link_collision(), None);
    // Eq. 1 opens the fold to 10 mm through the arm: no link collides.
    let config = Config::preset(Preset::Variational);
    let mut env = ArmEnv::default_arm(config.task.clone(), config.tissue.build().unwrap()).unwrap();
    let r = rollout(&mut env, &mut Eq1::for_task(&config.task), 0);
    assert!(r.success && !r.faulted, "{:?}", r.termination);
    for _ in 0..50 {
        w.step_joint_rates(&[0.0; 6], &mut NoTissue);
        assert_eq!(w.link_collision(), None);
    }
}

#[test]
fn a_link_driven_into_the_skull_is_a_collision_naming_it() {
    let mut w = world();
    // Pan, lift, elbow and wrist together swing the wrist into the plate.
    let qdot = [0.4, 0.3, 0.2, 0.0, 0.1, 0.0];
    let hit = (0..100).find_map(|_| {
        w.step_joint_rates(&qdot, &mut NoTissue);
        w.link_collision()
    });
    let (link, what) = hit.expect("the wrist reaches the skull within 100 steps");
    assert_eq!(what, "skull");
    assert_ne!(link, "blade");
}

#[test]
fn a_link_driven_into_the_fold_is_a_collision() {
    let mut w = world();
    // The shoulder lifts the arm forward and down: the wrist enters the fold.
    let qdot = [0.0, 0.3, 0.0, 0.0, 0.0, 0.0];
    let hit = (0..100).find_map(|_| {
        w.step_joint_rates(&qdot, &mut NoTissue);
        w.link_collision()
    });
    assert_eq!(hit, Some(("wrist2_link".to_string(), "fold")));
}

#[test]
fn a_collision_ends_the_episode_as_a_fault_and_training_skips_and_counts_it() {
    // The same arm with a wrist whose collision cylinder reaches 0.5 m down:
    // it sits in the fold from the start.
    let long_wrist = DEFAULT_URDF.replacen(
        r#"<origin xyz="0 0 0.025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.025" length="0.05"/></geometry>
    </collision>
  </link>
  <link name="tool_link">"#,
        r#"<origin xyz="0 0 0.025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.025" length="1.0"/></geometry>
    </collision>
  </link>
  <link name="tool_link">"#,
        1,
    );
    assert_ne!(long_wrist, DEFAULT_URDF, "the edit applies");
    let model = ArmModel::from_urdf_str(&long_wrist, Path::new("long_wrist.urdf")).unwrap();
    let config = Config::preset(Preset::Variational);
    let tissue = config.tissue.build().unwrap();
    let mut env = ArmEnv::new(config.task.clone(), tissue, model, ArmParams::default()).unwrap();
    env.reset(0);
    let step = env.step(0.01);
    assert!(step.terminated, "the collision ends the episode");
    match &step.info.fault {
        Some(Fault::Collision(what)) => {
            assert!(
                what.contains("wrist2_link") && what.contains("fold"),
                "{what}"
            )
        }
        other => panic!("expected a collision fault, got {other:?}"),
    }
    let r = rollout(&mut env, &mut Eq1::for_task(&config.task), 0);
    assert!(r.faulted && !r.success && r.steps.len() == 1);
    let cfg = TrainConfig {
        max_episodes: 3,
        ..TrainConfig::preset(Preset::Variational)
    };
    let out = train(&mut env, &cfg, 0, None, &mut Quiet);
    assert_eq!(out.summary.faulted_episodes, 3);
    assert_eq!(
        out.summary.env_steps, 3,
        "each faulted episode ends at its first step"
    );
}

/// The shipped arm with the shoulder pan narrowed to -0.05..0.02 rad around
/// its start pose (-0.002 rad); opening the fold by 10 mm turns it by
/// 0.026 rad, past that limit.
fn tight_pan() -> ArmModel {
    let text = DEFAULT_URDF.replacen(
        r#"<limit lower="-2.97" upper="2.97" velocity="2.0" effort="30.0"/>"#,
        r#"<limit lower="-0.05" upper="0.02" velocity="2.0" effort="30.0"/>"#,
        1,
    );
    assert_ne!(text, DEFAULT_URDF, "the edit applies");
    ArmModel::from_urdf_str(&text, Path::new("tight_pan.urdf")).unwrap()
}

#[test]
fn a_blade_pose_that_needs_a_joint_past_its_limit_stops_the_joint_and_faults() {
    let model = tight_pan();
    let k = model
        .joint_names()
        .iter()
        .position(|j| j == "shoulder_pan")
        .unwrap();
    let limits = model.chain.limits()[k];
    // Straight through the world: the pan never passes its limit.
    let mut w = ArmWorld::new(model.clone(), ArmParams::default()).unwrap();
    assert!(w.joint_limit_block().is_none());
    let mut worst_excess = f64::NEG_INFINITY;
    for _ in 0..60 {
        w.step_blade_velocity(0.01, &mut NoTissue);
        let q = w.joint_state().0[k];
        worst_excess = worst_excess.max(q - limits.upper).max(limits.lower - q);
    }
    let block = w
        .joint_limit_block()
        .expect("the pan was held at its limit");
    assert_eq!(block.joint, "shoulder_pan");
    assert_eq!(block.limit, limits.upper);
    assert!(
        worst_excess <= 0.0,
        "the pan passed its limit by {worst_excess:.2e} rad"
    );
    // Through the environment: the episode ends with a joint-limit fault.
    let config = Config::preset(Preset::Variational);
    let tissue = config.tissue.build().unwrap();
    let mut env = ArmEnv::new(config.task.clone(), tissue, model, ArmParams::default()).unwrap();
    let r = rollout(&mut env, &mut Eq1::for_task(&config.task), 0);
    assert!(r.faulted && !r.success, "{:?}", r.termination);
    env.reset(0);
    let fault = (0..200).find_map(|_| {
        let s = env.step(0.01);
        s.info.fault.filter(|f| f.ends_episode())
    });
    match fault {
        Some(Fault::JointLimit(what)) => assert!(what.contains("shoulder_pan"), "{what}"),
        other => panic!("expected a joint-limit fault, got {other:?}"),
    }
}
