//! The learner with the blade's tilt as its second action: DDPG on the
//! clinical task whose fold is inclined 3 deg against the square blade
//! (hidden; the observation carries the tilt and the end rows' imbalance),
//! the harm scored on the worst 4 mm cell. Trained briefly, it turns the
//! blade the way the incline asks and scores near the hold that is told
//! the incline; an agent of two actions is refused by a task without the
//! tilt.

use crate::common;

use neuroretract::agent::{checkpoint, Policy};
use neuroretract::config::Config;
use neuroretract::control::{rollout, Controller, TiltEvener};
use neuroretract::env::{Env, KinematicEnv, Obs};
use neuroretract::task::{Preset, Task, TiltSpec};
use neuroretract::train::{train, Quiet, TrainConfig};

const TILT_MAX_RAD: f64 = 0.087_266_462_599_716_48;
const INCLINE_DEG: f64 = 3.0;

fn task() -> Config {
    let mut c = Config::preset(Preset::Clinical);
    if let Some(cl) = &mut c.task.clinical {
        cl.harm_cell_m = Some(4e-3);
    }
    c.task.tilt = Some(TiltSpec {
        surface_incline_rad: Some(INCLINE_DEG.to_radians()),
        ..TiltSpec::new(TILT_MAX_RAD)
    });
    c.validate().unwrap();
    c
}

/// A constant position action of the learner's map (the window's lower
/// edge at 0.5), the blade square.
struct Hold(Task, f64);

impl Controller for Hold {
    fn act(&mut self, obs: &Obs) -> f64 {
        self.0.speed_of_action(self.1, obs.x_m, obs.x_d_m)
    }
}

#[test]
fn the_learner_turns_the_blade_to_the_incline_it_reads() {
    let c = task();
    let mut env = KinematicEnv::new(c.task.clone(), c.tissue.build().unwrap());
    assert_eq!(env.task().action_dim(), 2);
    let incline = INCLINE_DEG.to_radians();
    let square = rollout(&mut env, &mut Hold(c.task.clone(), 0.5), 0);
    let oracle = rollout(
        &mut env,
        &mut TiltEvener::holding(Hold(c.task.clone(), 0.5), -incline, &c.task),
        0,
    );

    let cfg = TrainConfig {
        max_episodes: 60,
        ..TrainConfig::preset(Preset::Clinical)
    };
    let out = train(&mut env, &cfg, 0, None, &mut Quiet);
    let agent = out.kept();
    assert_eq!(agent.act_dim(), 2);
    let mut policy = Policy::of(agent, &c.task);
    let r = rollout(&mut env, &mut policy, 0);
    let tilt_end = r.steps.last().unwrap().tilt_rad;
    assert!(r.success && r.limit_breaches == 0);
    // Measured (seed 0, 60 episodes): the agent ends at -5.00 deg (the
    // bound: the right way, 2 deg past the incline), J 683.7 s against the
    // told hold's 598.5 (1.14x) and the square hold's 2041.8 (0.33x).
    assert!(
        tilt_end < -1.5f64.to_radians(),
        "tilt at the end {:.2} deg, the incline {INCLINE_DEG} deg",
        tilt_end.to_degrees()
    );
    assert!(
        r.j < 0.4 * square.j,
        "agent J {:.1} against the square hold's {:.1}",
        r.j,
        square.j
    );
    assert!(
        r.j < 1.2 * oracle.j,
        "agent J {:.1} against the told hold's {:.1}",
        r.j,
        oracle.j
    );
}

#[test]
fn an_agent_of_two_actions_is_refused_where_there_is_no_tilt() {
    let c = task();
    let env = KinematicEnv::new(c.task.clone(), c.tissue.build().unwrap());
    let cfg = TrainConfig::preset(Preset::Clinical);
    let agent = neuroretract::train::TrainState::new(
        cfg.agent.history.input_dim_with(env.obs_dim(), 2),
        2,
        &cfg,
        0,
        None,
    )
    .agent;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("agent.safetensors");
    checkpoint::save(&agent, &path).unwrap();
    let actor = checkpoint::load_actor(&path).unwrap();
    assert_eq!(actor.act_dim(), 2);
    assert_eq!(actor.params, agent.actor.params);
    // Its task takes it; the same features without the tilt control do not.
    assert!(Policy::with_history(actor.clone(), &c.task, Default::default()).is_ok());
    let mut other = c.task.clone();
    other.tilt = None;
    let err = Policy::with_history(actor, &other, Default::default())
        .expect_err("refused")
        .to_string();
    assert!(err.contains("task.tilt.max_rad"), "{err}");
    // A one-action agent's file does not load into a two-action agent.
    let one = neuroretract::agent::Ddpg::new(
        env.obs_dim(),
        cfg.agent.clone(),
        &mut <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0),
    );
    let one_path = dir.path().join("one.safetensors");
    checkpoint::save(&one, &one_path).unwrap();
    let mut two = agent.clone();
    let err = checkpoint::load_into(&mut two, &one_path)
        .unwrap_err()
        .to_string();
    assert!(err.contains("act_dim"), "{err}");
}

#[test]
fn a_hostile_action_width_is_refused_never_a_panic() {
    let c = task();
    let env = KinematicEnv::new(c.task.clone(), c.tissue.build().unwrap());
    let cfg = TrainConfig::preset(Preset::Clinical);
    let agent = neuroretract::train::TrainState::new(env.obs_dim(), 2, &cfg, 1, None).agent;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("agent.safetensors");
    checkpoint::save(&agent, &path).unwrap();
    let good = std::fs::read(&path).unwrap();
    let bad = dir.path().join("bad.safetensors");
    // Widths the loader must refuse by name, and the one-action width,
    // which the tensors' shapes then refuse.
    for value in ["", "0", "3", "-1", "x", "2.0", "18446744073709551617", "1"] {
        std::fs::write(
            &bad,
            common::edit_metadata(&good, |m| {
                m.insert("act_dim".into(), value.into());
            }),
        )
        .unwrap();
        let err = checkpoint::load_actor(&bad).expect_err(value).to_string();
        let named = if value == "1" { "act1" } else { "act_dim" };
        assert!(
            err.contains(named) && err.contains("bad.safetensors"),
            "{value}: {err}"
        );
    }
    // Without the key the file reads as one action, which its shapes refuse.
    std::fs::write(
        &bad,
        common::edit_metadata(&good, |m| {
            m.remove("act_dim");
        }),
    )
    .unwrap();
    assert!(checkpoint::load_actor(&bad).is_err());
    // Truncations and byte flips: an error or a loaded actor, never a panic.
    for k in 0..48 {
        let mut b = good[..good.len() * k / 48].to_vec();
        if k % 2 == 1 {
            b = good.clone();
            let at = (k * 7919) % b.len();
            b[at] ^= 0x5a;
        }
        std::fs::write(&bad, &b).unwrap();
        if let Ok(a) = checkpoint::load_actor(&bad) {
            assert!(a.act_dim() <= 2);
        }
    }
}
