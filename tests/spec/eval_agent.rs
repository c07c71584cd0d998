//! `eval --agent DIR` evaluates the task the agent was trained on.

use crate::common;
use common::neuroretract;

#[test]
fn an_agent_is_evaluated_on_its_own_task_with_no_flag_but_agent() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("paper");
    let (code, _, err) = neuroretract(&[
        "train",
        "--preset",
        "paper",
        "--seed",
        "0",
        // Seed 0's first successful greedy evaluation is at episode 1939
        // here; 2500 leaves some room for another CPU's training path.
        "--max-episodes",
        "2500",
        "--out",
        run.to_str().unwrap(),
        "--record",
        dir.path().join("r.rrd").to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    let trained_j = summary["eval"]["J"].as_f64().expect("an evaluation");
    let (code, out, err) = neuroretract(&["eval", "--agent", run.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let j = v["J"].as_f64().unwrap();
    println!("paper agent: summary J {trained_j:e}, eval J {j:e}");
    assert_eq!(
        j, trained_j,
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
