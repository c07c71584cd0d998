//! The CRTK round trip over DDS, free-running at the control rate (50 Hz
//! on the `variational` task): from a `servo_cv` sent to the first
//! measured state (its `measured_cf` and `observation`) that obeyed it,
//! wall time, with its distribution.
//!
//! ```text
//! cargo run --release --example crtk_round_trip [EPISODES]
//! ```
//!
//! It runs itself inside a network namespace of its own (`unshare -rn`,
//! only `lo` up): the device (`crtk::run_device`, a thread) and the client
//! (here, answering every state with Eq. 1) talk DDS over the loopback and
//! nothing leaves the machine. Needs `unshare` and `ip` (root, or user
//! namespaces).

use std::collections::HashMap;
use std::time::{Duration, Instant};

use neuroretract::config::Config;
use neuroretract::control::{Controller, Eq1};
use neuroretract::crtk::msg::{self, observation, types, Time};
use neuroretract::crtk::{
    run_device, topic, twist_along, Clock, DeviceOptions, Network, Participant,
};
use neuroretract::env::EnvKind;
use neuroretract::task::Preset;

const IN_NETNS: &str = "NEURORETRACT_IN_NETNS";

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let episodes: u64 = match std::env::args().nth(1) {
        Some(a) => a
            .parse()
            .map_err(|_| format!("EPISODES: `{a}` is not a count"))?,
        None => 3,
    };
    if std::env::var_os(IN_NETNS).is_none() {
        // Again, inside a network namespace with only the loopback.
        let me = std::env::current_exe()?;
        let status = std::process::Command::new("unshare")
            .args(["-rn", "sh", "-c"])
            .arg(
                "ip link set lo up && ip link set lo multicast on && \
                 ip route add 224.0.0.0/4 dev lo && exec \"$0\" \"$1\"",
            )
            .arg(me)
            .arg(episodes.to_string())
            .env(IN_NETNS, "1")
            .status()?;
        std::process::exit(status.code().unwrap_or(1));
    }
    let config = Config::preset(Preset::Variational);
    let ts_s = config.task.ts_s;
    let options = DeviceOptions {
        ns: "round_trip".into(),
        network: Network::default(),
        env: EnvKind::Kinematic,
        urdf: None,
        seed: 0,
        episodes,
        clock: Clock::Free,
        timeout_s: 10.0,
        watchdog_s: None,
    };
    let device_config = config.clone();
    let device = std::thread::spawn(move || run_device(&device_config, &options));

    let mut part = Participant::new(&Network::default(), "round_trip", "round_trip_client")?;
    let obs = part
        .subscription::<msg::Float64MultiArray>(topic::OBSERVATION, types::FLOAT64_MULTI_ARRAY)?;
    let cf = part.subscription::<msg::WrenchStamped>(topic::MEASURED_CF, types::WRENCH_STAMPED)?;
    let servo = part.publisher::<msg::TwistStamped>(topic::SERVO_CV, types::TWIST_STAMPED)?;
    let mut eq1 = Eq1::for_task(&config.task);
    // When each command (by the stamp it answers) was sent.
    let mut sent: HashMap<Time, Instant> = HashMap::new();
    let mut round_trips_s = Vec::new();
    let mut last: Option<Time> = None;
    let mut forces = 0_usize;
    let start = Instant::now();
    let limit = Duration::from_secs_f64(episodes as f64 * 6.0 + 20.0);
    while !device.is_finished() && start.elapsed() < limit {
        while let Ok(Some(_)) = cf.take() {
            forces += 1;
        }
        while let Ok(Some((m, _))) = obs.take() {
            let Ok(o) = observation::decode(&m.data) else {
                continue;
            };
            let obeyed = m.data[observation::COMMAND_STAMP_S];
            if let Some(t) = Time::of_s(obeyed).and_then(|s| sent.remove(&s)) {
                round_trips_s.push(t.elapsed().as_secs_f64());
            }
            if o.done || last.is_some_and(|l| l >= o.stamp) {
                continue;
            }
            if o.step == 0 {
                eq1.reset();
            }
            last = Some(o.stamp);
            let v = eq1.act(&o.obs);
            servo.publish(twist_along(o.stamp, [1.0, 0.0, 0.0], v))?;
            sent.insert(o.stamp, Instant::now());
        }
        std::thread::sleep(Duration::from_micros(200));
    }
    let report = device.join().map_err(|_| "the device thread panicked")??;
    round_trips_s.sort_by(f64::total_cmp);
    let q = |p: f64| {
        let i = ((round_trips_s.len() as f64 - 1.0) * p).round() as usize;
        round_trips_s.get(i).copied().unwrap_or(f64::NAN) * 1e3
    };
    println!(
        "CRTK round trip over DDS (loopback, own network namespace), free-running at {:.0} Hz, \
         {} episodes, {} steps",
        1.0 / ts_s,
        report.episodes.len(),
        report.episodes.iter().map(|e| e.steps).sum::<usize>()
    );
    println!(
        "command -> measured force: n = {}, p50 = {:.2} ms, p95 = {:.2} ms, max = {:.2} ms",
        round_trips_s.len(),
        q(0.5),
        q(0.95),
        q(1.0)
    );
    println!(
        "measured_cf samples {forces}; watchdog stops {}; oldest command obeyed {:.2} ms; \
         the clock's largest lateness {:.2} ms",
        report.watchdog_stops,
        report.oldest_command_obeyed_s.unwrap_or(f64::NAN) * 1e3,
        report.max_lateness_s.unwrap_or(f64::NAN) * 1e3
    );
    for e in &report.episodes {
        println!(
            "episode seed {}: J = {:.6}, success {}, steps {}",
            e.seed, e.j, e.success, e.steps
        );
    }
    Ok(())
}
