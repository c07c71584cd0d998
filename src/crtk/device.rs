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

use ros2_client::{Publisher, Subscription};
use serde::Serialize;

use super::msg::{self, observation, Time};
use super::{along, drain, header, nap, topic, twist_along, Network, Participant, WORLD_FRAME};
use crate::config::Config;
use crate::control::rollout_driven;
use crate::env::{Env, EnvKind, Obs};
use crate::error::{Error, Result};
use crate::record::McapLayout;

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
}

/// The topics a device publishes and reads.
struct DeviceBus {
    part: Participant,
    cf: Publisher<msg::WrenchStamped>,
    cp: Publisher<msg::PoseStamped>,
    cv: Publisher<msg::TwistStamped>,
    js: Publisher<msg::JointState>,
    state: Publisher<msg::OperatingState>,
    obs: Publisher<msg::Float64MultiArray>,
    servo: Subscription<msg::TwistStamped>,
    servo_cp: Subscription<msg::PoseStamped>,
}

impl DeviceBus {
    fn new(network: &Network, ns: &str) -> Result<Self> {
        use msg::types as t;
        let mut part = Participant::new(network, ns, "neuroretract_device")?;
        Ok(Self {
            cf: part.publisher(topic::MEASURED_CF, t::WRENCH_STAMPED)?,
            cp: part.publisher(topic::MEASURED_CP, t::POSE_STAMPED)?,
            cv: part.publisher(topic::MEASURED_CV, t::TWIST_STAMPED)?,
            js: part.publisher(topic::MEASURED_JS, t::JOINT_STATE)?,
            state: part.publisher(topic::OPERATING_STATE, t::OPERATING_STATE)?,
            obs: part.publisher(topic::OBSERVATION, t::FLOAT64_MULTI_ARRAY)?,
            servo: part.subscription(topic::SERVO_CV, t::TWIST_STAMPED)?,
            servo_cp: part.subscription(topic::SERVO_CP, t::POSE_STAMPED)?,
            part,
        })
    }

    fn operating_state(&self, stamp: Time, state: &str) -> Result<()> {
        let m = msg::OperatingState {
            header: header(stamp),
            state: state.to_string(),
            is_homed: true,
            is_busy: state == "ENABLED",
        };
        self.state.publish(m).map_err(|e| self.failed(e))
    }

    fn failed(&self, e: impl std::fmt::Debug) -> Error {
        Error::Failed {
            what: format!("crtk device {}", self.part.namespace()),
            message: format!("publishing: {e:?}"),
        }
    }
}

/// One published state.
struct State<'a> {
    episode: usize,
    step: usize,
    obs: &'a Obs,
    /// The sensed speed over that step along the axis, m/s: the sensed
    /// position's change over the control period, as the MCAP episode's
    /// `measured_cv` (0 at the episode's start).
    sensed_v_m_s: f64,
    done: bool,
    /// The stamp of the command that step obeyed (NaN: none).
    command_stamp_s: f64,
}

/// The measured state's messages, published.
struct Publishing {
    layout: McapLayout,
    ts_s: f64,
}

impl Publishing {
    fn stamp(&self, step: usize, t0_s: f64) -> Time {
        Time::of_s(t0_s + step as f64 * self.ts_s).unwrap_or_default()
    }

    fn publish(
        &self,
        bus: &DeviceBus,
        env: &mut dyn Env,
        s: &State<'_>,
        stamp: Time,
    ) -> Result<()> {
        let l = &self.layout;
        let along = |v: f64| msg::Vector3::of(l.axis.map(|a| a * v));
        let p = along(s.obs.x_m).array();
        let position = msg::Vector3::of([0, 1, 2].map(|i| l.origin_m[i] + p[i]));
        let [qx, qy, qz, qw] = l.rotation_xyzw;
        let v_m_s = s.sensed_v_m_s;
        let fail = |e: &dyn std::fmt::Debug| bus.failed(e);
        bus.cf
            .publish(msg::WrenchStamped {
                header: header(stamp),
                wrench: msg::Wrench {
                    force: along(s.obs.force_n),
                    torque: msg::Vector3::default(),
                },
            })
            .map_err(|e| fail(&e))?;
        bus.cp
            .publish(msg::PoseStamped {
                header: header(stamp),
                pose: msg::Pose {
                    position,
                    orientation: msg::Quaternion {
                        x: qx,
                        y: qy,
                        z: qz,
                        w: qw,
                    },
                },
            })
            .map_err(|e| fail(&e))?;
        bus.cv
            .publish(twist_along(stamp, l.axis, v_m_s))
            .map_err(|e| fail(&e))?;
        if let Some(arm) = env.as_arm_mut() {
            let (q, qd) = arm.world().joint_state();
            bus.js
                .publish(msg::JointState {
                    header: header(stamp),
                    name: l.joints.iter().map(|j| j.name.clone()).collect(),
                    position: q,
                    velocity: qd,
                    effort: Vec::new(),
                })
                .map_err(|e| fail(&e))?;
        }
        let data = observation::encode(s.episode, s.step, s.obs, s.done, s.command_stamp_s, stamp);
        bus.obs
            .publish(msg::Float64MultiArray {
                layout: msg::MultiArrayLayout {
                    dim: vec![msg::MultiArrayDimension {
                        label: observation::LABEL.to_string(),
                        size: observation::LEN as u32,
                        stride: observation::LEN as u32,
                    }],
                    data_offset: 0,
                },
                data,
            })
            .map_err(|e| fail(&e))?;
        bus.operating_state(stamp, if s.done { "PAUSED" } else { "ENABLED" })
    }
}

/// A command read off `servo_cv` or `servo_cp`: its stamp and the speed
/// along the axis (a refused command is a stop).
struct Heard {
    stamp: Time,
    v_m_s: f64,
    /// A `servo_cp`'s displacement along the axis, m: held by the
    /// free-running clock, its speed is taken again from each step's
    /// measurement.
    target_m: Option<f64>,
    at: Instant,
}

/// How far off the retraction line a `servo_cp` position may be and still
/// be read as a point on it, m (modelling choice: a micrometre, far under
/// one step of the blade at its top speed and far over the rounding of a
/// point written as origin plus displacement times axis).
pub const OFF_AXIS_TOLERANCE_M: f64 = 1e-6;

/// Where the commands are read against: the retraction line, the measured
/// displacement now (m) and the control period (s).
struct Reading {
    origin_m: [f64; 3],
    axis: [f64; 3],
    x_now_m: f64,
    ts_s: f64,
}

/// Say a refused command once on stderr and count it.
fn refuse(report: &mut DeviceReport, why: std::fmt::Arguments<'_>) {
    if report.refused_commands == 0 {
        eprintln!(
            "crtk device {}: {why}: refused, the blade stopped",
            report.namespace
        );
    }
    report.refused_commands += 1;
}

/// Read the commands waiting on `servo_cv` and `servo_cp`: a frame other
/// than `world`, or a position off the retraction line, is refused (a
/// stop, counted, said once on stderr).
fn hear(bus: &DeviceBus, at: &Reading, report: &mut DeviceReport) -> Vec<Heard> {
    let mut why = None;
    let got = drain(&bus.servo, &mut report.malformed_messages, &mut why);
    let got_cp = drain(&bus.servo_cp, &mut report.malformed_messages, &mut why);
    if report.malformed_reason.is_none() {
        if let Some(w) = &why {
            eprintln!(
                "crtk device {}: a malformed servo_cv or servo_cp was skipped: {w}",
                report.namespace
            );
        }
        report.malformed_reason = why;
    }
    let mut heard: Vec<Heard> = got
        .into_iter()
        .map(|c| {
            let v = if c.header.frame_id == WORLD_FRAME {
                along(c.twist.linear, at.axis)
            } else {
                refuse(
                    report,
                    format_args!(
                        "servo_cv in frame `{}`, not `{WORLD_FRAME}`",
                        c.header.frame_id
                    ),
                );
                0.0
            };
            Heard {
                stamp: c.header.stamp,
                v_m_s: v,
                target_m: None,
                at: Instant::now(),
            }
        })
        .collect();
    for c in got_cp {
        let p = c.pose.position.array();
        let d = [0, 1, 2].map(|i| p[i] - at.origin_m[i]);
        let x_m = d[0] * at.axis[0] + d[1] * at.axis[1] + d[2] * at.axis[2];
        let off_m = [0, 1, 2]
            .map(|i| d[i] - x_m * at.axis[i])
            .iter()
            .map(|c| c * c)
            .sum::<f64>()
            .sqrt();
        let mut target_m = None;
        let v = if c.header.frame_id != WORLD_FRAME {
            refuse(
                report,
                format_args!(
                    "servo_cp in frame `{}`, not `{WORLD_FRAME}`",
                    c.header.frame_id
                ),
            );
            0.0
        } else if off_m > OFF_AXIS_TOLERANCE_M {
            refuse(
                report,
                format_args!(
                    "servo_cp {off_m:.3e} m off the retraction line (more than \
                     {OFF_AXIS_TOLERANCE_M} m)"
                ),
            );
            0.0
        } else {
            // NaN stays NaN: the shield stops the blade and counts it.
            report.position_commands += 1;
            target_m = Some(x_m);
            (x_m - at.x_now_m) / at.ts_s
        };
        heard.push(Heard {
            stamp: c.header.stamp,
            v_m_s: v,
            target_m,
            at: Instant::now(),
        });
    }
    heard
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
            let v = match options.clock {
                Clock::LockStep => {
                    let wait = Wait {
                        bus: &bus,
                        publishing: &publishing,
                        at: Reading {
                            origin_m,
                            axis,
                            x_now_m: obs.x_m,
                            ts_s,
                        },
                        timeout,
                    };
                    wait.command(env, &state, stamp, true, &mut report)?.v_m_s
                }
                Clock::Free => {
                    let start = match clock_start {
                        Some(s) => s,
                        None => {
                            // The clock starts with the first command.
                            let wait = Wait {
                                bus: &bus,
                                publishing: &publishing,
                                at: Reading {
                                    origin_m,
                                    axis,
                                    x_now_m: obs.x_m,
                                    ts_s,
                                },
                                timeout,
                            };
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
                        let at = Reading {
                            origin_m,
                            axis,
                            x_now_m: obs.x_m,
                            ts_s,
                        };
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
            Err(why) => {
                report.stopped = Some(format!("episode {k} (seed {seed}), step {step}: {why}"));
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

/// Waiting for a command to the state just published.
struct Wait<'a> {
    bus: &'a DeviceBus,
    publishing: &'a Publishing,
    at: Reading,
    timeout: Duration,
}

impl Wait<'_> {
    /// The first `servo_cv` stamped `stamp`, the state's (any stamp, when
    /// not `matched`); the state is published again every [`RESEND_S`]
    /// until it comes, and after the timeout the episode ends (the blade
    /// stopped).
    fn command(
        &self,
        env: &mut dyn Env,
        state: &State<'_>,
        state_stamp: Time,
        matched: bool,
        report: &mut DeviceReport,
    ) -> std::result::Result<Heard, String> {
        let stamp = matched.then_some(state_stamp);
        let start = Instant::now();
        let mut resend = start + Duration::from_secs_f64(RESEND_S);
        loop {
            if let Some(h) = hear(self.bus, &self.at, report)
                .into_iter()
                .find(|h| stamp.is_none_or(|s| h.stamp == s))
            {
                return Ok(h);
            }
            let now = Instant::now();
            if now - start > self.timeout {
                return Err(format!(
                    "no servo_cv{} for {} s (the client stopped or vanished): the blade was \
                     stopped",
                    stamp.map_or(String::new(), |s| format!(
                        " answering the state stamped {} s",
                        s.seconds()
                    )),
                    self.timeout.as_secs_f64()
                ));
            }
            if now >= resend {
                self.publishing
                    .publish(self.bus, env, state, state_stamp)
                    .map_err(|e| e.to_string())?;
                resend = now + Duration::from_secs_f64(RESEND_S);
            }
            nap();
        }
    }
}

/// The device publishes a state again after this long without its
/// command, s (a client that joined late, or a lost sample).
pub const RESEND_S: f64 = 0.1;
