//! `eval --agent DIR` evaluates the task the agent was trained on.

use crate::common;
use ::neuroretract::agent::checkpoint::load_actor;
use ::neuroretract::agent::Policy;
use ::neuroretract::config::Config;
use ::neuroretract::control::rollout;
use ::neuroretract::env::KinematicEnv;
use ::neuroretract::task::Preset;
use common::neuroretract;

#[test]
fn an_agent_is_evaluated_on_its_own_task_with_no_flag_but_agent() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("paper");
    // A short training: the agent need not succeed, only be evaluated on
    // the paper task (its action range and tissue table), as the library
    // evaluates it there.
    let (code, _, err) = neuroretract(&[
        "train",
        "--preset",
        "paper",
        "--seed",
        "0",
        "--max-episodes",
        "20",
        "--out",
        run.to_str().unwrap(),
        "--record",
        dir.path().join("r.rrd").to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let config = Config::preset(Preset::Paper);
    let mut env = KinematicEnv::new(config.task.clone(), config.tissue.build().unwrap());
    let actor = load_actor(&run.join("agent.safetensors")).unwrap();
    let library_j = rollout(&mut env, &mut Policy::new(actor, &config.task), 0).j;
    let (code, out, err) = neuroretract(&["eval", "--agent", run.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let j = v["J"].as_f64().unwrap();
    assert_eq!(
        j, library_j,
        "the paper task, its action range and tissue table"
    );
    // Its own task differs from the default: the ratio against Eq. 1 is not 1.
    assert_ne!(v["J_ratio"].as_f64().unwrap(), 1.0);
    // An explicit, different preset is refused, naming the run's.
    let (code, _, err) = neuroretract(&[
        "eval",
        "--agent",
        run.to_str().unwrap(),
        "--preset",
        "variational",
    ]);
    assert_eq!(code, 2);
    assert!(err.contains("--preset") && err.contains("paper"), "{err}");
    // --agent with another controller is refused rather than ignored.
    let (code, _, err) = neuroretract(&[
        "eval",
        "--agent",
        run.to_str().unwrap(),
        "--controller",
        "eq1",
    ]);
    assert_eq!(code, 2);
    assert!(err.contains("--agent"), "{err}");
}
