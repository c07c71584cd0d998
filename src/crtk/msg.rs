//! The ROS 2 messages the CRTK interface sends, as serde structures in
//! their `.msg` field order (ROS 2's CDR is the fields in order, so these
//! are the wire format), with their ROS 2 type names.

use serde::{Deserialize, Serialize};

/// A ROS 2 type name, `package/msg/Type`, as `(package, Type)`.
pub type TypeName = (&'static str, &'static str);

/// `builtin_interfaces/msg/Time`.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize,
)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds, `0..1e9`.
    pub nanosec: u32,
}

impl Time {
    /// `t_s` (s, `>= 0`) to the nanosecond, rounded; None when it does not
    /// fit (negative, not finite, past 2038).
    pub fn of_s(t_s: f64) -> Option<Self> {
        if !(t_s.is_finite() && t_s >= 0.0 && t_s < i32::MAX as f64) {
            return None;
        }
        let ns = (t_s * 1e9).round() as u64;
        Some(Self {
            sec: (ns / 1_000_000_000) as i32,
            nanosec: (ns % 1_000_000_000) as u32,
        })
    }

    /// The time in seconds.
    pub fn seconds(self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }
}

/// `std_msgs/msg/Header`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// The time the data is for.
    pub stamp: Time,
    /// The frame the data is in.
    pub frame_id: String,
}

/// `geometry_msgs/msg/Vector3` (and `Point`, the same fields).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

impl Vector3 {
    /// From an array.
    pub fn of(v: [f64; 3]) -> Self {
        Self {
            x: v[0],
            y: v[1],
            z: v[2],
        }
    }

    /// As an array.
    pub fn array(self) -> [f64; 3] {
        [self.x, self.y, self.z]
    }

    /// Whether every component is finite.
    pub fn is_finite(self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.z.is_finite()
    }
}

/// `geometry_msgs/msg/Quaternion`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

/// `geometry_msgs/msg/Pose`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position, m.
    pub position: Vector3,
    /// Orientation.
    pub orientation: Quaternion,
}

/// `geometry_msgs/msg/PoseStamped`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseStamped {
    /// Stamp and frame.
    pub header: Header,
    /// The pose.
    pub pose: Pose,
}

/// `geometry_msgs/msg/Wrench`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Wrench {
    /// Force, N.
    pub force: Vector3,
    /// Torque, N m.
    pub torque: Vector3,
}

/// `geometry_msgs/msg/WrenchStamped`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct WrenchStamped {
    /// Stamp and frame.
    pub header: Header,
    /// The wrench.
    pub wrench: Wrench,
}

/// `geometry_msgs/msg/Twist`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    /// Linear velocity, m/s.
    pub linear: Vector3,
    /// Angular velocity, rad/s.
    pub angular: Vector3,
}

/// `geometry_msgs/msg/TwistStamped`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TwistStamped {
    /// Stamp and frame.
    pub header: Header,
    /// The twist.
    pub twist: Twist,
}

/// `sensor_msgs/msg/JointState`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct JointState {
    /// Stamp and frame.
    pub header: Header,
    /// Joint names (URDF).
    pub name: Vec<String>,
    /// Positions, rad or m.
    pub position: Vec<f64>,
    /// Velocities, rad/s or m/s (empty: not measured).
    pub velocity: Vec<f64>,
    /// Efforts, N m or N (empty: not measured).
    pub effort: Vec<f64>,
}

/// `crtk_msgs/msg/OperatingState`: `state` is one of CRTK's `DISABLED`,
/// `ENABLED`, `PAUSED`, `FAULT`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct OperatingState {
    /// Stamp and frame.
    pub header: Header,
    /// The state.
    pub state: String,
    /// The device is homed.
    pub is_homed: bool,
    /// The device is executing a trajectory.
    pub is_busy: bool,
}

/// `std_msgs/msg/MultiArrayDimension`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MultiArrayDimension {
    /// What the dimension holds.
    pub label: String,
    /// Its size.
    pub size: u32,
    /// Its stride.
    pub stride: u32,
}

/// `std_msgs/msg/MultiArrayLayout`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MultiArrayLayout {
    /// The dimensions.
    pub dim: Vec<MultiArrayDimension>,
    /// Padding before the data.
    pub data_offset: u32,
}

/// `std_msgs/msg/Float64MultiArray`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Float64MultiArray {
    /// The layout.
    pub layout: MultiArrayLayout,
    /// The values.
    pub data: Vec<f64>,
}

/// `std_msgs/msg/String`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StringMsg {
    /// The text.
    pub data: String,
}

/// The ROS 2 type names.
pub mod types {
    use super::TypeName;
    /// `geometry_msgs/msg/WrenchStamped`.
    pub const WRENCH_STAMPED: TypeName = ("geometry_msgs", "WrenchStamped");
    /// `geometry_msgs/msg/PoseStamped`.
    pub const POSE_STAMPED: TypeName = ("geometry_msgs", "PoseStamped");
    /// `geometry_msgs/msg/TwistStamped`.
    pub const TWIST_STAMPED: TypeName = ("geometry_msgs", "TwistStamped");
    /// `sensor_msgs/msg/JointState`.
    pub const JOINT_STATE: TypeName = ("sensor_msgs", "JointState");
    /// `crtk_msgs/msg/OperatingState`.
    pub const OPERATING_STATE: TypeName = ("crtk_msgs", "OperatingState");
    /// `std_msgs/msg/Float64MultiArray`.
    pub const FLOAT64_MULTI_ARRAY: TypeName = ("std_msgs", "Float64MultiArray");
    /// `std_msgs/msg/String`.
    pub const STRING: TypeName = ("std_msgs", "String");
}

macro_rules! messages {
    ($($t:ty),*) => { $(impl ros2_client::Message for $t {})* };
}
messages!(
    PoseStamped,
    WrenchStamped,
    TwistStamped,
    JointState,
    OperatingState,
    Float64MultiArray,
    StringMsg
);

/// The observation a device publishes beside the CRTK topics
/// (`observation`, a `Float64MultiArray`): what the task's controllers
/// read besides the measured force and pose (the target, the policy's
/// features, what the operating room shows), in this order.
pub mod observation {
    use crate::env::{Obs, SurgeryNow, MAX_OBS};

    /// The episode, from 0.
    pub const EPISODE: usize = 0;
    /// The step within it, from 0 (the state after `STEP` steps).
    pub const STEP: usize = 1;
    /// Measured displacement along the retraction axis, m.
    pub const X_M: usize = 2;
    /// Measured force along the axis, N.
    pub const FORCE_N: usize = 3;
    /// The episode's target, m.
    pub const X_D_M: usize = 4;
    /// The number of features in use.
    pub const DIM: usize = 5;
    /// The features, [`MAX_OBS`] of them (the first `DIM` in use).
    pub const FEATURES: usize = 6;
    /// 1 on the surgery benchmark (the next four are then set), else 0.
    pub const SURGERY: usize = FEATURES + MAX_OBS;
    /// Time since the start, s.
    pub const T_S: usize = SURGERY + 1;
    /// 1 when the surgeon needs the exposure.
    pub const DEMAND: usize = SURGERY + 2;
    /// Mean arterial pressure, mmHg.
    pub const MEAN_ARTERIAL_MMHG: usize = SURGERY + 3;
    /// The exposure needed, m.
    pub const EXPOSURE_M: usize = SURGERY + 4;
    /// 1 when the episode is over (this is its last state).
    pub const DONE: usize = SURGERY + 5;
    /// Stamp (s) of the `servo_cv` command the step that led here obeyed;
    /// NaN when there was none (the first state, the watchdog's stop).
    pub const COMMAND_STAMP_S: usize = SURGERY + 6;
    /// The state's stamp (the one its `measured_cf` carries): seconds.
    pub const STAMP_SEC: usize = SURGERY + 7;
    /// The state's stamp: nanoseconds past them.
    pub const STAMP_NANOSEC: usize = SURGERY + 8;
    /// The surgery's flow monitor reading (fraction of baseline flow); NaN
    /// when the task has none or the state is not a surgery's.
    pub const FLOW_FRACTION: usize = SURGERY + 9;
    /// The length.
    pub const LEN: usize = SURGERY + 10;
    /// The labels, in order, for the layout's one dimension.
    pub const LABEL: &str = "episode,step,x_m,force_n,x_d_m,dim,features[8],surgery,t_s,demand,\
                             mean_arterial_mmhg,exposure_m,done,command_stamp_s,stamp_sec,\
                             stamp_nanosec,flow_fraction";

    /// A state as the `observation` topic carries it.
    #[derive(Clone, Debug, PartialEq)]
    pub struct Observed {
        /// The episode, from 0.
        pub episode: usize,
        /// The step within it.
        pub step: usize,
        /// What the controller reads.
        pub obs: Obs,
        /// The episode is over.
        pub done: bool,
        /// Its stamp.
        pub stamp: super::Time,
    }

    /// The data of `obs`, at `step` of `episode`.
    pub fn encode(
        episode: usize,
        step: usize,
        obs: &Obs,
        done: bool,
        command_stamp_s: f64,
        stamp: super::Time,
    ) -> Vec<f64> {
        let mut d = vec![0.0; LEN];
        d[EPISODE] = episode as f64;
        d[STEP] = step as f64;
        d[X_M] = obs.x_m;
        d[FORCE_N] = obs.force_n;
        d[X_D_M] = obs.x_d_m;
        d[DIM] = obs.dim as f64;
        d[FEATURES..FEATURES + MAX_OBS].copy_from_slice(&obs.features);
        d[FLOW_FRACTION] = f64::NAN;
        if let Some(s) = obs.surgery {
            d[SURGERY] = 1.0;
            d[FLOW_FRACTION] = s.flow_fraction.unwrap_or(f64::NAN);
            d[T_S] = s.t_s;
            d[DEMAND] = f64::from(u8::from(s.demand));
            d[MEAN_ARTERIAL_MMHG] = s.mean_arterial_mmhg;
            d[EXPOSURE_M] = s.exposure_m;
        }
        d[DONE] = f64::from(u8::from(done));
        d[COMMAND_STAMP_S] = command_stamp_s;
        d[STAMP_SEC] = f64::from(stamp.sec);
        d[STAMP_NANOSEC] = f64::from(stamp.nanosec);
        d
    }

    /// The state in `d`; an error names what is wrong with it.
    pub fn decode(d: &[f64]) -> Result<Observed, String> {
        if d.len() != LEN {
            return Err(format!("has {} values, not {LEN}", d.len()));
        }
        let count = |i: usize, what: &str| {
            let v = d[i];
            if v.is_finite() && v >= 0.0 && v.fract() == 0.0 && v < 1e15 {
                Ok(v as usize)
            } else {
                Err(format!("{what} = {v} is not a count"))
            }
        };
        let dim = count(DIM, "dim")?;
        if dim > MAX_OBS {
            return Err(format!("dim = {dim} is over {MAX_OBS}"));
        }
        let mut features = [0.0; MAX_OBS];
        features.copy_from_slice(&d[FEATURES..FEATURES + MAX_OBS]);
        let surgery = (d[SURGERY] == 1.0).then_some(SurgeryNow {
            t_s: d[T_S],
            demand: d[DEMAND] == 1.0,
            mean_arterial_mmhg: d[MEAN_ARTERIAL_MMHG],
            exposure_m: d[EXPOSURE_M],
            flow_fraction: (!d[FLOW_FRACTION].is_nan()).then_some(d[FLOW_FRACTION]),
        });
        let obs = Obs {
            x_m: d[X_M],
            force_n: d[FORCE_N],
            x_d_m: d[X_D_M],
            features,
            dim,
            surgery,
        };
        let sec = count(STAMP_SEC, "stamp_sec")?;
        let nanosec = count(STAMP_NANOSEC, "stamp_nanosec")?;
        if sec > i32::MAX as usize || nanosec >= 1_000_000_000 {
            return Err(format!("the stamp {sec} s {nanosec} ns is out of range"));
        }
        let flag = |i: usize, what: &str| match d[i] {
            0.0 => Ok(false),
            1.0 => Ok(true),
            v => Err(format!("{what} = {v} is not 0 or 1")),
        };
        let done = flag(DONE, "done")?;
        flag(SURGERY, "surgery")?;
        Ok(Observed {
            episode: count(EPISODE, "episode")?,
            step: count(STEP, "step")?,
            obs,
            done,
            stamp: super::Time {
                sec: sec as i32,
                nanosec: nanosec as u32,
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_observation_round_trips_to_the_bit() {
        let mut features = [0.0; crate::env::MAX_OBS];
        features[..3].copy_from_slice(&[0.1, -0.7, 1.0 / 3.0]);
        let obs = crate::env::Obs {
            x_m: 1.234_567_890_123e-3,
            force_n: 0.1 + 0.2,
            x_d_m: 0.01,
            features,
            dim: 3,
            surgery: Some(crate::env::SurgeryNow {
                t_s: 12.0,
                demand: true,
                mean_arterial_mmhg: 85.5,
                exposure_m: 7e-3,
                flow_fraction: Some(0.8),
            }),
        };
        let stamp = Time {
            sec: 3,
            nanosec: 400_000_001,
        };
        let d = observation::encode(2, 17, &obs, false, 0.34, stamp);
        let back = observation::decode(&d).unwrap();
        assert_eq!((back.episode, back.step, back.stamp), (2, 17, stamp));
        assert_eq!(back.obs, obs);
        assert!(!back.done);
        assert!(observation::decode(&d[1..]).is_err());
        let mut bad = d.clone();
        bad[observation::DIM] = 99.0;
        assert!(observation::decode(&bad).unwrap_err().contains("dim"));
    }

    /// The bytes `ros2-client` sends for `m` (CDR, little-endian, with
    /// its encapsulation header).
    fn wire<M: Serialize>(m: &M) -> Vec<u8> {
        let mut out = vec![0x00, 0x01, 0x00, 0x00];
        rustdds::serialization::to_writer_with_rep_id(
            &mut out,
            m,
            rustdds::RepresentationIdentifier::CDR_LE,
        )
        .unwrap();
        out
    }

    #[test]
    fn the_wire_format_is_the_mcap_writers_cdr() {
        use crate::record::{CdrWriter, Stamp};
        let stamp = Time {
            sec: 3,
            nanosec: 20_000_001,
        };
        let mcap_stamp = Stamp::of_s(stamp.seconds()).unwrap();
        assert_eq!((mcap_stamp.sec, mcap_stamp.nanosec), (3, 20_000_001));
        let h = Header {
            stamp,
            frame_id: "world".into(),
        };
        let wrench = WrenchStamped {
            header: h.clone(),
            wrench: Wrench {
                force: Vector3::of([1.5, -2.0, 0.1]),
                torque: Vector3::default(),
            },
        };
        let mut w = CdrWriter::new();
        w.header(mcap_stamp, "world");
        w.xyz([1.5, -2.0, 0.1]);
        w.xyz([0.0; 3]);
        assert_eq!(wire(&wrench), w.finish());

        let pose = PoseStamped {
            header: h.clone(),
            pose: Pose {
                position: Vector3::of([0.01, 0.0, -0.5]),
                orientation: Quaternion {
                    x: 0.0,
                    y: 0.5,
                    z: 0.0,
                    w: 0.75_f64.sqrt(),
                },
            },
        };
        let mut w = CdrWriter::new();
        w.header(mcap_stamp, "world");
        w.xyz([0.01, 0.0, -0.5]);
        for q in [0.0, 0.5, 0.0, 0.75_f64.sqrt()] {
            w.f64(q);
        }
        assert_eq!(wire(&pose), w.finish());

        let twist = TwistStamped {
            header: h.clone(),
            twist: Twist {
                linear: Vector3::of([2e-3, 0.0, 0.0]),
                angular: Vector3::default(),
            },
        };
        let mut w = CdrWriter::new();
        w.header(mcap_stamp, "world");
        w.xyz([2e-3, 0.0, 0.0]);
        w.xyz([0.0; 3]);
        assert_eq!(wire(&twist), w.finish());

        let js = JointState {
            header: h,
            name: vec!["shoulder".into(), "elbow_joint".into()],
            position: vec![0.1, -0.2],
            velocity: vec![1.0, 2.0],
            effort: Vec::new(),
        };
        let mut w = CdrWriter::new();
        w.header(mcap_stamp, "world");
        w.u32(2);
        w.string("shoulder");
        w.string("elbow_joint");
        w.f64_seq(&[0.1, -0.2]);
        w.f64_seq(&[1.0, 2.0]);
        w.f64_seq(&[]);
        assert_eq!(wire(&js), w.finish());
    }

    #[test]
    fn a_stamp_is_exact_to_the_nanosecond() {
        let t = Time::of_s(12.345_678_9).unwrap();
        assert_eq!((t.sec, t.nanosec), (12, 345_678_900));
        assert_eq!(Time::of_s(-1.0), None);
        assert_eq!(Time::of_s(f64::NAN), None);
    }
}
