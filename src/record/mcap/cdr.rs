//! The ROS 2 message types written (their `.msg` definitions) and the CDR encoder.

use crate::error::{Error, Result};

/// The ROS 2 types written, with their `.msg` definitions.
pub(super) mod msg {
    pub const TIME: (&str, &str) = ("builtin_interfaces/Time", "int32 sec\nuint32 nanosec\n");
    pub const HEADER: (&str, &str) = (
        "std_msgs/Header",
        "builtin_interfaces/Time stamp\nstring frame_id\n",
    );
    pub const VECTOR3: (&str, &str) =
        ("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z\n");
    pub const POINT: (&str, &str) = ("geometry_msgs/Point", "float64 x\nfloat64 y\nfloat64 z\n");
    pub const QUATERNION: (&str, &str) = (
        "geometry_msgs/Quaternion",
        "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
    );
    pub const POSE: (&str, &str) = (
        "geometry_msgs/Pose",
        "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
    );
    pub const WRENCH: (&str, &str) = (
        "geometry_msgs/Wrench",
        "geometry_msgs/Vector3 force\ngeometry_msgs/Vector3 torque\n",
    );
    pub const TWIST: (&str, &str) = (
        "geometry_msgs/Twist",
        "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n",
    );
    pub const TRANSFORM: (&str, &str) = (
        "geometry_msgs/Transform",
        "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n",
    );
    pub const TRANSFORM_STAMPED: (&str, &str) = (
        "geometry_msgs/TransformStamped",
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n",
    );

    /// A top-level type: its schema name, its definition and its
    /// dependencies (each once).
    pub struct Type {
        pub name: &'static str,
        pub definition: &'static str,
        pub deps: &'static [(&'static str, &'static str)],
    }

    pub const WRENCH_STAMPED: Type = Type {
        name: "geometry_msgs/msg/WrenchStamped",
        definition: "std_msgs/Header header\ngeometry_msgs/Wrench wrench\n",
        deps: &[HEADER, TIME, WRENCH, VECTOR3],
    };
    pub const POSE_STAMPED: Type = Type {
        name: "geometry_msgs/msg/PoseStamped",
        definition: "std_msgs/Header header\ngeometry_msgs/Pose pose\n",
        deps: &[HEADER, TIME, POSE, POINT, QUATERNION],
    };
    pub const TWIST_STAMPED: Type = Type {
        name: "geometry_msgs/msg/TwistStamped",
        definition: "std_msgs/Header header\ngeometry_msgs/Twist twist\n",
        deps: &[HEADER, TIME, TWIST, VECTOR3],
    };
    pub const JOINT_STATE: Type = Type {
        name: "sensor_msgs/msg/JointState",
        definition: "std_msgs/Header header\nstring[] name\nfloat64[] position\n\
                     float64[] velocity\nfloat64[] effort\n",
        deps: &[HEADER, TIME],
    };
    pub const TF_MESSAGE: Type = Type {
        name: "tf2_msgs/msg/TFMessage",
        definition: "geometry_msgs/TransformStamped[] transforms\n",
        deps: &[
            TRANSFORM_STAMPED,
            HEADER,
            TIME,
            TRANSFORM,
            VECTOR3,
            QUATERNION,
        ],
    };
    pub const FLOAT64: Type = Type {
        name: "std_msgs/msg/Float64",
        definition: "float64 data\n",
        deps: &[],
    };
    pub const BOOL: Type = Type {
        name: "std_msgs/msg/Bool",
        definition: "bool data\n",
        deps: &[],
    };

    impl Type {
        /// The schema's text: the definition, then each dependency after a
        /// line of `=` and its `MSG: pkg/Type` line (rosbag2's layout).
        pub fn schema_text(&self) -> String {
            let mut text = self.definition.to_string();
            for (name, def) in self.deps {
                text.push_str(&"=".repeat(80));
                text.push_str("\nMSG: ");
                text.push_str(name);
                text.push('\n');
                text.push_str(def);
            }
            text
        }
    }
}

/// A CDR (XCDR1, little-endian) message being written: the 4-byte
/// encapsulation header, then the fields, each aligned to its size
/// relative to the end of the header.
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        Self::new()
    }
}

impl CdrWriter {
    /// A message with the little-endian CDR header `00 01 00 00`.
    pub fn new() -> Self {
        Self {
            buf: vec![0x00, 0x01, 0x00, 0x00],
        }
    }

    fn align(&mut self, n: usize) {
        while !(self.buf.len() - 4).is_multiple_of(n) {
            self.buf.push(0);
        }
    }

    /// An `int32`.
    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// A `uint32` (also a sequence's or a string's length).
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// A `bool`: one byte, 0 or 1.
    pub fn bool(&mut self, v: bool) {
        self.buf.push(u8::from(v));
    }

    /// A `float64`.
    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// A `string`: its length with the terminating NUL, the bytes, the NUL.
    pub fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }

    /// Three `float64` (a Vector3 or a Point).
    pub fn xyz(&mut self, v: [f64; 3]) {
        v.into_iter().for_each(|x| self.f64(x));
    }

    /// A `float64[]`.
    pub fn f64_seq(&mut self, v: &[f64]) {
        self.u32(v.len() as u32);
        v.iter().for_each(|x| self.f64(*x));
    }

    /// A `std_msgs/Header`: the stamp (`builtin_interfaces/Time`), the frame.
    pub fn header(&mut self, stamp: Stamp, frame_id: &str) {
        self.i32(stamp.sec);
        self.u32(stamp.nanosec);
        self.string(frame_id);
    }

    /// The encoded message.
    pub fn finish(self) -> Vec<u8> {
        self.buf
    }
}

/// A `builtin_interfaces/Time`, and the same instant in ns for the MCAP
/// records' log time.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Stamp {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds past them, below 1e9.
    pub nanosec: u32,
    /// The instant, ns.
    pub ns: u64,
}

impl Stamp {
    /// `t_s` (s, finite, from 0 to `i32::MAX`) rounded to the ns.
    pub fn of_s(t_s: f64) -> Result<Self> {
        if !(t_s.is_finite() && (0.0..=f64::from(i32::MAX)).contains(&t_s)) {
            return Err(Error::invalid(
                "mcap stamp",
                t_s,
                "an episode's time must be finite, from 0 s to 2^31 s",
            ));
        }
        let ns = (t_s * 1e9).round() as u64;
        Ok(Self {
            sec: (ns / 1_000_000_000) as i32,
            nanosec: (ns % 1_000_000_000) as u32,
            ns,
        })
    }
}
