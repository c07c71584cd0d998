//! The co-simulation as a CRTK device: it publishes what the blade
//! measures and obeys `servo_cv` through the environment's own shield.
//!
//! It obeys `servo_cp` as well: a `PoseStamped` position of the blade's
//! face centre on the retraction line (`measured_cp`'s point), in `world`,
//! becomes the speed that reaches it in one control period from the
//! measured displacement, `(x_cmd - x) / Ts`, which the shield filters as
//! any `servo_cv`. A position off the retraction line by more than
//! [`OFF_AXIS_TOLERANCE_M`], or in another frame, is refused as a
//! `servo_cv` in a wrong frame is: a stop, counted. The orientation is not
//! read (the blade's is held).
//!
//! Two clocks:
//! - **lock-step:** one step per command. The device publishes the state
//!   of step `n` (stamped `n Ts`) and steps only when a `servo_cv` with
//!   that stamp arrives, so an episode is the same, to the bit, as the one
//!   the same controller runs in the process (for tests and learning).
//! - **free-running:** one step every control period of wall time,
//!   obeying the last command; a command older than the watchdog (one
//!   control period by default) is not obeyed: the blade is stopped.

use std::time::{Duration, Instant};

use serde::Serialize;

use super::{nap, Network};
use crate::config::Config;
use crate::control::rollout_driven;
use crate::env::EnvKind;
use crate::error::{Error, Result};
use crate::record::McapLayout;

mod commands;
mod publish;

use commands::*;
pub use commands::{OFF_AXIS_TOLERANCE_M, RESEND_S};
use publish::*;

/// The device's clock.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Clock {
    /// One step per command (deterministic).
    LockStep,
    /// One step per control period of wall time, holding the last command.
    Free,
}

/// What `crtk device` runs.
#[derive(Clone, Debug)]
pub struct DeviceOptions {
    /// The namespace (`--ns`).
    pub ns: String,
    /// Where to talk.
    pub network: Network,
    /// The environment.
    pub env: EnvKind,
    /// The arm's URDF (`arm` only; default: the packaged arm).
    pub urdf: Option<std::path::PathBuf>,
    /// Seed of the first episode; episode `k` uses `seed + k`.
    pub seed: u64,
    /// Episodes to run.
    pub episodes: u64,
    /// The clock.
    pub clock: Clock,
    /// The longest wait for a command (lock-step) or for the first command
    /// (free-running), s; past it the device stops the blade and ends.
    pub timeout_s: f64,
    /// Free-running: the age past which a command is not obeyed, s
    /// (default: the control period).
    pub watchdog_s: Option<f64>,
}

/// One episode the device ran.
#[derive(Clone, Debug, Serialize)]
pub struct DeviceEpisode {
    /// Its seed.
    pub seed: u64,
    /// Its cost `J` (the same books as `eval`'s).
    #[serde(rename = "J")]
    pub j: f64,
    /// A success by the task's rule.
    pub success: bool,
    /// Steps taken.
    pub steps: usize,
    /// Why it terminated, if it did.
    pub termination: Option<&'static str>,
    /// Commands the device's shield changed.
    pub interventions: usize,
    /// NaN commands, each a stop.
    pub nan_actions: usize,
    /// Steps or substeps over the pressure limit (true pressure).
    pub limit_breaches: u64,
    /// Largest true mean contact pressure, Pa.
    pub peak_pressure_pa: f64,
    /// The pressure limit, Pa.
    pub pressure_limit_pa: f64,
}

/// What the device did.
#[derive(Clone, Debug, Serialize)]
pub struct DeviceReport {
    /// The namespace.
    pub namespace: String,
    /// The clock.
    pub clock: Clock,
    /// The control period, s.
    pub ts_s: f64,
    /// The episodes run to their end.
    pub episodes: Vec<DeviceEpisode>,
    /// Position commands (`servo_cp`) obeyed.
    pub position_commands: usize,
    /// Commands refused (a frame other than `world`, or a `servo_cp` off
    /// the retraction line): each a stop.
    pub refused_commands: usize,
    /// Messages that could not be decoded (skipped).
    pub malformed_messages: usize,
    /// The first malformed message's error.
    pub malformed_reason: Option<String>,
    /// Free-running: steps the watchdog stopped the blade in.
    pub watchdog_stops: usize,
    /// Free-running: the watchdog's age limit, s.
    pub watchdog_s: Option<f64>,
    /// Free-running: the oldest command obeyed, s after it arrived (wall
    /// time at the step; a command is obeyed while it is at most the
    /// watchdog old at the step's scheduled time).
    pub oldest_command_obeyed_s: Option<f64>,
    /// Free-running: for each time commands stopped, from the moment the
    /// last command's hold ran out (its arrival plus the watchdog) to the
    /// step that stopped the blade, s.
    pub silence_to_stop_s: Vec<f64>,
    /// Free-running: wall time of each step behind its schedule, s (the
    /// clock's jitter), the largest.
    pub max_lateness_s: Option<f64>,
    /// Why the device stopped before its last episode ended (the blade was
    /// stopped), if it did.
    pub stopped: Option<String>,
    /// The episode that stop cut short, as far as it ran (its steps, peak
    /// pressure, breaches and shield interventions; `j` counts those steps
    /// only, and it neither succeeded nor terminated).
    pub stopped_episode: Option<DeviceEpisode>,
}

fn episode_of(seed: u64, r: &crate::control::Rollout, limit_pa: f64) -> DeviceEpisode {
    DeviceEpisode {
        seed,
        j: r.j,
        success: r.success,
        steps: r.steps.len(),
        termination: r.termination.map(|t| t.name()),
        interventions: r.interventions,
        nan_actions: r.nan_actions,
        limit_breaches: r.limit_breaches,
        peak_pressure_pa: r.peak_pressure_pa,
        pressure_limit_pa: limit_pa,
    }
}

/// Run the device on `config` until its episodes are done, or until
/// commands stop coming (a safe stop, said in [`DeviceReport::stopped`]).
pub fn run_device(config: &Config, options: &DeviceOptions) -> Result<DeviceReport> {
    if !(options.timeout_s.is_finite() && options.timeout_s > 0.0) {
        return Err(Error::invalid(
            "--timeout-s",
            options.timeout_s,
            "must be a positive number of seconds",
        ));
    }
    if !(1..=1_000_000).contains(&options.episodes) {
        return Err(Error::invalid(
            "--episodes",
            options.episodes,
            "must be from 1 to 1000000",
        ));
    }
    let ts_s = config.task.ts_s;
    let watchdog_s = match options.clock {
        Clock::LockStep => None,
        Clock::Free => Some(options.watchdog_s.unwrap_or(ts_s)),
    };
    if let Some(w) = watchdog_s.filter(|w| !(w.is_finite() && *w > 0.0)) {
        return Err(Error::invalid(
            "--watchdog-s",
            w,
            "must be a positive number of seconds",
        ));
    }
    if config.task.tilt_max_rad().is_some() {
        return Err(Error::invalid(
            "task.tilt.max_rad",
            config.task.tilt_max_rad().unwrap_or(0.0),
            "the CRTK device drives the blade's speed only (servo_cv along the retraction \
             axis); a task with the tilt control is not offered",
        ));
    }
    let mut env = options.env.build(config, options.urdf.as_deref())?.boxed();
    let layout = match env.as_arm_mut() {
        Some(arm) => McapLayout::arm(arm.world()),
        None => McapLayout::kinematic(),
    };
    let bus = DeviceBus::new(&options.network, &options.ns)?;
    let mut report = DeviceReport {
        namespace: bus.part.namespace().to_string(),
        clock: options.clock,
        ts_s,
        episodes: Vec::new(),
        position_commands: 0,
        refused_commands: 0,
        malformed_messages: 0,
        malformed_reason: None,
        watchdog_stops: 0,
        watchdog_s,
        oldest_command_obeyed_s: None,
        silence_to_stop_s: Vec::new(),
        max_lateness_s: None,
        stopped: None,
        stopped_episode: None,
    };
    let publishing = Publishing { layout, ts_s };
    let axis = publishing.layout.axis;
    let origin_m = publishing.layout.origin_m;
    let limit_pa = config.task.pressure_limit_pa;
    let timeout = Duration::from_secs_f64(options.timeout_s);
    // The free-running clock: its start, and the last command heard.
    let mut clock_start: Option<Instant> = None;
    let mut ticks: u64 = 0;
    let mut held: Option<Heard> = None;
    let mut stopped_since_command = false;
    // Each episode's stamps follow the last one's, so stamps never repeat.
    let mut t0_s = 0.0;
    for k in 0..options.episodes {
        let seed = options.seed.wrapping_add(k);
        let episode = k as usize;
        let mut step = 0_usize;
        let mut last_command_stamp = f64::NAN;
        // The sensed position before the step, for the sensed speed.
        let mut sensed_before_m = f64::NAN;
        let mut sensed_v_m_s = 0.0;
        let result = rollout_driven(env.as_mut(), seed, |env, obs, last| {
            if last.is_some() {
                step += 1;
                sensed_v_m_s = (obs.x_m - sensed_before_m) / ts_s;
            }
            sensed_before_m = obs.x_m;
            let stamp = publishing.stamp(step, t0_s);
            let state = State {
                episode,
                step,
                obs,
                sensed_v_m_s,
                done: false,
                command_stamp_s: last_command_stamp,
            };
            publishing
                .publish(&bus, env, &state, stamp)
                .map_err(|e| e.to_string())?;
            // Commands are read against this state.
            let at = Reading {
                origin_m,
                axis,
                x_now_m: obs.x_m,
                ts_s,
            };
            let wait = Wait {
                bus: &bus,
                publishing: &publishing,
                at,
                timeout,
            };
            let v = match options.clock {
                Clock::LockStep => wait.command(env, &state, stamp, true, &mut report)?.v_m_s,
                Clock::Free => {
                    let start = match clock_start {
                        Some(s) => s,
                        None => {
                            // The clock starts with the first command.
                            let mut first = wait.command(env, &state, stamp, false, &mut report)?;
                            // The first command counts from the clock's start.
                            first.at = Instant::now();
                            let start = first.at;
                            held = Some(first);
                            *clock_start.insert(start)
                        }
                    };
                    ticks += 1;
                    let due = start + Duration::from_secs_f64(ticks as f64 * ts_s);
                    while Instant::now() < due {
                        if let Some(h) = hear(&bus, &at, &mut report).pop() {
                            held = Some(h);
                            stopped_since_command = false;
                        }
                        nap();
                    }
                    let now = Instant::now();
                    let late = (now - due).as_secs_f64();
                    report.max_lateness_s = Some(report.max_lateness_s.unwrap_or(0.0).max(late));
                    let w = watchdog_s.unwrap_or(ts_s);
                    // A command's age is judged on the schedule (the step
                    // is due at `due`), so the clock's own lateness does
                    // not stop a client that answers every state.
                    match &held {
                        Some(h) if due.saturating_duration_since(h.at).as_secs_f64() <= w => {
                            let age = (now - h.at).as_secs_f64();
                            report.oldest_command_obeyed_s =
                                Some(report.oldest_command_obeyed_s.unwrap_or(0.0).max(age));
                            last_command_stamp = h.stamp.seconds();
                            h.target_m.map_or(h.v_m_s, |x| (x - obs.x_m) / ts_s)
                        }
                        Some(h) => {
                            report.watchdog_stops += 1;
                            if !stopped_since_command {
                                stopped_since_command = true;
                                let expiry = h.at + Duration::from_secs_f64(w);
                                report
                                    .silence_to_stop_s
                                    .push(now.saturating_duration_since(expiry).as_secs_f64());
                            }
                            if (now - h.at) > timeout {
                                return Err(format!(
                                    "no servo_cv for {} s (the client stopped or vanished): the \
                                     blade was stopped",
                                    options.timeout_s
                                ));
                            }
                            last_command_stamp = f64::NAN;
                            0.0
                        }
                        None => 0.0,
                    }
                }
            };
            if options.clock == Clock::LockStep {
                last_command_stamp = stamp.seconds();
            }
            Ok((v, None))
        });
        match result {
            Ok((r, last)) => {
                let stamp = publishing.stamp(r.steps.len(), t0_s);
                let state = State {
                    episode,
                    step: r.steps.len(),
                    obs: &last.obs,
                    sensed_v_m_s: (last.obs.x_m - sensed_before_m) / ts_s,
                    done: true,
                    command_stamp_s: last_command_stamp,
                };
                publishing.publish(&bus, env.as_mut(), &state, stamp)?;
                t0_s += (r.steps.len() + 1) as f64 * ts_s;
                report.episodes.push(episode_of(seed, &r, limit_pa));
            }
            Err(stop) => {
                let why = stop.why;
                report.stopped = Some(format!("episode {k} (seed {seed}), step {step}: {why}"));
                report.stopped_episode = Some(episode_of(seed, &stop.partial, limit_pa));
                break;
            }
        }
    }
    let end = publishing.stamp(0, t0_s);
    let final_state = if report.stopped.is_some() {
        "FAULT"
    } else {
        "DISABLED"
    };
    // Said a few times over half a second, for a client that is still
    // matching; then the participant goes.
    for _ in 0..5 {
        bus.operating_state(end, final_state)?;
        std::thread::sleep(Duration::from_millis(100));
    }
    Ok(report)
}
