//! The shield as a runtime filter on recorded streams (`neuroretract
//! replay`): a shielded episode replays with no change; a hostile
//! controller's raw commands replayed over its episode's measurements get
//! the in-loop shield's commands to the last bit; measurements over the
//! limit are never answered by an advance; bad files and options exit 2
//! naming them, and no damaged file panics the reader.

use std::collections::BTreeMap;
use std::path::Path;

use crate::common::{assert_bad_input, neuroretract};
use neuroretract::config::Config;
use neuroretract::control::{rollout, Controller, Rollout};
use neuroretract::env::{Env, Obs};
use neuroretract::record::{write_mcap, McapEpisode, McapLayout, DEFAULT_NAMESPACE};
use neuroretract::run::replay::{replay, ReplayReport, Request};
use neuroretract::task::Preset;

/// Commands three times the task's top speed, all the time.
struct Hostile(f64);

impl Controller for Hostile {
    fn act(&mut self, _: &Obs) -> f64 {
        self.0
    }
}

fn hostile_episode(preset: Preset, seed: u64) -> (Config, Rollout) {
    let config = Config::preset(preset);
    // As `eval` builds it: the sensors' noise and drift of the preset.
    let mut env = neuroretract::env::build::kinematic(&config).unwrap();
    let v = 3.0 * config.task.v_max_m_s;
    (config.clone(), rollout(&mut env, &mut Hostile(v), seed))
}

fn write(path: &Path, rollout: &Rollout, preset: Preset) {
    let meta: BTreeMap<String, String> = [("preset".to_string(), preset.name().to_string())]
        .into_iter()
        .collect();
    let episodes = [McapEpisode::new(DEFAULT_NAMESPACE, rollout, None)];
    write_mcap(path, true, &episodes, &McapLayout::kinematic(), &meta).unwrap();
}

fn replayed(path: &Path) -> ReplayReport {
    replay(&Request::new(path), true).unwrap()
}

#[test]
fn a_shielded_eval_episode_replays_with_no_change_to_the_last_bit() {
    let dir = tempfile::tempdir().unwrap();
    for (preset, controller) in [
        ("variational", "eq1"),
        ("goal", "constant"),
        ("clinical", "constant"),
        // Sensor noise and drift: every command still replays to the bit.
        ("surgery", "mpc"),
    ] {
        let path = dir.path().join(format!("{preset}.mcap"));
        let p = path.display().to_string();
        let (code, out, err) = neuroretract(&[
            "eval",
            "--preset",
            preset,
            "--controller",
            controller,
            "--episodes",
            "2",
            // The replay reads the commands, not the reference optimum
            // (the clinical search alone is most of this test's time).
            "--no-optimum",
            "--json",
            "--mcap",
            &p,
        ]);
        assert_eq!(code, 0, "{err}");
        assert!(out.contains("J_mean"), "{out}");
        let r = replayed(&path);
        for e in &r.episodes {
            for (k, s) in e.trace.iter().enumerate() {
                assert_eq!(
                    s.filtered_m_s.to_bits(),
                    s.recorded_m_s.to_bits(),
                    "{preset} episode {} step {k}",
                    e.index
                );
            }
        }
        assert_eq!(r.task_from, "file config", "{preset}");
        assert_eq!(r.episodes.len(), 2, "{preset}");
        assert_eq!(r.interventions, 0, "{preset}: {:?}", r.episodes);
        assert!(r.episodes.iter().all(|e| e.steps > 0), "{preset}");
        assert!(r.episodes.iter().all(|e| e.stale_steps == 0), "{preset}");
        assert_eq!(r.episodes[1].seed, 1);
        // The Eq. 1 comparison episodes replay unchanged too.
        let (code, out, err) = neuroretract(&["replay", &p, "--ns", "/neuroretract/eq1", "--json"]);
        assert_eq!(code, 0, "{err}");
        let eq1: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
        assert_eq!(eq1["interventions"], 0, "{preset}");
        assert_eq!(eq1["episodes"].as_array().unwrap().len(), 2);
    }
}

#[test]
fn a_hostile_controllers_raw_commands_get_the_in_loop_shields_commands_exactly() {
    let dir = tempfile::tempdir().unwrap();
    for (preset, seed) in [
        (Preset::Variational, 0),
        (Preset::Goal, 3),
        (Preset::Clinical, 0),
        // Noisy and drifting sensors: the replay sees what the loop's
        // shield saw (`measured_*` carry the sensed values).
        (Preset::Robust, 1),
        (Preset::ClinicalRobust, 0),
        (Preset::Surgery, 0),
    ] {
        let (config, shielded) = hostile_episode(preset, seed);
        assert!(
            shielded.interventions > 0,
            "{preset:?}: the shield never stepped in"
        );
        // The log as an unshielded robot would have written it: the same
        // measurements, the controller's raw command.
        let mut raw = shielded.clone();
        let v = 3.0 * config.task.v_max_m_s;
        raw.steps.iter_mut().for_each(|s| s.v_cmd_m_s = v);
        let path = dir.path().join("raw.mcap");
        write(&path, &raw, preset);
        let r = replay(
            &Request {
                config: Some(config.clone()),
                ..Request::new(&path)
            },
            true,
        )
        .unwrap();
        let e = &r.episodes[0];
        assert_eq!(e.steps, shielded.steps.len());
        for (k, (s, t)) in shielded.steps.iter().zip(&e.trace).enumerate() {
            assert_eq!(
                t.filtered_m_s.to_bits(),
                s.v_cmd_m_s.to_bits(),
                "{preset:?} step {k}: replay {} against the loop's {}",
                t.filtered_m_s,
                s.v_cmd_m_s
            );
        }
        // Every step changes 3 v_max; the in-loop count is the same steps.
        assert_eq!(e.interventions, e.steps, "{preset:?}");
        assert!(e.by_kind.contains_key("over_speed") || e.by_kind.contains_key("pressure"));
    }
}

#[test]
fn over_the_limit_the_replayed_shield_never_advances() {
    // The fold was stiffer than the task says: the same episode's forces
    // scaled up, so its measurements cross the pressure limit.
    let dir = tempfile::tempdir().unwrap();
    let (config, shielded) = hostile_episode(Preset::Clinical, 0);
    let limit = config.task.pressure_limit_pa;
    let mut checked = 0;
    for scale in [1.5, 2.0, 4.0, 10.0] {
        let mut stiff = shielded.clone();
        stiff
            .steps
            .iter_mut()
            .for_each(|s| s.sensed_force_n *= scale);
        let path = dir.path().join(format!("stiff{scale}.mcap"));
        write(&path, &stiff, Preset::Clinical);
        let r = replayed(&path);
        let trace = &r.episodes[0].trace;
        for k in 1..trace.len() {
            assert!(trace[k].filtered_m_s.is_finite());
            if trace[k - 1].pressure_pa > limit {
                checked += 1;
                assert!(
                    trace[k].filtered_m_s <= 0.0,
                    "scale {scale}, step {k}: {} Pa over {limit} Pa answered by {} m/s",
                    trace[k - 1].pressure_pa,
                    trace[k].filtered_m_s
                );
            }
        }
    }
    assert!(checked > 10, "only {checked} steps over the limit");
}

#[test]
fn bad_files_and_options_exit_2_naming_them() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("good.mcap");
    let g = good.display().to_string();
    let (code, _, err) = neuroretract(&["eval", "--mcap", &g]);
    assert_eq!(code, 0, "{err}");
    let text = dir.path().join("text.mcap");
    std::fs::write(&text, "not an mcap file").unwrap();
    let t = text.display().to_string();
    let cut = dir.path().join("cut.mcap");
    let bytes = std::fs::read(&good).unwrap();
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let c = cut.display().to_string();
    // A file with no task in its metadata.
    let bare = dir.path().join("bare.mcap");
    let (_, r) = hostile_episode(Preset::Variational, 0);
    let episodes = [McapEpisode::new(DEFAULT_NAMESPACE, &r, None)];
    write_mcap(
        &bare,
        false,
        &episodes,
        &McapLayout::kinematic(),
        &BTreeMap::new(),
    )
    .unwrap();
    let b = bare.display().to_string();
    let missing = dir.path().join("missing.mcap").display().to_string();
    assert_bad_input(&[
        (
            vec!["replay", t.as_str()],
            vec![t.as_str(), "not a readable MCAP file"],
        ),
        (vec!["replay", c.as_str()], vec![c.as_str()]),
        (vec!["replay", missing.as_str()], vec![missing.as_str()]),
        (
            vec!["replay", g.as_str(), "--ns", "/robot"],
            vec!["/robot/servo_cv", "--ns"],
        ),
        (
            vec!["replay", g.as_str(), "--ns", "robot"],
            vec!["--ns", "robot"],
        ),
        (vec!["replay", b.as_str()], vec![b.as_str(), "--preset"]),
    ]);
    // With the task named, the bare file replays.
    let (code, out, err) = neuroretract(&["replay", &b, "--preset", "variational"]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("would have changed"), "{out}");
}

#[test]
fn no_damaged_file_panics_the_reader() {
    let dir = tempfile::tempdir().unwrap();
    let (_, r) = hostile_episode(Preset::Variational, 0);
    let good = dir.path().join("good.mcap");
    write(&good, &r, Preset::Variational);
    let bytes = std::fs::read(&good).unwrap();
    let path = dir.path().join("bad.mcap");
    // A fixed pseudo-random sequence of flips and cuts (xorshift).
    let mut s: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut next = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        s
    };
    let (mut ok, mut refused) = (0, 0);
    for round in 0..300 {
        let mut b = bytes.clone();
        for _ in 0..1 + next() % 4 {
            let i = (next() % b.len() as u64) as usize;
            b[i] ^= 1 << (next() % 8);
        }
        if round % 5 == 0 {
            b.truncate((next() % b.len() as u64) as usize);
        }
        std::fs::write(&path, &b).unwrap();
        let got = std::panic::catch_unwind(|| replay(&Request::new(&path), false));
        match got.unwrap_or_else(|_| panic!("round {round}: the reader panicked")) {
            Ok(_) => ok += 1,
            Err(e) => {
                assert!(e.to_string().contains("bad.mcap"), "round {round}: {e}");
                refused += 1;
            }
        }
    }
    assert!(refused > 50, "{refused} refused, {ok} read");
}

/// The MPC yardstick as `bench` builds it, logging its stiffness estimate
/// at every command.
struct LoggedMpc {
    room: neuroretract::surgery::OperatingRoom<neuroretract::surgery::rules::Mpc>,
    estimates: Vec<f64>,
}

impl Controller for LoggedMpc {
    fn reset(&mut self) {
        self.room.reset();
        self.estimates.clear();
    }

    fn act(&mut self, obs: &Obs) -> f64 {
        let v = self.room.act(obs);
        self.estimates.push(self.room.inner.estimate);
        v
    }
}

#[test]
fn the_mpc_replayed_on_its_own_surgery_episode_gives_its_commands_and_estimates_to_the_bit() {
    use neuroretract::bench::{Suite, Yardsticks};
    use neuroretract::env::EnvKind;
    let config = Config::preset(Preset::Surgery);
    let params = Yardsticks::load_for(Suite::Surgery, EnvKind::Kinematic)
        .unwrap()
        .params;
    let mut env = neuroretract::env::build::kinematic(&config).unwrap();
    let mpc = neuroretract::surgery::rules::Mpc::new(
        env.core().nominal_tissue().clone(),
        params.mpc_hold_offset_m.unwrap(),
        params.mpc_rpp_margin_mmhg.unwrap(),
    );
    let mut logged = LoggedMpc {
        room: neuroretract::surgery::OperatingRoom::new(mpc, &env),
        estimates: Vec::new(),
    };
    let seed = 4;
    let r = rollout(&mut env, &mut logged, seed);
    let n = r.steps.len();
    assert_eq!(n, config.task.horizon_steps);
    // A hold at 6 mm on the same patient: not the MPC's episode.
    let mut hold = neuroretract::surgery::OperatingRoom::new(
        neuroretract::surgery::rules::ConstantPosition(6e-3),
        &env,
    );
    let h = rollout(&mut env, &mut hold, seed);
    let dir = tempfile::tempdir().unwrap();
    let meta: BTreeMap<String, String> = [
        ("preset".to_string(), "surgery".to_string()),
        ("seed".to_string(), seed.to_string()),
    ]
    .into_iter()
    .collect();
    let mut reports = Vec::new();
    for (name, episode) in [("mpc", &r), ("hold", &h)] {
        let path = dir.path().join(format!("{name}.mcap"));
        let episodes = [McapEpisode::new(DEFAULT_NAMESPACE, episode, None)];
        write_mcap(&path, false, &episodes, &McapLayout::kinematic(), &meta).unwrap();
        let report = replayed(&path);
        assert!(report.mpc_absent.is_none(), "{:?}", report.mpc_absent);
        assert!(report
            .mpc_yardsticks
            .as_deref()
            .unwrap()
            .ends_with("surgery.json"));
        reports.push(report);
    }
    let e = &reports[0].episodes[0];
    assert_eq!(e.seed, seed);
    assert_eq!(e.trace.len(), n);
    for (k, (s, t)) in r.steps.iter().zip(&e.trace).enumerate() {
        assert_eq!(
            t.mpc_filtered_m_s.unwrap().to_bits(),
            s.v_cmd_m_s.to_bits(),
            "step {k}: replayed MPC {:?} against the loop's {}",
            t.mpc_filtered_m_s,
            s.v_cmd_m_s
        );
        assert_eq!(
            t.mpc_stiffness_scale.unwrap().to_bits(),
            logged.estimates[k].to_bits(),
            "step {k}: estimate"
        );
    }
    let m = e.mpc.as_ref().unwrap();
    assert_eq!((m.same_as_recorded, m.largest_difference_m_s), (n, 0.0));
    // The estimate moved off the nominal tissue (the patient is not it).
    assert!((m.final_stiffness_scale - 1.0).abs() > 0.05, "{m:?}");
    // On the hold's episode the MPC would have commanded otherwise.
    let m = reports[1].episodes[0].mpc.as_ref().unwrap();
    assert!(m.same_as_recorded < n / 2, "{m:?}");
    assert!(m.largest_difference_m_s > 1e-5, "{m:?}");
    // Off the surgery task, or without the room's signals, it does not run.
    let robust = dir.path().join("robust.mcap");
    let (_, q) = hostile_episode(Preset::Robust, 0);
    write(&robust, &q, Preset::Robust);
    let report = replayed(&robust);
    assert!(report.episodes[0].mpc.is_none());
    assert_eq!(report.mpc_absent.as_deref(), Some("not a surgery task"));
}
