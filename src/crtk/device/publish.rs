//! What the device publishes: its topics, the state of a step and its messages.

use crate::crtk::msg::{self, observation, Time};
use crate::crtk::{header, topic, twist_along, Network, Participant};
use crate::env::{Env, Obs};
use crate::error::{Error, Result};
use crate::record::McapLayout;
use ros2_client::{Publisher, Subscription};

/// The topics a device publishes and reads.
pub(super) struct DeviceBus {
    pub(super) part: Participant,
    pub(super) cf: Publisher<msg::WrenchStamped>,
    pub(super) cp: Publisher<msg::PoseStamped>,
    pub(super) cv: Publisher<msg::TwistStamped>,
    pub(super) js: Publisher<msg::JointState>,
    pub(super) state: Publisher<msg::OperatingState>,
    pub(super) obs: Publisher<msg::Float64MultiArray>,
    pub(super) servo: Subscription<msg::TwistStamped>,
    pub(super) servo_cp: Subscription<msg::PoseStamped>,
}

impl DeviceBus {
    pub(super) fn new(network: &Network, ns: &str) -> Result<Self> {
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

    pub(super) fn operating_state(&self, stamp: Time, state: &str) -> Result<()> {
        let m = msg::OperatingState {
            header: header(stamp),
            state: state.to_string(),
            is_homed: true,
            is_busy: state == "ENABLED",
        };
        self.state.publish(m).map_err(|e| self.failed(e))
    }

    pub(super) fn failed(&self, e: impl std::fmt::Debug) -> Error {
        Error::Failed {
            what: format!("crtk device {}", self.part.namespace()),
            message: format!("publishing: {e:?}"),
        }
    }
}

/// One published state.
pub(super) struct State<'a> {
    pub(super) episode: usize,
    pub(super) step: usize,
    pub(super) obs: &'a Obs,
    /// The sensed speed over that step along the axis, m/s: the sensed
    /// position's change over the control period, as the MCAP episode's
    /// `measured_cv` (0 at the episode's start).
    pub(super) sensed_v_m_s: f64,
    pub(super) done: bool,
    /// The stamp of the command that step obeyed (NaN: none).
    pub(super) command_stamp_s: f64,
}

/// The measured state's messages, published.
pub(super) struct Publishing {
    pub(super) layout: McapLayout,
    pub(super) ts_s: f64,
}

impl Publishing {
    pub(super) fn stamp(&self, step: usize, t0_s: f64) -> Time {
        Time::of_s(t0_s + step as f64 * self.ts_s).unwrap_or_default()
    }

    pub(super) fn publish(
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
