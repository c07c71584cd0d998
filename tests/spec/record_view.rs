//! The 3D view opens framed on the blade and the fold with the arm in view:
//! the scene's eye looks at the blade-fold contact from close by, with the
//! skull plate and the arm's links near the blade inside the view cone, and
//! a recording carries that eye in its blueprint (the 3D view's
//! `EyeControls3D`), read back by rerun's own decoder. The recording is kept
//! at `<target>/test-recordings/arm_view.rrd` for `rerun rrd verify` in CI.

use crate::common;

use nalgebra::Vector3;
use neuroretract::arm::{ArmModel, ArmParams, ArmWorld};
use neuroretract::config::Config;
use neuroretract::record::{
    arm_scene, Eye3D, RecordOptions, Recorder, Scene, Sink, FRAMING_HALF_ANGLE_RAD,
};
use neuroretract::task::Preset;
use rerun::external::re_sdk_types::blueprint::archetypes::EyeControls3D;
use rerun::log::Chunk;

/// Angle between the view's axis and the ray from the eye to `p`, rad.
fn off_axis(eye: &Eye3D, p: Vector3<f64>) -> f64 {
    let e = Vector3::from(eye.position_m.map(f64::from));
    let t = Vector3::from(eye.look_target_m.map(f64::from));
    (t - e).angle(&(p - e))
}

#[test]
fn the_arm_view_is_framed_on_the_blade_and_the_fold_with_the_arm_near_them_in_view() {
    let world = ArmWorld::new(ArmModel::default_arm(), ArmParams::default()).unwrap();
    let scene = arm_scene(&world);
    let eye = scene.eye;
    let contact = Vector3::from(world.sensing().contact_point_m);
    let (fold, size) = world.fold_pose();
    let target = Vector3::from(eye.look_target_m.map(f64::from));
    // It looks between the blade's face and the fold's centre.
    assert!(
        (target - contact).norm() <= 0.5 * size[0] + 1e-3,
        "look target {target:?}, contact {contact:?}"
    );
    let eye_pos = Vector3::from(eye.position_m.map(f64::from));
    let distance = (eye_pos - target).norm();
    // Close: the fold (its largest side) spans a good part of the view.
    let widest = size.iter().copied().fold(0.0, f64::max);
    let fold_angle = 2.0 * (0.5 * widest / distance).atan();
    assert!(
        fold_angle >= 0.15 * 2.0 * FRAMING_HALF_ANGLE_RAD,
        "the fold spans {fold_angle} rad of {}",
        2.0 * FRAMING_HALF_ANGLE_RAD
    );
    // The fold, the skull plate and the links near them are in view.
    let (plate, _) = world.skull_plate();
    let mut in_view = vec![fold.translation.vector, plate.translation.vector];
    let mut near_links = 0;
    for (_, t, _) in world.link_poses() {
        let p = Vector3::from(t.map(f64::from));
        if (p - target).norm() <= neuroretract::record::FRAMING_ARM_REACH_M {
            in_view.push(p);
            near_links += 1;
        }
    }
    assert!(near_links >= 3, "only {near_links} links near the blade");
    for p in in_view {
        let a = off_axis(&eye, p);
        assert!(
            a <= FRAMING_HALF_ANGLE_RAD + 1e-4,
            "{p:?} is {a} rad off axis"
        );
    }
    // Not looking from inside the arm's side: the eye is opposite the links
    // across the retraction line, so they do not hide the blade.
    let axis = world.line().axis.into_inner();
    let side = Vector3::z().cross(&axis).normalize();
    let links: Vec<Vector3<f64>> = world
        .link_poses()
        .into_iter()
        .map(|(_, t, _)| Vector3::from(t.map(f64::from)))
        .collect();
    let centre = links.iter().sum::<Vector3<f64>>() / links.len() as f64;
    assert!((eye_pos - target).dot(&side) * (centre - target).dot(&side) <= 0.0);
}

#[test]
fn a_recording_opens_its_3d_view_at_the_scene_eye() {
    let world = ArmWorld::new(ArmModel::default_arm(), ArmParams::default()).unwrap();
    for (name, scene) in [
        ("arm_view.rrd", arm_scene(&world)),
        ("kinematic_view.rrd", Scene::kinematic()),
    ] {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(name);
        let config = Config::preset(Preset::Variational);
        let eye = scene.eye;
        let recorder = Recorder::open(
            Sink::File(path.clone()),
            scene,
            RecordOptions::for_task(&config.task),
        )
        .unwrap();
        recorder.finish().unwrap();
        let kept = common::kept_recordings_dir();
        std::fs::create_dir_all(&kept).unwrap();
        std::fs::copy(&path, kept.join(name)).unwrap();

        let chunks = common::blueprint_chunks(&path);
        let position = EyeControls3D::descriptor_position().component;
        let target = EyeControls3D::descriptor_look_target().component;
        let read = |c: &Chunk, component| -> Vec<[f32; 3]> {
            c.iter_component::<rerun::components::Position3D>(component)
                .flat_map(|batch| batch.iter().map(|p| p.0 .0).collect::<Vec<_>>())
                .collect()
        };
        let eyes: Vec<&Chunk> = chunks
            .iter()
            .filter(|c| c.entity_path().to_string().ends_with("/EyeControls3D"))
            .collect();
        assert_eq!(eyes.len(), 1, "{name}: one eye in the blueprint");
        assert_eq!(read(eyes[0], position), vec![eye.position_m], "{name}");
        assert_eq!(read(eyes[0], target), vec![eye.look_target_m], "{name}");
        // It belongs to a view of the layout: `view/<id>/EyeControls3D` next
        // to the view's own entity.
        let view = eyes[0]
            .entity_path()
            .to_string()
            .trim_end_matches("/EyeControls3D")
            .to_string();
        assert!(
            chunks.iter().any(|c| c.entity_path().to_string() == view),
            "{name}: no view at {view}"
        );
    }
}

#[test]
fn eval_in_the_arm_records_the_arm_moving_in_3d() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("eval_arm.rrd");
    let (code, stdout, stderr) = common::neuroretract(&[
        "eval",
        "--env",
        "arm",
        "--preset",
        "variational",
        "--json",
        "--record",
        path.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    let printed: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let chunks = common::recording_chunks(&path);
    let entities = common::by_entity(&chunks);
    for link in ["shoulder_link", "forearm_link", "wrist2_link", "blade"] {
        let e = neuroretract::record::entity::link(link);
        let rows = entities.get(&e).map_or(0, |c| common::temporal_rows(c));
        assert!(rows > 10, "{e}: {rows} rows over time");
        if link == "shoulder_link" {
            // It turns about its own origin.
            continue;
        }
        // The arm moves: its links' positions change over the episode.
        let t = common::translations(&entities[&e]);
        let first = t.first().copied().unwrap();
        assert!(
            t.iter()
                .any(|p| (0..3).any(|i| (p[i] - first[i]).abs() > 1e-4)),
            "{e} never moves"
        );
    }
    // The recorded episode is the evaluated one: the recorded position
    // reaches where the printed result ends.
    let x = common::scalars(&entities[neuroretract::record::entity::X]);
    let x_end_mm = printed["x_end"].as_f64().unwrap() * 1e3;
    assert!(
        x.iter().any(|v| (v - x_end_mm).abs() < 1e-9),
        "x_end {x_end_mm} mm not among the recorded positions"
    );
}
