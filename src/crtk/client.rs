//! Any controller as a CRTK client: it reads a device's `observation` and
//! `measured_cf`, puts its own shield ([`super::guard::ClientShield`]) in
//! front of the controller, and publishes the filtered `servo_cv` with,
//! beside it, the controller's raw command and the shield's intervention.
//!
//! Each state is answered once, with a command stamped as the state; a
//! state the device publishes again (it did not hear the answer) gets the
//! same answer again. The client does not own the clock: against a
//! lock-step device each answer is one step, against a free-running one
//! the device obeys the latest answer until its watchdog runs out.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use ros2_client::{Publisher, Subscription};
use serde::Serialize;

use super::guard::{ClientShield, Filtered};
use super::msg::{self, observation, Time};
use super::{along, drain, nap, topic, twist_along, Network, Participant, WORLD_FRAME};
use crate::config::Config;
use crate::control::Controller;
use crate::env::Env;
use crate::error::{Error, Result};
use crate::record::McapLayout;
use crate::run::eval::{build_controller, Request};

/// What `crtk client` runs.
#[derive(Clone, Debug)]
pub struct ClientOptions {
    /// The namespace of the device (`--ns`).
    pub ns: String,
    /// Where to talk.
    pub network: Network,
    /// The controller, and the environment and seed the device runs (the
    /// client builds the same one to size the controller and to take its
    /// shield's envelope; its episodes are the device's).
    pub request: Request,
    /// Put the shield in front of the controller (`--no-shield` clears it).
    pub shield: bool,
    /// The longest silence of the device, s: past it the client stops
    /// commanding (the device's watchdog or lock-step wait then stops the
    /// blade) and ends with an error.
    pub timeout_s: f64,
}

/// One episode the client drove.
#[derive(Clone, Debug, Default, Serialize)]
pub struct ClientEpisode {
    /// The device's episode number.
    pub episode: usize,
    /// States answered.
    pub commands: usize,
    /// Commands the client's shield changed.
    pub interventions: usize,
    /// States with a measurement that was not finite or not in the world
    /// frame: answered with a stop.
    pub bad_states: usize,
    /// The device said the episode is over.
    pub ended: bool,
}

/// What the client did.
#[derive(Clone, Debug, Default, Serialize)]
pub struct ClientReport {
    /// The namespace.
    pub namespace: String,
    /// The controller.
    pub controller: String,
    /// The shield was in front of it.
    pub shield: bool,
    /// The episodes, in the order driven.
    pub episodes: Vec<ClientEpisode>,
    /// States published again by the device and answered again.
    pub repeated_answers: usize,
    /// Messages that could not be decoded (skipped).
    pub malformed_messages: usize,
    /// The first malformed message's error.
    pub malformed_reason: Option<String>,
    /// The device's last operating state.
    pub device_state: Option<String>,
}

/// The topics a client reads and publishes.
struct ClientBus {
    part: Participant,
    obs: Subscription<msg::Float64MultiArray>,
    cf: Subscription<msg::WrenchStamped>,
    state: Subscription<msg::OperatingState>,
    servo: Publisher<msg::TwistStamped>,
    raw: Publisher<msg::TwistStamped>,
    intervention: Publisher<msg::StringMsg>,
}

impl ClientBus {
    fn new(network: &Network, ns: &str) -> Result<Self> {
        use msg::types as t;
        let mut part = Participant::new(network, ns, "neuroretract_client")?;
        Ok(Self {
            obs: part.subscription(topic::OBSERVATION, t::FLOAT64_MULTI_ARRAY)?,
            cf: part.subscription(topic::MEASURED_CF, t::WRENCH_STAMPED)?,
            state: part.subscription(topic::OPERATING_STATE, t::OPERATING_STATE)?,
            servo: part.publisher(topic::SERVO_CV, t::TWIST_STAMPED)?,
            raw: part.publisher(topic::RAW_SERVO_CV, t::TWIST_STAMPED)?,
            intervention: part.publisher(topic::INTERVENTION, t::STRING)?,
            part,
        })
    }

    fn failed(&self, e: impl std::fmt::Debug) -> Error {
        Error::Failed {
            what: format!("crtk client {}", self.part.namespace()),
            message: format!("publishing: {e:?}"),
        }
    }

    /// Publish the answer to the state stamped `stamp`.
    fn answer(&self, stamp: Time, axis: [f64; 3], f: &Filtered) -> Result<()> {
        let why = f.why.map_or(String::new(), |w| w.name().to_string());
        self.raw
            .publish(twist_along(stamp, axis, f.raw_m_s))
            .map_err(|e| self.failed(e))?;
        self.intervention
            .publish(msg::StringMsg { data: why })
            .map_err(|e| self.failed(e))?;
        self.servo
            .publish(twist_along(stamp, axis, f.v_m_s))
            .map_err(|e| self.failed(e))
    }
}

/// The measured forces heard lately, by stamp: along the axis, N, or NaN
/// for a wrench in a frame other than `world`.
struct Forces {
    recent: VecDeque<(Time, f64)>,
}

impl Forces {
    const KEPT: usize = 256;

    fn push(&mut self, m: &msg::WrenchStamped, axis: [f64; 3]) {
        let f = if m.header.frame_id == WORLD_FRAME {
            along(m.wrench.force, axis)
        } else {
            f64::NAN
        };
        if self.recent.len() == Self::KEPT {
            self.recent.pop_front();
        }
        self.recent.push_back((m.header.stamp, f));
    }

    fn at(&self, stamp: Time) -> Option<f64> {
        self.recent
            .iter()
            .rev()
            .find(|(s, _)| *s == stamp)
            .map(|(_, f)| *f)
    }
}

/// Drive the device on `ns` with the controller of `options.request` on
/// `config`'s task, until the device says it is done (`DISABLED` or
/// `FAULT`), or falls silent (an error naming the namespace and the
/// silence, after the client stopped commanding).
pub fn run_client(config: &Config, options: &ClientOptions) -> Result<ClientReport> {
    if !(options.timeout_s.is_finite() && options.timeout_s > 0.0) {
        return Err(Error::invalid(
            "--timeout-s",
            options.timeout_s,
            "must be a positive number of seconds",
        ));
    }
    let request = &options.request;
    let suite = crate::bench::suite_of(config);
    let mut env = request.env.build(config, request.urdf.as_deref())?.boxed();
    let mut controller = build_controller(request, config, suite, env.as_ref())?;
    let layout = match env.as_arm_mut() {
        Some(arm) => McapLayout::arm(arm.world()),
        None => McapLayout::kinematic(),
    };
    let axis = layout.axis;
    let bus = ClientBus::new(&options.network, &options.ns)?;
    let mut report = ClientReport {
        namespace: bus.part.namespace().to_string(),
        controller: request.controller.name(),
        shield: options.shield,
        ..Default::default()
    };
    let mut forces = Forces {
        recent: VecDeque::new(),
    };
    let mut shield: Option<ClientShield> = None;
    // The newest state not answered yet, and the last answer.
    let mut pending: Option<observation::Observed> = None;
    let mut answered: Option<(Time, Filtered)> = None;
    let mut finished = false;
    let timeout = Duration::from_secs_f64(options.timeout_s);
    let mut heard_at = Instant::now();
    let mut heard_any = false;
    loop {
        let mut why = None;
        for m in drain(&bus.cf, &mut report.malformed_messages, &mut why) {
            forces.push(&m, axis);
        }
        for m in drain(&bus.obs, &mut report.malformed_messages, &mut why) {
            heard_at = Instant::now();
            heard_any = true;
            let o = match observation::decode(&m.data) {
                Ok(o) => o,
                Err(e) => {
                    report.malformed_messages += 1;
                    why.get_or_insert(format!("observation: {e}"));
                    continue;
                }
            };
            match &answered {
                Some((s, f)) if *s == o.stamp => {
                    // The device did not hear the answer: say it again.
                    report.repeated_answers += 1;
                    bus.answer(*s, axis, f)?;
                }
                Some((s, _)) if *s > o.stamp => {}
                _ => {
                    if pending.as_ref().is_none_or(|p| p.stamp < o.stamp) {
                        pending = Some(o);
                    }
                }
            }
        }
        for s in drain(&bus.state, &mut report.malformed_messages, &mut why) {
            heard_at = Instant::now();
            heard_any = true;
            finished |= s.state == "DISABLED" || s.state == "FAULT";
            report.device_state = Some(s.state);
        }
        if report.malformed_reason.is_none() {
            if let Some(w) = &why {
                eprintln!(
                    "crtk client {}: a malformed message was skipped: {w}",
                    report.namespace
                );
            }
            report.malformed_reason = why;
        }
        if let Some(o) = pending.take() {
            match forces.at(o.stamp) {
                None => pending = Some(o),
                Some(force_n) => {
                    let f = answer_state(
                        &o,
                        force_n,
                        options,
                        env.as_mut(),
                        controller.as_mut(),
                        &mut shield,
                        &mut report,
                    );
                    if let Some(f) = f {
                        bus.answer(o.stamp, axis, &f)?;
                        answered = Some((o.stamp, f));
                    } else {
                        answered = Some((o.stamp, Filtered::stop()));
                    }
                }
            }
        }
        if finished && pending.is_none() {
            return Ok(report);
        }
        if heard_at.elapsed() > timeout {
            return Err(Error::Failed {
                what: format!("crtk client {}", report.namespace),
                message: if heard_any {
                    format!(
                        "the device fell silent for {} s; the client stopped commanding (the \
                         device's watchdog stops the blade)",
                        options.timeout_s
                    )
                } else {
                    format!(
                        "no device answered on {} within {} s (is the namespace, the domain \
                         or the network interface the device's?)",
                        report.namespace, options.timeout_s
                    )
                },
            });
        }
        nap();
    }
}

impl Filtered {
    fn stop() -> Self {
        Self {
            raw_m_s: 0.0,
            v_m_s: 0.0,
            why: None,
        }
    }
}

/// The command for state `o` (its measured force `force_n` along the axis,
/// from `measured_cf`), or None for the state that ends an episode.
fn answer_state(
    o: &observation::Observed,
    force_n: f64,
    options: &ClientOptions,
    env: &mut dyn Env,
    controller: &mut dyn Controller,
    shield: &mut Option<ClientShield>,
    report: &mut ClientReport,
) -> Option<Filtered> {
    let new_episode = report
        .episodes
        .last()
        .is_none_or(|e| e.episode != o.episode);
    if new_episode {
        report.episodes.push(ClientEpisode {
            episode: o.episode,
            ..Default::default()
        });
        controller.reset();
        *shield = options.shield.then(|| {
            // The envelope the device's environment holds for this episode
            // (widened to its patient when the tissue is drawn).
            let seed = options.request.seed.wrapping_add(o.episode as u64);
            env.reset(seed);
            ClientShield::of_env(env)
        });
    }
    let e = report.episodes.last_mut()?;
    if o.done {
        e.ended = true;
        return None;
    }
    e.commands += 1;
    let mut obs = o.obs;
    obs.force_n = force_n;
    if !(obs.x_m.is_finite() && force_n.is_finite()) {
        e.bad_states += 1;
        return Some(Filtered::stop());
    }
    let raw = controller.act(&obs);
    let f = match shield {
        Some(s) => s.filter(obs.x_m, force_n, raw),
        None => Filtered {
            raw_m_s: raw,
            v_m_s: raw,
            why: None,
        },
    };
    e.interventions += usize::from(f.why.is_some());
    Some(f)
}
