//! The recording layout survives a round trip through rerun's own decoder:
//! a short episode recorded to a file has every entity of the recording
//! layout, link transforms that change over time, and one force row per
//! control step. The episode's recording is also kept at
//! `<target>/test-recordings/episode.rrd` for `rerun rrd verify` in CI.

use std::collections::BTreeSet;

use crate::common;
use common::{by_entity, kept_recordings_dir, recording_chunks, temporal_rows, translations};
use neuroretract::config::Config;
use neuroretract::control::{rollout, Eq1, Rollout};
use neuroretract::env::KinematicEnv;
use neuroretract::record::{
    entity, partial_path, timeline, RecordOptions, Recorder, Scene, Sink, TrainingPoint,
};
use neuroretract::task::Preset;

fn eq1_episode() -> Rollout {
    let config = Config::preset(Preset::Variational);
    let mut env = KinematicEnv::new(config.task.clone(), config.tissue.build().unwrap());
    rollout(&mut env, &mut Eq1::for_task(&config.task), 0)
}

#[test]
fn recorded_episode_reads_back_with_the_layout_entities_moving_links_and_one_force_row_per_step() {
    let r = eq1_episode();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("episode.rrd");
    let config = Config::preset(Preset::Variational);
    let mut recorder = Recorder::open(
        Sink::File(path.clone()),
        Scene::kinematic(),
        RecordOptions::for_task(&config.task),
    )
    .unwrap();
    recorder.record_episode(0, &r, None).unwrap();
    assert_eq!(recorder.finish().unwrap().as_deref(), Some(path.as_path()));
    assert!(path.is_file());
    assert!(!partial_path(&path).exists());

    let kept = kept_recordings_dir();
    std::fs::create_dir_all(&kept).unwrap();
    std::fs::copy(&path, kept.join("episode.rrd")).unwrap();

    let chunks = recording_chunks(&path);
    let entities = by_entity(&chunks);
    let expected = [
        entity::WORLD.to_string(),
        entity::link("blade"),
        entity::FOLD.into(),
        entity::SKULL.into(),
        entity::FORCE_ARROW.into(),
        entity::X.into(),
        entity::FORCE.into(),
        entity::PRESSURE.into(),
        entity::PRESSURE_LIMIT.into(),
        entity::VELOCITY_COMMAND.into(),
        entity::VELOCITY_MEASURED.into(),
        entity::EQ1_VELOCITY.into(),
        entity::REWARD.into(),
    ];
    let present: BTreeSet<&str> = entities.keys().map(String::as_str).collect();
    for e in &expected {
        assert!(
            present.contains(e.as_str()),
            "missing {e}; have {present:?}"
        );
    }

    let steps = r.steps.len();
    assert!(steps > 10);
    assert_eq!(temporal_rows(&entities[entity::FORCE]), steps);
    assert_eq!(temporal_rows(&entities[entity::X]), steps);
    for c in entities[entity::FORCE].iter().filter(|c| !c.is_static()) {
        let names: BTreeSet<String> = c.timelines().keys().map(|t| t.to_string()).collect();
        assert!(names.contains(timeline::SIM_TIME) && names.contains(timeline::EPISODE));
    }

    let blade = translations(&entities[&entity::link("blade")]);
    assert_eq!(blade.len(), steps + 1, "one pose at rest and one per step");
    let first = blade.first().unwrap();
    let last = blade.last().unwrap();
    assert_eq!(first[0], 0.0);
    assert!(
        (last[0] as f64 - r.x_end_m).abs() < 1e-6,
        "blade ends at x_end: {last:?} vs {}",
        r.x_end_m
    );
    assert!(blade.windows(2).any(|w| w[0] != w[1]));
    assert_eq!(translations(&entities[entity::FOLD]).len(), steps + 1);
}

#[test]
fn training_curves_are_batched_on_the_episode_timeline() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("training.rrd");
    let mut recorder = Recorder::open(
        Sink::File(path.clone()),
        Scene::kinematic(),
        RecordOptions::default(),
    )
    .unwrap();
    let episodes = 250_u64;
    for episode in 0..episodes {
        recorder
            .record_training(TrainingPoint {
                episode,
                episode_reward: -1.0 - 1.0 / (1.0 + episode as f64),
                average_reward: -1.0,
                eval_j_ratio: (episode % 50 == 49).then_some(1.01),
                critic_loss: Some(0.1),
            })
            .unwrap();
    }
    recorder.finish().unwrap();
    let chunks = recording_chunks(&path);
    let entities = by_entity(&chunks);
    assert_eq!(temporal_rows(&entities[entity::EPISODE_REWARD]), 250);
    assert_eq!(temporal_rows(&entities[entity::AVERAGE_REWARD]), 250);
    assert_eq!(temporal_rows(&entities[entity::CRITIC_LOSS]), 250);
    assert_eq!(temporal_rows(&entities[entity::EVAL_J_RATIO]), 5);
    // 100 per batch: three send_columns calls, not 250 log calls.
    let reward_chunks = entities[entity::EPISODE_REWARD]
        .iter()
        .filter(|c| !c.is_static())
        .count();
    assert_eq!(reward_chunks, 3);
    for c in entities[entity::EPISODE_REWARD]
        .iter()
        .filter(|c| !c.is_static())
    {
        let names: Vec<String> = c.timelines().keys().map(|t| t.to_string()).collect();
        assert_eq!(names, [timeline::EPISODE]);
    }
}

#[test]
fn an_unfinished_recording_never_appears_under_its_final_name() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("crash.rrd");
    {
        let mut recorder = Recorder::open(
            Sink::File(path.clone()),
            Scene::kinematic(),
            RecordOptions::default(),
        )
        .unwrap();
        recorder.record_episode(0, &eq1_episode(), None).unwrap();
        // Dropped without `finish`, as on an error or a panic.
    }
    assert!(!path.exists());
    assert!(partial_path(&path).exists());
}

#[test]
fn episodes_are_laid_end_to_end_on_sim_time() {
    let r = eq1_episode();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("two.rrd");
    let mut recorder = Recorder::open(
        Sink::File(path.clone()),
        Scene::kinematic(),
        RecordOptions::default(),
    )
    .unwrap();
    recorder.record_episode(0, &r, None).unwrap();
    recorder.record_episode(1, &r, None).unwrap();
    assert_eq!(recorder.episodes_recorded(), 2);
    recorder.finish().unwrap();
    let chunks = recording_chunks(&path);
    let entities = by_entity(&chunks);
    let force = &entities[entity::FORCE];
    assert_eq!(temporal_rows(force), 2 * r.steps.len());
    let sim_time = rerun::time::TimelineName::from_static_str(timeline::SIM_TIME);
    let mut ends: Vec<i64> = force
        .iter()
        .filter(|c| !c.is_static())
        .map(|c| {
            c.timelines()[&sim_time]
                .times_raw()
                .iter()
                .copied()
                .max()
                .unwrap()
        })
        .collect();
    ends.sort_unstable();
    let duration_ns = (r.steps.last().unwrap().t_s * 1e9).round() as i64;
    assert!((ends[0] - duration_ns).abs() <= 1);
    assert!((ends[1] - 2 * duration_ns).abs() <= 1);
}
