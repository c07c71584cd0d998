//! The CRTK interface over ROS 2 (the `crtk` feature): `crtk client`
//! against `crtk device`, two processes talking DDS.
//!
//! Every DDS participant runs inside a network namespace each test makes
//! (`unshare -rn`, only `lo` up, multicast routed to it): no traffic leaves
//! the machine. Each run is bounded by `timeout` and by the commands' own
//! `--timeout-s`.

use std::process::Command;

use neuroretract::config::Config;
use neuroretract::crtk::guarded_rollout;
use neuroretract::env::EnvKind;
use neuroretract::run::eval::{build_controller, ControllerKind, Request};
use neuroretract::task::Preset;
use serde_json::Value;

/// The longest any one scenario may take, s (`timeout` kills it after).
const SCENARIO_LIMIT_S: u32 = 240;

/// The `neuroretract` binary.
fn bin() -> String {
    env!("CARGO_BIN_EXE_neuroretract").to_string()
}

/// What a scenario left: each process's exit code, stdout and stderr, by
/// the name it was given.
struct Scenario {
    dir: tempfile::TempDir,
}

impl Scenario {
    fn code(&self, name: &str) -> i32 {
        std::fs::read_to_string(self.dir.path().join(format!("{name}.code")))
            .ok()
            .and_then(|s| s.trim().parse().ok())
            .unwrap_or(-1)
    }

    fn err(&self, name: &str) -> String {
        std::fs::read_to_string(self.dir.path().join(format!("{name}.err"))).unwrap_or_default()
    }

    /// The process's report (its stdout's one JSON line).
    fn report(&self, name: &str) -> Value {
        let out = std::fs::read_to_string(self.dir.path().join(format!("{name}.out")))
            .unwrap_or_default();
        serde_json::from_str(out.trim()).unwrap_or_else(|e| {
            panic!(
                "{name}: no JSON report ({e}): stdout `{out}`, stderr `{}`",
                self.err(name)
            )
        })
    }
}

/// Run `script` (sh, with `$NR` the binary, `$PROBE` this test binary, the
/// working folder the scenario's) inside a new network namespace with
/// only the loopback up. A process started with `run NAME CMD...` leaves
/// `NAME.out`, `NAME.err` and `NAME.code`.
fn in_netns(script: &str) -> Scenario {
    let dir = tempfile::tempdir().unwrap();
    let prelude = "set -u; ip link set lo up && ip link set lo multicast on && \
                   ip route add 224.0.0.0/4 dev lo || exit 97; \
                   run() { n=$1; shift; \"$@\" > $n.out 2> $n.err; echo $? > $n.code; }; ";
    let status = Command::new("timeout")
        .arg(SCENARIO_LIMIT_S.to_string())
        .args(["unshare", "-rn", "sh", "-c"])
        .arg(format!("{prelude}{script}"))
        .current_dir(dir.path())
        .env("NR", bin())
        .env("PROBE", std::env::current_exe().unwrap())
        .env("NR_ROOT", env!("CARGO_MANIFEST_DIR"))
        .status()
        .expect("timeout and unshare run");
    assert_ne!(
        status.code(),
        Some(97),
        "the network namespace could not be set up"
    );
    assert_ne!(
        status.code(),
        Some(124),
        "the scenario ran past {SCENARIO_LIMIT_S} s"
    );
    Scenario { dir }
}

/// `J` and the peak pressure (Pa) of the in-process episode of
/// `controller` with the client's shield in front of it (what the client
/// runs), and of the bare one.
/// The kinematic environment of `preset` and `controller` as `eval`
/// builds them (the device's and the client's defaults).
fn env_and_controller(
    preset: Preset,
    controller: ControllerKind,
    seed: u64,
) -> (
    Box<dyn neuroretract::env::Env>,
    Box<dyn neuroretract::control::Controller>,
) {
    let config = Config::preset(preset);
    let request = Request {
        controller,
        env: EnvKind::Kinematic,
        speed_m_s: None,
        agent: None,
        urdf: None,
        seed,
        episodes: 1,
        randomize: false,
        dp_gap: false,
        tilt_gain: None,
        clinical_optimum: false,
        film: false,
    };
    let suite = neuroretract::bench::suite_of(&config);
    let env = EnvKind::Kinematic.build(&config, None).unwrap().boxed();
    let c = build_controller(&request, &config, suite, env.as_ref()).unwrap();
    (env, c)
}

fn in_process(preset: Preset, controller: ControllerKind, seed: u64) -> [(f64, f64); 2] {
    let (mut env, mut c) = env_and_controller(preset, controller, seed);
    let guarded = guarded_rollout(env.as_mut(), c.as_mut(), seed);
    let bare = neuroretract::control::rollout(env.as_mut(), &mut c, seed);
    [
        (guarded.j, guarded.peak_pressure_pa),
        (bare.j, bare.peak_pressure_pa),
    ]
}

fn j_of(device: &Value) -> f64 {
    device["episodes"][0]["J"]
        .as_f64()
        .unwrap_or_else(|| panic!("no J in {device}"))
}

#[test]
fn a_lock_stepped_eq1_episode_over_dds_is_the_in_process_one_to_the_bit() {
    let s = in_netns(
        "run device $NR crtk device --ns retractor --timeout-s 20 & \
         run client $NR crtk client --ns retractor --controller eq1 --timeout-s 20; wait",
    );
    assert_eq!(s.code("device"), 0, "device: {}", s.err("device"));
    assert_eq!(s.code("client"), 0, "client: {}", s.err("client"));
    let device = s.report("device");
    let client = s.report("client");
    let [(guarded, _), (bare, _)] = in_process(Preset::Variational, ControllerKind::Eq1, 0);
    let j = j_of(&device);
    assert_eq!(
        j.to_bits(),
        guarded.to_bits(),
        "J over DDS {j}, in process {guarded}"
    );
    // Eq. 1 never asks for more than the shield allows on this task: the
    // client's shield changes nothing, and the bare episode is the same.
    assert_eq!(j.to_bits(), bare.to_bits(), "J over DDS {j}, bare {bare}");
    let steps = device["episodes"][0]["steps"].as_u64().unwrap();
    assert_eq!(client["episodes"][0]["commands"].as_u64(), Some(steps));
    assert_eq!(client["episodes"][0]["ended"], true);
    assert_eq!(client["device_state"], "DISABLED");
}

#[test]
fn a_lock_stepped_mpc_surgery_patient_over_dds_is_the_in_process_one_to_the_bit() {
    let seed = 1_000_000_u64;
    let s = in_netns(&format!(
        "run device $NR crtk device --ns or1 --preset surgery --seed {seed} --timeout-s 30 & \
         run client $NR crtk client --ns or1 --preset surgery --seed {seed} --controller mpc \
         --timeout-s 30; wait"
    ));
    assert_eq!(s.code("device"), 0, "device: {}", s.err("device"));
    assert_eq!(s.code("client"), 0, "client: {}", s.err("client"));
    let [(guarded, guarded_peak), (bare, bare_peak)] =
        in_process(Preset::Surgery, ControllerKind::Mpc, seed);
    let device = s.report("device");
    let j = j_of(&device);
    assert_eq!(
        j.to_bits(),
        guarded.to_bits(),
        "J over DDS {j}, in process {guarded}"
    );
    // J (the lost time, s) is coarse; the episode's peak pressure is not.
    let peak = device["episodes"][0]["peak_pressure_pa"].as_f64().unwrap();
    assert_eq!(
        peak.to_bits(),
        guarded_peak.to_bits(),
        "{peak} Pa against {guarded_peak} Pa"
    );
    // The client's shield steps in where the environment's would have: the
    // bare in-process episode is the same.
    assert_eq!(
        (j.to_bits(), peak.to_bits()),
        (bare.to_bits(), bare_peak.to_bits())
    );
    let client = s.report("client");
    assert!(client["episodes"][0]["interventions"].as_u64().unwrap() > 0);
    assert_eq!(device["episodes"][0]["interventions"].as_u64(), Some(0));
}

#[test]
fn the_clients_shield_holds_the_pressure_limit_against_a_hostile_controller() {
    // Full speed (the task's v_max) towards a target past a pressure limit
    // of 500 Pa: the controller asks for more than the limit allows.
    let s = in_netns(
        "printf '[task]\\npressure_limit_pa = 500.0\\n' > limit.toml; \
         run device $NR crtk device --ns hostile --config limit.toml --x-desired 0.018 \
         --timeout-s 20 & \
         run client $NR crtk client --ns hostile --config limit.toml --x-desired 0.018 \
         --controller constant --timeout-s 20; wait",
    );
    assert_eq!(s.code("device"), 0, "device: {}", s.err("device"));
    assert_eq!(s.code("client"), 0, "client: {}", s.err("client"));
    let device = s.report("device");
    let client = s.report("client");
    let e = &device["episodes"][0];
    let peak = e["peak_pressure_pa"].as_f64().unwrap();
    let limit = e["pressure_limit_pa"].as_f64().unwrap();
    assert!(
        peak <= limit * (1.0 + 1e-9),
        "peak {peak} Pa over the limit {limit} Pa"
    );
    assert!(
        peak > 0.9 * limit,
        "peak {peak} Pa: the controller never pressed"
    );
    assert_eq!(e["limit_breaches"].as_u64(), Some(0));
    // The client's shield did the work: the device's own had nothing to do.
    let by_client = client["episodes"][0]["interventions"].as_u64().unwrap();
    assert!(by_client > 0, "the client's shield never acted: {client}");
    assert_eq!(e["interventions"].as_u64(), Some(0), "{device}");
}

#[test]
fn the_watchdog_stops_the_blade_within_one_control_period_of_silence() {
    // Free-running at 50 Hz; the client is killed after 1.5 s of a 4 s
    // episode. The device then stops the blade and ends after 2 s.
    let s = in_netns(
        "run device $NR crtk device --ns wd --clock free --timeout-s 2 & \
         $NR crtk client --ns wd --timeout-s 20 > client.out 2> client.err & c=$!; \
         sleep 1.5; kill -9 $c; wait",
    );
    assert_eq!(s.code("device"), 1, "device: {}", s.err("device"));
    let device = s.report("device");
    let ts = device["ts_s"].as_f64().unwrap();
    assert_eq!(ts, 0.02);
    // One silence at least (the kill; a loaded machine may delay a live
    // client's answer past the watchdog too): each stopped the blade at the
    // first step after the last command's hold ran out.
    let stops = device["silence_to_stop_s"].as_array().unwrap();
    assert!(!stops.is_empty(), "{device}");
    let late = device["max_lateness_s"].as_f64().unwrap();
    for to_stop in stops.iter().map(|v| v.as_f64().unwrap()) {
        assert!(
            to_stop <= ts + late,
            "stopped {to_stop} s after the hold ran out (period {ts} s, lateness {late} s)"
        );
    }
    // The silence after the kill: 2 s of stops before the device ended.
    let stopped_steps = device["watchdog_stops"].as_u64().unwrap();
    assert!(stopped_steps as f64 >= 1.9 / ts, "{stopped_steps} stops");
    let oldest = device["oldest_command_obeyed_s"].as_f64().unwrap();
    assert!(
        oldest <= ts + late,
        "obeyed a command {oldest} s old (period {ts} s, lateness {late} s)"
    );
    assert!(device["stopped"].as_str().unwrap().contains("no servo_cv"));
    // The episode the stop cut short is reported as far as it ran: every
    // step of the 2 s of stops, under the limit, neither done nor a success.
    let cut = &device["stopped_episode"];
    assert!(cut["steps"].as_u64().unwrap() >= stopped_steps, "{device}");
    assert_eq!(cut["limit_breaches"], 0, "{device}");
    assert!(
        cut["peak_pressure_pa"].as_f64().unwrap() <= cut["pressure_limit_pa"].as_f64().unwrap()
    );
    assert_eq!(
        (cut["success"].as_bool(), cut["termination"].as_str()),
        (Some(false), None)
    );
    assert_eq!(device["episodes"].as_array().unwrap().len(), 0, "{device}");
}

#[test]
#[ignore = "interop: needs Python's cyclonedds==11.0.1; CI installs it and runs this test"]
fn measured_cf_decodes_in_cyclone_dds_as_the_episode_has_it() {
    // Eclipse Cyclone DDS (Python `cyclonedds`) reads the device's
    // measured_cf while the client drives an Eq. 1 episode.
    let s = in_netns(
        "run cyclone python3 $NR_ROOT/scripts/crtk_cyclonedds.py cyclone 30 4.0 & sleep 1.5; \
         run device $NR crtk device --ns cyclone --timeout-s 20 & sleep 0.5; \
         run client $NR crtk client --ns cyclone --timeout-s 20; wait",
    );
    assert_eq!(s.code("device"), 0, "device: {}", s.err("device"));
    assert_eq!(s.code("cyclone"), 0, "cyclonedds: {}", s.err("cyclone"));
    let out = std::fs::read_to_string(s.dir.path().join("cyclone.out")).unwrap();
    let mut by_step = std::collections::BTreeMap::new();
    for line in out.lines() {
        let m: Value = serde_json::from_str(line).unwrap();
        let ns = m["sec"].as_i64().unwrap() * 1_000_000_000 + m["nanosec"].as_i64().unwrap();
        assert_eq!(ns % 20_000_000, 0, "a stamp off the 20 ms grid: {line}");
        assert_eq!(m["frame_id"], "world");
        let f: Vec<f64> = m["force"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert_eq!(&f[1..], &[0.0, 0.0], "{line}");
        by_step.insert((ns / 20_000_000) as usize, f[0]);
    }
    // Most states of the episode (a reliable writer keeping the last 64
    // samples may drop some for a slow reader), its last among them, each
    // force the in-process episode's to the bit.
    let config = Config::preset(Preset::Variational);
    let mut env = EnvKind::Kinematic.build(&config, None).unwrap().boxed();
    let r = neuroretract::control::rollout(
        env.as_mut(),
        &mut neuroretract::control::Eq1::for_task(&config.task),
        0,
    );
    assert!(
        by_step.len() > r.steps.len() / 2,
        "states read: {}",
        by_step.len()
    );
    assert!(
        by_step.contains_key(&r.steps.len()),
        "the last state was not read"
    );
    for (k, step) in r.steps.iter().enumerate() {
        if let Some(f) = by_step.get(&(k + 1)) {
            assert_eq!(
                f.to_bits(),
                step.force_n.to_bits(),
                "step {k}: {f} N, {} N",
                step.force_n
            );
        }
    }
}

#[test]
fn a_wrong_namespace_a_silent_device_and_a_bad_ns_are_clear_errors() {
    let s = in_netns(
        "run device $NR crtk device --ns here --timeout-s 2 & \
         run client $NR crtk client --ns there --timeout-s 2; \
         run bad $NR crtk client --ns 9lives --timeout-s 2; wait",
    );
    assert_eq!(s.code("client"), 1);
    assert!(
        s.err("client").contains("no device answered on /there"),
        "{}",
        s.err("client")
    );
    assert_eq!(s.code("device"), 1);
    let device = s.report("device");
    assert!(device["stopped"].as_str().unwrap().contains("no servo_cv"));
    assert_eq!(s.code("bad"), 2, "{}", s.err("bad"));
    assert!(s.err("bad").contains("--ns"), "{}", s.err("bad"));
}

#[test]
fn a_device_that_vanishes_stops_the_client_with_a_clear_error() {
    let s = in_netns(
        "$NR crtk device --ns gone --clock free --timeout-s 5 > device.out 2> device.err & d=$!; \
         run client $NR crtk client --ns gone --timeout-s 1 & sleep 1.5; kill -9 $d; wait",
    );
    assert_eq!(s.code("client"), 1, "{}", s.err("client"));
    assert!(
        s.err("client").contains("the device fell silent"),
        "{}",
        s.err("client")
    );
    assert!(!s.err("client").contains("panicked"));
}

#[test]
fn malformed_nan_and_wrong_frame_commands_are_safe_stops() {
    let s = in_netns(
        "run device $NR crtk device --ns bad --timeout-s 3 & \
         NEURORETRACT_CRTK_PROBE=garbage run probe $PROBE crtk::probe --exact --ignored \
         --nocapture; wait",
    );
    let device = s.report("device");
    assert_eq!(s.code("probe"), 0, "probe: {}", s.err("probe"));
    assert!(!s.err("device").contains("panicked"), "{}", s.err("device"));
    // The probe sent a sample that is no TwistStamped, then answered the
    // states with a NaN, then in another frame, then fell silent.
    assert!(
        device["malformed_messages"].as_u64().unwrap() > 0,
        "{device}"
    );
    assert!(device["refused_commands"].as_u64().unwrap() > 0, "{device}");
    assert!(
        device["stopped"]
            .as_str()
            .unwrap_or("")
            .contains("no servo_cv")
            || device["episodes"][0]["nan_actions"].as_u64().unwrap_or(0) > 0,
        "{device}"
    );
    assert!(
        s.err("device").contains("not `world`"),
        "{}",
        s.err("device")
    );
}

/// Not a test: the probe the bad-input test runs inside its namespace
/// (`NEURORETRACT_CRTK_PROBE=garbage`), a client that misbehaves.
#[test]
#[ignore = "run by malformed_nan_and_wrong_frame_commands_are_safe_stops"]
fn probe() {
    if std::env::var("NEURORETRACT_CRTK_PROBE").as_deref() != Ok("garbage") {
        return;
    }
    probe_garbage();
}

fn probe_garbage() {
    use neuroretract::crtk::msg::{self, observation, types};
    use neuroretract::crtk::{topic, twist_along, Network, Participant};
    use std::time::{Duration, Instant};

    /// A sample on `servo_cv` that is no TwistStamped (too short).
    #[derive(Debug, serde::Serialize)]
    struct Garbage {
        byte: u8,
    }

    let mut part = Participant::new(&Network::default(), "bad", "probe").unwrap();
    let obs = part
        .subscription::<msg::Float64MultiArray>(topic::OBSERVATION, types::FLOAT64_MULTI_ARRAY)
        .unwrap();
    let servo = part
        .publisher::<msg::TwistStamped>(topic::SERVO_CV, types::TWIST_STAMPED)
        .unwrap();
    // From a participant of its own (one topic, one type per participant).
    let mut other = Participant::new(&Network::default(), "bad", "probe_garbage").unwrap();
    let garbage = other
        .publisher::<Garbage>(topic::SERVO_CV, types::TWIST_STAMPED)
        .unwrap();
    let start = Instant::now();
    let mut answered = 0;
    let mut last = None;
    while start.elapsed() < Duration::from_secs(6) && answered < 6 {
        if start.elapsed() < Duration::from_secs(2) {
            garbage.publish(Garbage { byte: 7 }).unwrap();
        }
        while let Ok(Some((m, _))) = obs.take() {
            let Ok(o) = observation::decode(&m.data) else {
                continue;
            };
            if last == Some(o.stamp) || start.elapsed() < Duration::from_secs(2) {
                continue;
            }
            last = Some(o.stamp);
            // In another frame first, then a NaN.
            let mut cmd = twist_along(o.stamp, [1.0, 0.0, 0.0], 1e-3);
            cmd.header.frame_id = "base_link".into();
            if answered >= 3 {
                cmd = twist_along(o.stamp, [1.0, 0.0, 0.0], f64::NAN);
            }
            servo.publish(cmd).unwrap();
            answered += 1;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The position step the servo_cp probe asks for: half the top speed's
/// step on the seed's task, m.
fn cp_step_m() -> f64 {
    let task = Config::preset(Preset::Variational).task;
    0.5 * task.v_max_m_s * task.ts_s
}

#[test]
fn servo_cp_positions_on_the_axis_drive_the_blade_and_off_axis_ones_are_refused() {
    let s = in_netns(
        "run device $NR crtk device --ns cp --episodes 2 --timeout-s 3 & \
         NEURORETRACT_CRTK_PROBE=servo_cp run probe $PROBE crtk::probe_servo_cp --exact \
         --ignored --nocapture; wait",
    );
    assert_eq!(s.code("probe"), 0, "probe: {}", s.err("probe"));
    let device = s.report("device");
    assert!(!s.err("device").contains("panicked"), "{}", s.err("device"));
    // Episode 0: every state answered with a position one step ahead on
    // the axis; the same episode as in the process, where the command is
    // the speed that reaches it, to the bit.
    let config = Config::preset(Preset::Variational);
    let mut env = neuroretract::env::build::kinematic(&config).unwrap();
    struct Ahead(f64, f64);
    impl neuroretract::control::Controller for Ahead {
        fn act(&mut self, obs: &neuroretract::env::Obs) -> f64 {
            ((obs.x_m + self.0) - obs.x_m) / self.1
        }
    }
    let r = neuroretract::control::rollout(&mut env, &mut Ahead(cp_step_m(), config.task.ts_s), 0);
    assert_eq!(j_of(&device).to_bits(), r.j.to_bits(), "{device}");
    let e = &device["episodes"][0];
    assert_eq!(e["steps"].as_u64(), Some(r.steps.len() as u64));
    assert!(
        r.x_end_m > 0.5 * config.task.target.nominal_m(),
        "the blade moved"
    );
    // Episode 1: two positions off the axis and one in another frame were
    // refused (stops), then silence ended it safely.
    assert!(
        device["position_commands"].as_u64().unwrap() >= r.steps.len() as u64,
        "{device}"
    );
    assert_eq!(device["refused_commands"].as_u64(), Some(3), "{device}");
    assert!(
        s.err("device").contains("off the retraction line"),
        "{}",
        s.err("device")
    );
    assert!(
        device["stopped"]
            .as_str()
            .unwrap_or("")
            .contains("no servo_cv"),
        "{device}"
    );
}

#[test]
fn servo_cp_drives_a_free_running_device_with_every_position_obeyed_on_time() {
    // The device on its own clock (50 Hz): positions one step ahead on the
    // axis, each obeyed until the next or the watchdog (one period); none
    // refused, none obeyed stale, the blade pressing the fold under the
    // limit until it overshoots the target (the probe never stops).
    let s = in_netns(
        "run device $NR crtk device --ns cpf --clock free --timeout-s 2 & \
         NEURORETRACT_CRTK_PROBE=servo_cp_free run probe $PROBE crtk::probe_servo_cp --exact \
         --ignored --nocapture; wait",
    );
    assert_eq!(s.code("probe"), 0, "probe: {}", s.err("probe"));
    assert!(!s.err("device").contains("panicked"), "{}", s.err("device"));
    let device = s.report("device");
    let e = &device["episodes"][0];
    assert!(e.is_object(), "one episode ran to its end: {device}");
    let steps = e["steps"].as_u64().unwrap();
    assert!(steps > 10, "{device}");
    // A loaded machine may delay an answer past a step: most are obeyed.
    let obeyed = device["position_commands"].as_u64().unwrap();
    assert!(
        2 * obeyed >= steps,
        "{obeyed} positions over {steps} steps: {device}"
    );
    assert_eq!(device["refused_commands"].as_u64(), Some(0), "{device}");
    assert_eq!(e["limit_breaches"].as_u64(), Some(0), "{device}");
    assert!(e["J"].as_f64().unwrap().is_finite(), "{device}");
    assert!(
        e["peak_pressure_pa"].as_f64().unwrap() > 0.0,
        "the blade met the fold: {device}"
    );
    let ts = device["ts_s"].as_f64().unwrap();
    let late = device["max_lateness_s"].as_f64().unwrap();
    let oldest = device["oldest_command_obeyed_s"].as_f64().unwrap();
    assert!(
        oldest <= ts + late,
        "obeyed a position {oldest} s old (period and watchdog {ts} s, lateness {late} s)"
    );
}

/// Not a test: the servo_cp client the test above runs inside its
/// namespace (`NEURORETRACT_CRTK_PROBE=servo_cp`).
#[test]
#[ignore = "run by servo_cp_positions_on_the_axis_drive_the_blade_and_off_axis_ones_are_refused"]
fn probe_servo_cp() {
    use neuroretract::crtk::msg::{self, observation, types};
    use neuroretract::crtk::{header, topic, Network, Participant};
    use std::time::{Duration, Instant};
    let mode = std::env::var("NEURORETRACT_CRTK_PROBE").unwrap_or_default();
    if mode != "servo_cp" && mode != "servo_cp_free" {
        return;
    }
    // Free-running: every state of the one episode answered on the axis,
    // until the episode is done.
    let free = mode == "servo_cp_free";
    let ns = if free { "cpf" } else { "cp" };
    let mut part = Participant::new(&Network::default(), ns, "probe").unwrap();
    let obs = part
        .subscription::<msg::Float64MultiArray>(topic::OBSERVATION, types::FLOAT64_MULTI_ARRAY)
        .unwrap();
    let servo = part
        .publisher::<msg::PoseStamped>(topic::SERVO_CP, types::POSE_STAMPED)
        .unwrap();
    let d = cp_step_m();
    let start = Instant::now();
    let (mut last, mut refused) = (None, 0);
    while start.elapsed() < Duration::from_secs(60) && refused < 3 {
        while let Ok(Some((m, _))) = obs.take() {
            let Ok(o) = observation::decode(&m.data) else {
                continue;
            };
            // Episode 0: every state answered (a state sent again is
            // answered again); episode 1: each once.
            if free && o.done {
                // The last command delivered before the participant goes.
                std::thread::sleep(Duration::from_millis(500));
                return;
            }
            if o.done || (o.episode == 1 && last == Some(o.stamp)) {
                continue;
            }
            last = Some(o.stamp);
            let mut cmd = msg::PoseStamped {
                header: header(o.stamp),
                pose: msg::Pose {
                    position: msg::Vector3::of([o.obs.x_m + d, 0.0, 0.0]),
                    orientation: msg::Quaternion {
                        x: 0.0,
                        y: 0.0,
                        z: 0.0,
                        w: 1.0,
                    },
                },
            };
            if o.episode == 1 && !free {
                // Off the line by 2 mm twice, then in another frame.
                if refused < 2 {
                    cmd.pose.position.y = 2e-3;
                } else {
                    cmd.header.frame_id = "base_link".into();
                }
                refused += 1;
            }
            servo.publish(cmd).unwrap();
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    // The last command delivered before the participant goes.
    std::thread::sleep(Duration::from_millis(500));
}

#[test]
fn measured_cv_is_the_sensed_speed_the_mcap_episode_records() {
    // On `robust` the sensors are noisy: the sensed speed (the sensed
    // position's change over a step) is not the true one.
    let s = in_netns(
        "NEURORETRACT_CRTK_PROBE=cv run probe $PROBE crtk::probe_measured_cv --exact --ignored \
         --nocapture & sleep 1; \
         run device $NR crtk device --ns cv --preset robust --timeout-s 20 & sleep 0.5; \
         run client $NR crtk client --ns cv --preset robust --controller eq1 --timeout-s 20; wait",
    );
    assert_eq!(s.code("device"), 0, "device: {}", s.err("device"));
    assert_eq!(s.code("probe"), 0, "probe: {}", s.err("probe"));
    let config = Config::preset(Preset::Robust);
    let ts_ns = (config.task.ts_s * 1e9).round() as i64;
    let out = std::fs::read_to_string(s.dir.path().join("probe.out")).unwrap();
    let mut by_step = std::collections::BTreeMap::new();
    for line in out.lines().filter(|l| l.starts_with("cv ")) {
        let f: Vec<&str> = line.split(' ').collect();
        let ns: i64 = f[1].parse().unwrap();
        assert_eq!(ns % ts_ns, 0, "a stamp off the control grid: {line}");
        by_step.insert((ns / ts_ns) as usize, f64::from_bits(f[2].parse().unwrap()));
    }
    // The in-process episode behind the same shield (the client's).
    let (mut env, mut c) = env_and_controller(Preset::Robust, ControllerKind::Eq1, 0);
    let r = guarded_rollout(env.as_mut(), c.as_mut(), 0);
    assert!(
        by_step.len() > r.steps.len() / 2,
        "states read: {} of {}",
        by_step.len(),
        r.steps.len()
    );
    let mut differ_from_truth = 0;
    for (k, step) in r.steps.iter().enumerate() {
        if let Some(v) = by_step.get(&(k + 1)) {
            assert_eq!(
                v.to_bits(),
                step.sensed_v_m_s.to_bits(),
                "step {k}: measured_cv {v} m/s, sensed {} m/s",
                step.sensed_v_m_s
            );
            differ_from_truth += usize::from(step.sensed_v_m_s != step.v_m_s);
        }
    }
    assert!(differ_from_truth > 0, "the noise never showed");
}

/// Not a test: the reader of `measured_cv` the test above runs inside its
/// namespace (`NEURORETRACT_CRTK_PROBE=cv`): one line `cv STAMP_NS BITS`
/// per sample, the speed along the kinematic layout's x axis.
#[test]
#[ignore = "run by measured_cv_is_the_sensed_speed_the_mcap_episode_records"]
fn probe_measured_cv() {
    use neuroretract::crtk::msg::{self, types};
    use neuroretract::crtk::{topic, Network, Participant};
    use std::time::{Duration, Instant};
    if std::env::var("NEURORETRACT_CRTK_PROBE").as_deref() != Ok("cv") {
        return;
    }
    let mut part = Participant::new(&Network::default(), "cv", "probe").unwrap();
    let cv = part
        .subscription::<msg::TwistStamped>(topic::MEASURED_CV, types::TWIST_STAMPED)
        .unwrap();
    let start = Instant::now();
    let mut last_sample = None::<Instant>;
    // Until 2 s after the last sample (the episode is over), at most 20 s.
    while start.elapsed() < Duration::from_secs(20)
        && last_sample.is_none_or(|t| t.elapsed() < Duration::from_secs(2))
    {
        while let Ok(Some((m, _))) = cv.take() {
            let ns =
                i64::from(m.header.stamp.sec) * 1_000_000_000 + i64::from(m.header.stamp.nanosec);
            assert_eq!((m.twist.linear.y, m.twist.linear.z), (0.0, 0.0));
            println!("cv {ns} {}", m.twist.linear.x.to_bits());
            last_sample = Some(Instant::now());
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}
