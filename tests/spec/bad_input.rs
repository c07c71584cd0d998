//! Bad input at the command line, table-driven: a URDF, a checkpoint, an
//! output folder. Each case exits with code 2, names the file, field and
//! value, never panics, and leaves what was there untouched.

use crate::common;
use common::{assert_bad_input, neuroretract, write_file};
use std::path::Path;

use neuroretract::arm::DEFAULT_URDF;

fn s(v: &[&str]) -> Vec<String> {
    v.iter().map(|x| x.to_string()).collect()
}

#[test]
fn bad_urdf_files_are_named_with_the_link_or_joint() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let missing = d.join("missing.urdf").display().to_string();
    let malformed = write_file(
        d,
        "malformed.urdf",
        "<robot name=\"x\"><link name=\"a\"></robot>",
    );
    let no_blade = write_file(
        d,
        "no_blade.urdf",
        &DEFAULT_URDF.replace("\"blade\"", "\"spatula\""),
    );
    // The first moving link's mass set to zero.
    let i = DEFAULT_URDF.find("<link name=\"shoulder_link\">").unwrap();
    let j = i + DEFAULT_URDF[i..].find("<mass value=\"").unwrap() + "<mass value=\"".len();
    let k = j + DEFAULT_URDF[j..].find('"').unwrap();
    let massless = write_file(
        d,
        "massless.urdf",
        &format!("{}0{}", &DEFAULT_URDF[..j], &DEFAULT_URDF[k..]),
    );
    // The first joint's limits swapped.
    let i = DEFAULT_URDF.find("<limit ").unwrap();
    let end = i + DEFAULT_URDF[i..].find("/>").unwrap();
    let limit = &DEFAULT_URDF[i..end];
    let lower = attr(limit, "lower");
    let upper = attr(limit, "upper");
    let swapped = limit
        .replace(&format!("lower=\"{lower}\""), "lower=\"@U@\"")
        .replace(&format!("upper=\"{upper}\""), &format!("upper=\"{lower}\""))
        .replace("@U@", &upper);
    let inverted = write_file(
        d,
        "inverted.urdf",
        &format!("{}{}{}", &DEFAULT_URDF[..i], swapped, &DEFAULT_URDF[end..]),
    );
    let mut cases = Vec::new();
    for (file, needles) in [
        (missing.clone(), vec![missing.clone()]),
        (
            malformed.clone(),
            vec![malformed.clone(), "malformed".into()],
        ),
        (no_blade.clone(), vec![no_blade.clone(), "blade".into()]),
        (
            massless.clone(),
            vec![massless.clone(), "shoulder_link".into(), "mass".into()],
        ),
        (
            inverted.clone(),
            vec![inverted.clone(), "inverted limits".into(), upper.clone()],
        ),
    ] {
        cases.push((s(&["urdf-info", &file]), needles.clone()));
        cases.push((s(&["eval", "--env", "arm", "--urdf", &file]), needles));
    }
    assert_bad_input(&cases);
}

fn attr(tag: &str, name: &str) -> String {
    let key = format!("{name}=\"");
    let i = tag.find(&key).unwrap() + key.len();
    let j = i + tag[i..].find('"').unwrap();
    tag[i..j].to_string()
}

/// A one-episode run of `preset` into `out` (a valid checkpoint to spoil).
fn train_one_episode(preset: &str, out: &str) {
    let (code, _, err) = neuroretract(&[
        "train",
        "--preset",
        preset,
        "--max-episodes",
        "1",
        "--out",
        out,
    ]);
    assert_eq!(code, 0, "{err}");
}

#[test]
fn bad_checkpoints_and_output_folders_exit_2_and_change_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let run = d.join("run");
    let run_s = run.display().to_string();
    train_one_episode("variational", &run_s);
    let agent = run.join("agent.safetensors");
    let before = std::fs::read(&agent).unwrap();
    let summary_before = std::fs::read(run.join("summary.json")).unwrap();

    // A truncated copy, a file that is not safetensors at all, and a
    // checkpoint of another preset's architecture.
    let truncated = d.join("truncated.safetensors");
    std::fs::write(&truncated, &before[..before.len() / 2]).unwrap();
    let garbage = write_file(d, "garbage.safetensors", "not a checkpoint");
    let paper = d.join("paper");
    let paper_s = paper.display().to_string();
    train_one_episode("paper", &paper_s);
    let goal_cfg = write_file(d, "goal.toml", "preset = \"goal\"\n");
    // A file where the output folder should be.
    let a_file = write_file(d, "a_file", "");
    let truncated_s = truncated.display().to_string();
    let resumed_out = d.join("resumed").display().to_string();
    assert_bad_input(&[
        (
            s(&["eval", "--controller", "agent", "--agent", &truncated_s]),
            vec![truncated_s.clone()],
        ),
        (
            s(&["eval", "--controller", "agent", "--agent", &garbage]),
            vec![garbage.clone()],
        ),
        (s(&["eval", "--controller", "agent"]), s(&["--agent"])),
        (
            // A paper agent asked for another preset: refused, naming both.
            s(&[
                "eval",
                "--preset",
                "goal",
                "--controller",
                "agent",
                "--agent",
                &paper_s,
            ]),
            s(&["--preset", "goal", "paper"]),
        ),
        (
            // The paper actor sees 2 features; the goal task gives 3.
            s(&[
                "eval",
                "--config",
                &goal_cfg,
                "--controller",
                "agent",
                "--agent",
                &paper_s,
            ]),
            s(&["actor input", "2", "3"]),
        ),
        (
            // Resuming a variational run from the paper's networks.
            s(&[
                "train",
                "--preset",
                "variational",
                "--resume",
                &paper_s,
                "--out",
                &resumed_out,
            ]),
            s(&["paper", "agent.safetensors"]),
        ),
        (
            // An existing run is never overwritten without --force.
            s(&[
                "train",
                "--preset",
                "variational",
                "--max-episodes",
                "1",
                "--out",
                &run_s,
            ]),
            vec![run_s.clone(), "--force".into()],
        ),
        (
            s(&[
                "train",
                "--max-episodes",
                "1",
                "--out",
                &format!("{a_file}/run"),
            ]),
            vec![a_file.clone()],
        ),
    ]);
    assert_eq!(std::fs::read(&agent).unwrap(), before, "agent untouched");
    assert_eq!(
        std::fs::read(run.join("summary.json")).unwrap(),
        summary_before,
        "summary untouched"
    );
    assert!(
        !Path::new(&resumed_out).exists(),
        "a failed resume creates nothing"
    );
}
