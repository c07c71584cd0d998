//! Every `[train]` setting is validated before a run starts: a bad value
//! exits 2 naming its key, and no run folder is written.

use crate::common;
use common::neuroretract;
use neuroretract::task::Preset;
use neuroretract::train::TrainConfig;

#[test]
fn every_preset_trains_with_valid_settings() {
    for p in Preset::ALL {
        TrainConfig::preset(p).validate().unwrap();
        // A training episode is the whole task episode: a cap below the
        // task's horizon would cut every episode short (the surgery
        // preset's 3600 steps once ran under the clinical 2400).
        let horizon = neuroretract::task::Task::preset(p).horizon_steps;
        let cap = TrainConfig::preset(p).max_steps_per_episode;
        assert!(
            cap >= horizon,
            "{p:?}: {cap} steps of a {horizon}-step episode"
        );
    }
}

#[test]
fn bad_train_values_exit_2_naming_the_key_and_write_nothing() {
    let cases: &[(&str, &str)] = &[
        (
            "agent.target_noise_clip = -0.5",
            "train.agent.target_noise_clip",
        ),
        ("agent.target_noise = nan", "train.agent.target_noise"),
        (
            "agent.batch_size = 200\nreplay_capacity = 100",
            "train.agent.batch_size",
        ),
        ("agent.batch_size = 0", "train.agent.batch_size"),
        ("replay_capacity = 0", "train.replay_capacity"),
        ("agent.gamma = 1.5", "train.agent.gamma"),
        ("agent.gamma = 0.0", "train.agent.gamma"),
        ("agent.tau = 0.0", "train.agent.tau"),
        ("agent.tau = 1.5", "train.agent.tau"),
        ("agent.actor_adam.lr = 0.0", "train.agent.actor_adam.lr"),
        ("agent.critic_adam.lr = -1e-3", "train.agent.critic_adam.lr"),
        (
            "agent.critic_adam.beta1 = 1.0",
            "train.agent.critic_adam.beta1",
        ),
        ("agent.actor_adam.eps = 0.0", "train.agent.actor_adam.eps"),
        ("agent.policy_delay = 0", "train.agent.policy_delay"),
        ("agent.actor.hidden = [32, 0]", "train.agent.actor.hidden"),
        ("agent.critic.hidden = 0", "train.agent.critic.hidden"),
        ("updates_per_step = 0", "train.updates_per_step"),
        ("max_steps_per_episode = 0", "train.max_steps_per_episode"),
        ("score_window = 0", "train.score_window"),
        ("eval_seeds = 0", "train.eval_seeds"),
        ("eval_targets_m = [0.01, -0.005]", "train.eval_targets_m"),
        ("noise.sigma = -0.1", "train.noise.sigma"),
        ("noise.theta = inf", "train.noise.theta"),
        ("noise.mean = nan", "train.noise.mean"),
        ("stop_eval_j_ratio = nan", "train.stop_eval_j_ratio"),
        (
            "perfusion_penalty.weight_s_per_s = -1.0",
            "train.perfusion_penalty.weight_s_per_s",
        ),
        ("n_step = 0", "train.n_step"),
        ("episode_seeds = 0", "train.episode_seeds"),
        ("episode_seeds = 1000001", "train.episode_seeds"),
        (
            "agent.init_output_scale = 1.5",
            "train.agent.init_output_scale",
        ),
        ("n_step = 100000", "train.n_step"),
        ("reward_scale = 0.0", "train.reward_scale"),
        (
            "perfusion_penalty.grace_s = inf",
            "train.perfusion_penalty.grace_s",
        ),
    ];
    let dir = tempfile::tempdir().unwrap();
    for (k, (body, key)) in cases.iter().enumerate() {
        let cfg = dir.path().join(format!("bad{k}.toml"));
        std::fs::write(&cfg, format!("preset = \"variational\"\n[train]\n{body}\n")).unwrap();
        let out = dir.path().join(format!("run{k}"));
        let (code, _, err) = neuroretract(&[
            "train",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(code, 2, "{body}: exit {code}, {err}");
        assert!(err.contains(key), "{body}: {err}");
        assert!(!out.exists(), "{body}: a run folder was written");
    }
}
