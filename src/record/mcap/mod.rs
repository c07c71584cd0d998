//! Episodes as MCAP files with ROS 2 messages, for Foxglove, PlotJuggler,
//! rerun and rosbag2 (`ros2 bag play` with the MCAP storage plugin).
//!
//! Every message is CDR-encoded (`message_encoding = "cdr"`, the schemas'
//! encoding `ros2msg`, their text the ROS 2 `.msg` definition with its
//! dependencies, as rosbag2 writes them). Topics follow the CRTK names
//! under a namespace ([`DEFAULT_NAMESPACE`]); see [`topic`] (re-exported as
//! `record::mcap_topic`) for each one's
//! type, units and frame. Header stamps are the episode's simulated time
//! (plus the episode's start on the file's clock, [`lay_end_to_end`]);
//! the messages' log and publish times are the same instant, ns.
//!
//! ```no_run
//! use neuroretract::config::Config;
//! use neuroretract::control::{rollout, Eq1};
//! use neuroretract::env::KinematicEnv;
//! use neuroretract::record::{write_mcap, McapEpisode, McapLayout, DEFAULT_NAMESPACE};
//! use neuroretract::task::Preset;
//!
//! let config = Config::preset(Preset::Variational);
//! let mut env = KinematicEnv::new(config.task.clone(), config.tissue.build()?);
//! let r = rollout(&mut env, &mut Eq1::for_task(&config.task), 0);
//! let episodes = [McapEpisode::new(DEFAULT_NAMESPACE, &r, None)];
//! write_mcap(
//!     "runs/eq1.mcap".as_ref(),
//!     false,
//!     &episodes,
//!     &McapLayout::kinematic(),
//!     &Default::default(),
//! )?;
//! # Ok::<(), neuroretract::Error>(())
//! ```

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use super::layout::Frame;
use crate::control::Rollout;
use crate::error::{Error, Result};

mod cdr;
mod robot;

use cdr::msg;
pub use cdr::{CdrWriter, Stamp};
pub use robot::{JointSpec, McapLayout};

/// The namespace of the controller's episodes.
pub const DEFAULT_NAMESPACE: &str = "/neuroretract";

/// The topics of an episode, relative to its namespace (`/tf` is global).
pub mod topic {
    /// `geometry_msgs/msg/WrenchStamped`, frame `world`: the contact force
    /// the force sensor read after the step (N, with the task's noise and
    /// drift: what the controller and the shield were given) as the force
    /// the blade exerts on the fold, along the retraction axis; no torque.
    pub const MEASURED_CF: &str = "measured_cf";
    /// `geometry_msgs/msg/PoseStamped`, frame `world`: the blade's face
    /// centre on the retraction line as the sensors read it (its origin
    /// plus the sensed displacement along its axis, m) and the orientation
    /// the blade is held at.
    pub const MEASURED_CP: &str = "measured_cp";
    /// `geometry_msgs/msg/TwistStamped`, frame `world`: the sensed
    /// displacement's change over the step over the control period, along
    /// the axis, m/s.
    pub const MEASURED_CV: &str = "measured_cv";
    /// `geometry_msgs/msg/TwistStamped`, frame `world`: the commanded
    /// speed after the safety shield (and the clamp to `[0, v_max]`) along
    /// the axis, m/s.
    pub const SERVO_CV: &str = "servo_cv";
    /// `sensor_msgs/msg/JointState` (arm episodes with frames): the URDF's
    /// actuated joints, chain order, rad or m, derived from the recorded
    /// (true) link poses (single precision, so good to about 1e-6 rad); no
    /// velocities or efforts.
    pub const MEASURED_JS: &str = "measured_js";
    /// `tf2_msgs/msg/TFMessage` (episodes with frames): every link's true
    /// pose in `world`, child frame the URDF link name.
    pub const TF: &str = "/tf";
    /// `std_msgs/msg/Float64`: the blade's true displacement along the
    /// axis after the step, m (no sensor).
    pub const TRUE_X_M: &str = "truth/x_m";
    /// `std_msgs/msg/Float64`: the true contact force after the step, N.
    pub const TRUE_FORCE_N: &str = "truth/force_n";
    /// `std_msgs/msg/Float64`: the blade's true speed over the step, m/s.
    pub const TRUE_V_M_S: &str = "truth/v_m_s";
    /// `std_msgs/msg/Float64`: the true contact pressure after the step, Pa.
    pub const TRUE_PRESSURE_PA: &str = "truth/pressure_pa";
    /// `std_msgs/msg/Float64`: the step's largest true contact pressure, Pa.
    pub const TRUE_PEAK_PRESSURE_PA: &str = "truth/peak_pressure_pa";
    /// `std_msgs/msg/Bool` (surgery benchmark): the surgeon needed the
    /// exposure when the step's command was chosen; stamped as that
    /// command's `servo_cv`.
    pub const ROOM_DEMAND: &str = "room/demand";
    /// `std_msgs/msg/Float64` (surgery benchmark): the mean arterial
    /// pressure the room showed when the step's command was chosen, mmHg.
    pub const ROOM_MEAN_ARTERIAL_MMHG: &str = "room/mean_arterial_mmhg";
    /// `std_msgs/msg/Float64` (surgery benchmark): the exposure the surgeon
    /// needed (or last needed, in a pause) when the step's command was
    /// chosen, m.
    pub const ROOM_EXPOSURE_M: &str = "room/exposure_m";
    /// `std_msgs/msg/Float64` (surgery benchmark with a flow monitor): the
    /// monitor's last reading when the step's command was chosen, flow over
    /// normal.
    pub const ROOM_FLOW_FRACTION: &str = "room/flow_fraction";
    /// `std_msgs/msg/Float64`: the episode's target displacement, m.
    pub const TARGET_M: &str = "target_m";
    /// `std_msgs/msg/Float64`: the Eq. 1 law's speed at the state the
    /// command was chosen in, m/s.
    pub const EQ1_SPEED_M_S: &str = "eq1_speed_m_s";
    /// `std_msgs/msg/Float64`: the step's reward.
    pub const REWARD: &str = "reward";
}

/// The frame every pose, twist and wrench is expressed in.
pub const WORLD_FRAME: &str = "world";

/// One episode to write: its steps, its 3D frames if it was filmed, where
/// its topics go and where it starts on the file's clock.
#[derive(Clone, Debug)]
pub struct McapEpisode<'a> {
    /// Namespace of its topics, such as [`DEFAULT_NAMESPACE`].
    pub namespace: String,
    /// The TFMessage topic of its frames: [`topic::TF`] by default; a
    /// second episode shown side by side needs its own (`NS/tf`).
    pub tf_topic: String,
    /// The episode.
    pub rollout: &'a Rollout,
    /// Its 3D frames (the arm's: one after the reset, one per step), if
    /// filmed: `/tf` and `measured_js` come from them.
    pub frames: Option<&'a [Frame]>,
    /// Its start on the file's clock, s.
    pub start_s: f64,
}

impl<'a> McapEpisode<'a> {
    /// `rollout` (with `frames`, if filmed) under `namespace`, its frames on
    /// `/tf`, starting at 0 s.
    pub fn new(namespace: &str, rollout: &'a Rollout, frames: Option<&'a [Frame]>) -> Self {
        Self {
            namespace: namespace.to_string(),
            tf_topic: topic::TF.to_string(),
            rollout,
            frames,
            start_s: 0.0,
        }
    }

    /// The same episode with its frames on `NAMESPACE/tf` instead of `/tf`.
    pub fn with_own_tf(mut self) -> Self {
        self.tf_topic = format!("{}/tf", normalized_namespace(&self.namespace));
        self
    }

    /// The episode's length, s (its last step's time).
    pub fn duration_s(&self) -> f64 {
        let steps = self.rollout.steps.last().map_or(0.0, |s| s.t_s);
        let frames = self.frames.and_then(|f| f.last()).map_or(0.0, |f| f.t_s);
        steps.max(frames)
    }
}

/// Lay groups of episodes end to end on one clock: the episodes of a group
/// start together (side by side, each under its own namespace); a group
/// starts where the longest episode of the one before it ended.
pub fn lay_end_to_end<'a>(groups: Vec<Vec<McapEpisode<'a>>>) -> Vec<McapEpisode<'a>> {
    let mut start_s = 0.0_f64;
    let mut out = Vec::new();
    for group in groups {
        let longest = group
            .iter()
            .map(McapEpisode::duration_s)
            .fold(0.0, f64::max);
        out.extend(group.into_iter().map(|mut e| {
            e.start_s = start_s;
            e
        }));
        start_s += longest;
    }
    out
}

fn normalized_namespace(ns: &str) -> String {
    let trimmed = ns.trim_matches('/');
    if trimmed.is_empty() {
        String::new()
    } else {
        format!("/{trimmed}")
    }
}

/// The messages of a file, before they are sorted by time.
struct Messages {
    /// (log time ns, channel index, CDR bytes).
    list: Vec<(u64, usize, Vec<u8>)>,
    /// (topic, type) of each channel.
    channels: Vec<(String, &'static msg::Type)>,
    index: HashMap<String, usize>,
}

impl Messages {
    fn push(&mut self, topic: String, ty: &'static msg::Type, stamp: Stamp, data: Vec<u8>) {
        let next = self.channels.len();
        let k = *self.index.entry(topic.clone()).or_insert(next);
        if k == next {
            self.channels.push((topic, ty));
        }
        self.list.push((stamp.ns, k, data));
    }
}

fn along_message(stamp: Stamp, v: [f64; 3]) -> Vec<u8> {
    // WrenchStamped and TwistStamped share their layout: a header and two
    // Vector3 (force/linear, then torque/angular).
    let mut c = CdrWriter::new();
    c.header(stamp, WORLD_FRAME);
    c.xyz(v);
    c.xyz([0.0; 3]);
    c.finish()
}

fn float64_message(v: f64) -> Vec<u8> {
    let mut c = CdrWriter::new();
    c.f64(v);
    c.finish()
}

fn add_episode(m: &mut Messages, e: &McapEpisode<'_>, layout: &McapLayout) -> Result<()> {
    let ns = normalized_namespace(&e.namespace);
    let t = |name: &str| format!("{ns}/{name}");
    let r = e.rollout;
    if ns.is_empty() {
        return Err(Error::invalid(
            "mcap namespace",
            &e.namespace,
            "must name a namespace such as /neuroretract",
        ));
    }
    for s in &r.steps {
        let stamp = Stamp::of_s(e.start_s + s.t_s)?;
        m.push(
            t(topic::MEASURED_CF),
            &msg::WRENCH_STAMPED,
            stamp,
            along_message(stamp, layout.along_axis(s.sensed_force_n)),
        );
        let mut c = CdrWriter::new();
        c.header(stamp, WORLD_FRAME);
        let d = layout.along_axis(s.sensed_x_m);
        c.xyz([0, 1, 2].map(|i| layout.origin_m[i] + d[i]));
        layout.rotation_xyzw.into_iter().for_each(|q| c.f64(q));
        m.push(t(topic::MEASURED_CP), &msg::POSE_STAMPED, stamp, c.finish());
        m.push(
            t(topic::MEASURED_CV),
            &msg::TWIST_STAMPED,
            stamp,
            along_message(stamp, layout.along_axis(s.sensed_v_m_s)),
        );
        m.push(
            t(topic::SERVO_CV),
            &msg::TWIST_STAMPED,
            stamp,
            along_message(stamp, layout.along_axis(s.v_cmd_m_s)),
        );
        for (name, v) in [
            (topic::TRUE_X_M, s.x_m),
            (topic::TRUE_FORCE_N, s.force_n),
            (topic::TRUE_V_M_S, s.v_m_s),
            (topic::TRUE_PRESSURE_PA, s.pressure_pa),
            (topic::TRUE_PEAK_PRESSURE_PA, s.peak_pressure_pa),
            (topic::TARGET_M, r.x_d_m),
            (topic::EQ1_SPEED_M_S, s.v_eq1_m_s),
            (topic::REWARD, s.reward),
        ] {
            m.push(t(name), &msg::FLOAT64, stamp, float64_message(v));
        }
        if let Some(room) = &s.room {
            let mut c = CdrWriter::new();
            c.bool(room.demand);
            m.push(t(topic::ROOM_DEMAND), &msg::BOOL, stamp, c.finish());
            let mut scalars = vec![
                (topic::ROOM_MEAN_ARTERIAL_MMHG, room.mean_arterial_mmhg),
                (topic::ROOM_EXPOSURE_M, room.exposure_m),
            ];
            if let Some(f) = room.flow_fraction {
                scalars.push((topic::ROOM_FLOW_FRACTION, f));
            }
            for (name, v) in scalars {
                m.push(t(name), &msg::FLOAT64, stamp, float64_message(v));
            }
        }
    }
    for f in e.frames.unwrap_or_default() {
        let stamp = Stamp::of_s(e.start_s + f.t_s)?;
        let mut c = CdrWriter::new();
        c.u32(f.links.len() as u32);
        for l in &f.links {
            c.header(stamp, WORLD_FRAME);
            c.string(&l.link);
            c.xyz(l.translation_m.map(f64::from));
            l.rotation_xyzw
                .into_iter()
                .for_each(|q| c.f64(f64::from(q)));
        }
        m.push(e.tf_topic.clone(), &msg::TF_MESSAGE, stamp, c.finish());
        if layout.joints.is_empty() {
            continue;
        }
        if let Some(q) = layout.joint_positions(f) {
            let mut c = CdrWriter::new();
            c.header(stamp, WORLD_FRAME);
            c.u32(layout.joints.len() as u32);
            layout.joints.iter().for_each(|j| c.string(&j.name));
            c.f64_seq(&q);
            c.f64_seq(&[]);
            c.f64_seq(&[]);
            m.push(t(topic::MEASURED_JS), &msg::JOINT_STATE, stamp, c.finish());
        }
    }
    Ok(())
}

/// The MCAP file of `episodes` (in memory): ROS 2 schemas, CDR messages in
/// time order, one metadata record `neuroretract` (`metadata`) and one
/// `episode_K` record per episode `K` of `episodes` (its namespace, start,
/// steps, target, `J`, success), zstd-compressed chunks with their indexes.
pub fn encode_mcap(
    episodes: &[McapEpisode<'_>],
    layout: &McapLayout,
    metadata: &BTreeMap<String, String>,
) -> Result<Vec<u8>> {
    let mut m = Messages {
        list: Vec::new(),
        channels: Vec::new(),
        index: HashMap::new(),
    };
    for e in episodes {
        add_episode(&mut m, e, layout)?;
    }
    // Stable: messages of one instant keep the order they were made in.
    m.list.sort_by_key(|(ns, _, _)| *ns);
    let fail = |e: ::mcap::McapError| Error::Record {
        target: "mcap".into(),
        message: e.to_string(),
    };
    let mut cursor = std::io::Cursor::new(Vec::new());
    {
        let mut w = ::mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("neuroretract ", env!("CARGO_PKG_VERSION")))
            .create(&mut cursor)
            .map_err(fail)?;
        let mut schemas: HashMap<&'static str, u16> = HashMap::new();
        let mut ids = Vec::with_capacity(m.channels.len());
        for (topic, ty) in &m.channels {
            let schema = match schemas.get(ty.name) {
                Some(id) => *id,
                None => {
                    let id = w
                        .add_schema(ty.name, "ros2msg", ty.schema_text().as_bytes())
                        .map_err(fail)?;
                    schemas.insert(ty.name, id);
                    id
                }
            };
            ids.push(
                w.add_channel(schema, topic, "cdr", &BTreeMap::new())
                    .map_err(fail)?,
            );
        }
        let mut sequence = vec![0_u32; ids.len()];
        for (ns, k, data) in &m.list {
            sequence[*k] += 1;
            w.write_to_known_channel(
                &::mcap::records::MessageHeader {
                    channel_id: ids[*k],
                    sequence: sequence[*k],
                    log_time: *ns,
                    publish_time: *ns,
                },
                data,
            )
            .map_err(fail)?;
        }
        w.write_metadata(&::mcap::records::Metadata {
            name: "neuroretract".into(),
            metadata: metadata.clone(),
        })
        .map_err(fail)?;
        for (k, e) in episodes.iter().enumerate() {
            let r = e.rollout;
            let fields = [
                ("index", k.to_string()),
                ("namespace", normalized_namespace(&e.namespace)),
                ("tf_topic", e.tf_topic.clone()),
                ("start_s", e.start_s.to_string()),
                ("steps", r.steps.len().to_string()),
                ("frames", e.frames.map_or(0, <[Frame]>::len).to_string()),
                ("x_d_m", r.x_d_m.to_string()),
                ("j", r.j.to_string()),
                ("success", r.success.to_string()),
            ];
            w.write_metadata(&::mcap::records::Metadata {
                name: format!("episode_{k}"),
                metadata: fields
                    .into_iter()
                    .map(|(k, v)| (k.to_string(), v))
                    .collect(),
            })
            .map_err(fail)?;
        }
        w.finish().map_err(fail)?;
    }
    Ok(cursor.into_inner())
}

/// The `neuroretract` metadata record of a file of `config`'s episodes laid
/// out on `layout`: `fields` (such as the controller, the environment, the
/// first seed), then the preset, the control period `ts_s`, the namespace,
/// the whole configuration as TOML (`config`) and the retraction line
/// (`retraction_origin_m`, `retraction_axis`, `x,y,z` with every digit):
/// what `neuroretract replay` reads to rebuild the shield and the pose.
pub fn mcap_metadata(
    config: &crate::config::Config,
    layout: &McapLayout,
    fields: &[(&str, String)],
) -> BTreeMap<String, String> {
    let xyz = |v: [f64; 3]| v.map(|c| c.to_string()).join(",");
    let mut m: BTreeMap<String, String> = fields
        .iter()
        .map(|(k, v)| (k.to_string(), v.clone()))
        .collect();
    for (k, v) in [
        ("preset", config.preset.name().to_string()),
        ("ts_s", config.task.ts_s.to_string()),
        ("namespace", DEFAULT_NAMESPACE.to_string()),
        ("config", config.to_toml()),
        ("retraction_origin_m", xyz(layout.origin_m)),
        ("retraction_axis", xyz(layout.axis)),
    ] {
        m.insert(k.to_string(), v);
    }
    m
}

/// Check that `path` can take an MCAP file before any work: it names a
/// `.mcap` file, is not a folder, does not exist (unless `force`), and its
/// folder exists and is writable. Errors name `flag` (the option, such as
/// `--mcap`) and the path; nothing is left behind.
pub fn check_mcap_target(flag: &str, path: &Path, force: bool) -> Result<()> {
    let refuse = |reason: String| Err(Error::invalid(flag, path.display(), reason));
    if path.is_dir() {
        return refuse("is a folder; name an .mcap file".into());
    }
    if path.extension().and_then(|e| e.to_str()) != Some("mcap") {
        return refuse("must name an .mcap file".into());
    }
    if path.exists() && !force {
        return refuse("already exists; pass --force to write over it".into());
    }
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if !dir.is_dir() {
        return refuse(format!("its folder {} does not exist", dir.display()));
    }
    let name = path.file_name().unwrap_or_default().to_string_lossy();
    let probe = dir.join(format!(".{name}.probe-{}", std::process::id()));
    match std::fs::File::create(&probe) {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            Ok(())
        }
        Err(e) => refuse(format!("its folder {} is not writable: {e}", dir.display())),
    }
}

/// Write `episodes` to `path` ([`encode_mcap`]) atomically: a temporary
/// file beside it, then renamed over it, so a reader never sees half a
/// file. Refuses an existing file unless `force` ([`check_mcap_target`]);
/// a write that fails once started is [`Error::Write`].
pub fn write_mcap(
    path: &Path,
    force: bool,
    episodes: &[McapEpisode<'_>],
    layout: &McapLayout,
    metadata: &BTreeMap<String, String>,
) -> Result<()> {
    check_mcap_target("mcap file", path, force)?;
    let bytes = encode_mcap(episodes, layout, metadata)?;
    crate::atomic::write_atomic_io(path, &bytes).map_err(|e| Error::Write {
        path: path.display().to_string(),
        message: e.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cdr_aligns_doubles_after_the_header() {
        let mut c = CdrWriter::new();
        c.i32(1);
        c.f64(2.0);
        c.string("ab");
        c.f64(3.0);
        let b = c.finish();
        assert_eq!(&b[..4], &[0, 1, 0, 0]);
        // int32 at 0, pad to 8, the double at 8..16, string length at 16,
        // "ab\0" at 20..23, pad to 24, the double at 24..32 (offsets after
        // the header).
        assert_eq!(&b[4..8], &1_i32.to_le_bytes());
        assert_eq!(&b[12..20], &2.0_f64.to_le_bytes());
        assert_eq!(&b[20..24], &3_u32.to_le_bytes());
        assert_eq!(&b[24..27], b"ab\0");
        assert_eq!(&b[28..36], &3.0_f64.to_le_bytes());
        assert_eq!(b.len(), 36);
    }

    #[test]
    fn stamps_split_seconds_and_refuse_bad_times() {
        let s = Stamp::of_s(12.345).unwrap();
        assert_eq!((s.sec, s.nanosec, s.ns), (12, 345_000_000, 12_345_000_000));
        assert!(Stamp::of_s(f64::NAN).is_err());
        assert!(Stamp::of_s(-1.0).is_err());
    }

    #[test]
    fn schema_text_lists_each_dependency_after_a_separator() {
        let text = msg::TF_MESSAGE.schema_text();
        assert!(text.starts_with("geometry_msgs/TransformStamped[] transforms\n"));
        assert_eq!(text.matches("MSG: ").count(), 6);
        assert!(text.contains(&format!("{}\nMSG: std_msgs/Header\n", "=".repeat(80))));
    }
}
