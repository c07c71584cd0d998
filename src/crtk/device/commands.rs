//! What the device obeys: `servo_cv` and `servo_cp` read against the retraction line, refused when malformed, and the wait for the command to a state.

use super::*;
use crate::crtk::msg::Time;
use crate::crtk::{along, drain, nap, WORLD_FRAME};
use crate::env::Env;
use std::time::{Duration, Instant};

/// A command read off `servo_cv` or `servo_cp`: its stamp and the speed
/// along the axis (a refused command is a stop).
pub(super) struct Heard {
    pub(super) stamp: Time,
    pub(super) v_m_s: f64,
    /// A `servo_cp`'s displacement along the axis, m: held by the
    /// free-running clock, its speed is taken again from each step's
    /// measurement.
    pub(super) target_m: Option<f64>,
    pub(super) at: Instant,
}

/// How far off the retraction line a `servo_cp` position may be and still
/// be read as a point on it, m (modelling choice: a micrometre, far under
/// one step of the blade at its top speed and far over the rounding of a
/// point written as origin plus displacement times axis).
pub const OFF_AXIS_TOLERANCE_M: f64 = 1e-6;

/// Where the commands are read against: the retraction line, the measured
/// displacement now (m) and the control period (s).
#[derive(Clone, Copy)]
pub(super) struct Reading {
    pub(super) origin_m: [f64; 3],
    pub(super) axis: [f64; 3],
    pub(super) x_now_m: f64,
    pub(super) ts_s: f64,
}

/// Say a refused command once on stderr and count it.
pub(super) fn refuse(report: &mut DeviceReport, why: std::fmt::Arguments<'_>) {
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
pub(super) fn hear(bus: &DeviceBus, at: &Reading, report: &mut DeviceReport) -> Vec<Heard> {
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

/// Waiting for a command to the state just published.
pub(super) struct Wait<'a> {
    pub(super) bus: &'a DeviceBus,
    pub(super) publishing: &'a Publishing,
    pub(super) at: Reading,
    pub(super) timeout: Duration,
}

impl Wait<'_> {
    /// The first `servo_cv` stamped `stamp`, the state's (any stamp, when
    /// not `matched`); the state is published again every [`RESEND_S`]
    /// until it comes, and after the timeout the episode ends (the blade
    /// stopped).
    pub(super) fn command(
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
