//! The CRTK interface over ROS 2 (the `crtk` feature): the co-simulation
//! as a CRTK device ([`device`]), and any controller, with the shield in
//! front of it, as a CRTK client ([`client`]). Pure Rust: DDS from
//! `rustdds`, ROS 2's topic and type naming from `ros2-client`; no ROS
//! installation.
//!
//! Topics, under the namespace `/NS` (ROS 2 names, `rt/NS/...` on the
//! DDS wire):
//! - the device publishes `measured_cf` (WrenchStamped: the sensed force
//!   along the retraction axis), `measured_cp` (PoseStamped: the blade's
//!   face centre), `measured_cv` (TwistStamped: its speed over the last
//!   step), `measured_js` (JointState: the URDF joints, arm only),
//!   `operating_state` (crtk_msgs/OperatingState) and `observation`
//!   (Float64MultiArray, [`msg::observation`]: the target and what the
//!   task's controllers read beside the measurements);
//! - it obeys `servo_cv` (TwistStamped: the blade's speed along the axis,
//!   frame `world`) through its shield;
//! - the client publishes `servo_cv`, and beside it `shield/raw_servo_cv`
//!   (the controller's command before its shield) and
//!   `shield/intervention` (std_msgs/String: why its shield changed the
//!   command, empty when it did not).
//!
//! Every message is stamped with the simulated time of the state it
//! describes (step `k` at `k Ts`); a command carries the stamp of the
//! measurement it answers, which is how the lock-step clock pairs them.

pub mod client;
pub mod device;
pub mod guard;
pub mod msg;

use std::net::IpAddr;
use std::time::Duration;

use ros2_client::{
    qos::{Durability, History, WhenFull},
    Context, MessageTypeName, Name, Node, NodeName, NodeOptions, Publisher, QosProfile,
    Subscription,
};
use serde::{de::DeserializeOwned, Serialize};

use crate::error::{Error, Result};

pub use client::{run_client, ClientOptions, ClientReport};
pub use device::{run_device, Clock, DeviceOptions, DeviceReport};
pub use guard::{guarded_rollout, ClientShield, Guarded};

/// The CRTK topic names, relative to the namespace.
pub mod topic {
    /// WrenchStamped: the measured force.
    pub const MEASURED_CF: &str = "measured_cf";
    /// PoseStamped: the measured pose.
    pub const MEASURED_CP: &str = "measured_cp";
    /// TwistStamped: the measured velocity.
    pub const MEASURED_CV: &str = "measured_cv";
    /// JointState: the measured joints.
    pub const MEASURED_JS: &str = "measured_js";
    /// crtk_msgs/OperatingState.
    pub const OPERATING_STATE: &str = "operating_state";
    /// TwistStamped: the velocity command.
    pub const SERVO_CV: &str = "servo_cv";
    /// PoseStamped: the position command (the device's blade face centre
    /// on the retraction line, reached in one control period).
    pub const SERVO_CP: &str = "servo_cp";
    /// Float64MultiArray: the task's observation ([`super::msg::observation`]).
    pub const OBSERVATION: &str = "observation";
    /// TwistStamped: the client's controller's command before its shield.
    pub const RAW_SERVO_CV: &str = "shield/raw_servo_cv";
    /// std_msgs/String: why the client's shield changed the command.
    pub const INTERVENTION: &str = "shield/intervention";
}

/// The frame every pose, wrench and twist is in.
pub const WORLD_FRAME: &str = "world";

/// Where the DDS participant talks: the ROS 2 domain and the network
/// interfaces.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Network {
    /// The ROS 2 domain (`ROS_DOMAIN_ID`), 0 to 232.
    pub domain_id: u16,
    /// The addresses of the interfaces to use for discovery and data
    /// (empty: every interface).
    pub interfaces: Vec<IpAddr>,
}

/// `ns` as an absolute ROS 2 namespace (`/NS`), or an error naming `--ns`.
pub fn namespace(ns: &str) -> Result<String> {
    let trimmed = ns.trim_matches('/');
    let bad = |reason: &str| Err(Error::invalid("--ns", ns, reason.to_string()));
    if trimmed.is_empty() {
        return bad("must name a namespace, such as `retractor`");
    }
    for part in trimmed.split('/') {
        let first = part.chars().next();
        if !first.is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
            || !part.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
        {
            return bad(
                "a ROS 2 namespace: names of letters, digits and `_` that do not start with \
                 a digit, separated by `/`",
            );
        }
    }
    Ok(format!("/{trimmed}"))
}

/// Reliable, volatile, the last `depth` samples: every topic's QoS.
fn qos(depth: usize) -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth })
}

/// One ROS 2 node in a namespace.
pub struct Participant {
    node: Node,
    ns: String,
    /// Keeps the DDS participant alive.
    _context: Context,
}

fn dds_error(what: &str, e: impl std::fmt::Debug) -> Error {
    Error::Failed {
        what: what.to_string(),
        message: format!("{e:?}"),
    }
}

impl Participant {
    /// A node `node_name` in namespace `ns` (checked by [`namespace`]) on
    /// `network`.
    pub fn new(network: &Network, ns: &str, node_name: &str) -> Result<Self> {
        let ns = namespace(ns)?;
        if network.domain_id > 232 {
            return Err(Error::invalid(
                "--domain",
                network.domain_id,
                "a ROS 2 domain is 0 to 232",
            ));
        }
        let mut builder = rustdds::DomainParticipantBuilder::new(network.domain_id);
        if !network.interfaces.is_empty() {
            builder = builder.with_only_networks(network.interfaces.iter().copied());
        }
        let participant = builder
            .build()
            .map_err(|e| dds_error("the DDS participant", e))?;
        let context = Context::from_domain_participant(participant)
            .map_err(|e| dds_error("the ROS 2 context", e))?;
        let name = NodeName::new(&ns, node_name).map_err(|e| {
            Error::invalid("--ns", &ns, format!("not a ROS 2 node namespace: {e:?}"))
        })?;
        let node = context
            .new_node(name, NodeOptions::new().enable_rosout(false))
            .map_err(|e| dds_error("the ROS 2 node", e))?;
        Ok(Self {
            node,
            ns,
            _context: context,
        })
    }

    /// The namespace, `/NS`.
    pub fn namespace(&self) -> &str {
        &self.ns
    }

    fn topic(&mut self, name: &str, ty: msg::TypeName, depth: usize) -> Result<rustdds::Topic> {
        let (dir, base) = match name.rsplit_once('/') {
            Some((d, b)) => (format!("{}/{d}", self.ns), b),
            None => (self.ns.clone(), name),
        };
        let full = Name::new(&dir, base)
            .map_err(|e| Error::invalid("topic", format!("{dir}/{base}"), format!("{e:?}")))?;
        self.node
            .create_topic(&full, MessageTypeName::new(ty.0, ty.1), &qos(depth))
            .map_err(|e| dds_error(&format!("topic {dir}/{base}"), e))
    }

    /// A publisher of `ty` on `name` (relative to the namespace).
    pub fn publisher<M: Serialize>(
        &mut self,
        name: &str,
        ty: msg::TypeName,
    ) -> Result<Publisher<M>> {
        let t = self.topic(name, ty, 64)?;
        self.node
            .create_publisher(&t, None)
            .map_err(|e| dds_error(&format!("publisher {name}"), e))
    }

    /// A subscription to `ty` on `name` (relative to the namespace).
    pub fn subscription<M: DeserializeOwned + 'static>(
        &mut self,
        name: &str,
        ty: msg::TypeName,
    ) -> Result<Subscription<M>> {
        let t = self.topic(name, ty, 64)?;
        self.node
            .create_subscription(&t, None)
            .map_err(|e| dds_error(&format!("subscription {name}"), e))
    }
}

/// Take every sample `sub` holds; malformed ones are counted in `bad` and
/// the first's reason kept in `why` (never a panic).
pub fn drain<M: DeserializeOwned + 'static>(
    sub: &Subscription<M>,
    bad: &mut usize,
    why: &mut Option<String>,
) -> Vec<M> {
    let mut out = Vec::new();
    // Bounded: a flood cannot hold a step forever.
    for _ in 0..4096 {
        match sub.take() {
            Ok(Some((m, _))) => out.push(m),
            Ok(None) => break,
            Err(e) => {
                *bad += 1;
                why.get_or_insert_with(|| format!("{e}"));
            }
        }
    }
    out
}

/// A short sleep between polls of the subscriptions, s.
pub const POLL_S: f64 = 2e-4;

fn nap() {
    std::thread::sleep(Duration::from_secs_f64(POLL_S));
}

/// A header stamped `stamp` in the world frame.
pub fn header(stamp: msg::Time) -> msg::Header {
    msg::Header {
        stamp,
        frame_id: WORLD_FRAME.to_string(),
    }
}

/// A twist along `axis` at `v` (m/s), stamped.
pub fn twist_along(stamp: msg::Time, axis: [f64; 3], v: f64) -> msg::TwistStamped {
    msg::TwistStamped {
        header: header(stamp),
        twist: msg::Twist {
            linear: msg::Vector3::of(axis.map(|a| a * v)),
            angular: msg::Vector3::default(),
        },
    }
}

/// The component of `v` along `axis`.
pub fn along(v: msg::Vector3, axis: [f64; 3]) -> f64 {
    v.x * axis[0] + v.y * axis[1] + v.z * axis[2]
}
