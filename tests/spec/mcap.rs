//! MCAP episodes read back with the `mcap` crate: one message per control
//! step on every CRTK topic, the ROS 2 schemas and CDR encoding, and the
//! decoded values equal to the episode's to the last bit; the arm's link
//! transforms and joint states from its frames; `eval --mcap` writes the
//! controller's and the Eq. 1 law's episodes, and refuses bad paths.

use std::collections::BTreeMap;
use std::path::Path;

use crate::common::{assert_bad_input, neuroretract};
use neuroretract::config::Config;
use neuroretract::control::{rollout, Eq1, Rollout};
use neuroretract::env::{ArmEnv, KinematicEnv};
use neuroretract::record::{
    filmed_rollout, lay_end_to_end, write_mcap, McapEpisode, McapLayout, Stamp, DEFAULT_NAMESPACE,
};
use neuroretract::task::Preset;

/// A CDR message being read: little-endian, fields aligned to their size
/// from the end of the 4-byte encapsulation header.
struct Cdr<'a> {
    b: &'a [u8],
    pos: usize,
}

impl<'a> Cdr<'a> {
    fn new(data: &'a [u8]) -> Self {
        assert_eq!(&data[..4], &[0, 1, 0, 0], "little-endian CDR header");
        Self {
            b: &data[4..],
            pos: 0,
        }
    }
    fn align(&mut self, n: usize) {
        self.pos = self.pos.div_ceil(n) * n;
    }
    fn take<const N: usize>(&mut self) -> [u8; N] {
        self.align(N);
        let v = self.b[self.pos..self.pos + N].try_into().unwrap();
        self.pos += N;
        v
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    fn i32(&mut self) -> i32 {
        i32::from_le_bytes(self.take())
    }
    fn f64(&mut self) -> f64 {
        f64::from_le_bytes(self.take())
    }
    fn string(&mut self) -> String {
        let n = self.u32() as usize;
        let s = &self.b[self.pos..self.pos + n];
        assert_eq!(s.last(), Some(&0), "strings end in NUL");
        self.pos += n;
        String::from_utf8(s[..n - 1].to_vec()).unwrap()
    }
    fn xyz(&mut self) -> [f64; 3] {
        [self.f64(), self.f64(), self.f64()]
    }
    /// A header: the stamp (sec, nanosec) and the frame.
    fn header(&mut self) -> ((i32, u32), String) {
        ((self.i32(), self.u32()), self.string())
    }
    fn f64_seq(&mut self) -> Vec<f64> {
        let n = self.u32();
        (0..n).map(|_| self.f64()).collect()
    }
    fn done(&self) {
        assert_eq!(self.pos, self.b.len(), "no bytes left over");
    }
}

/// Every message of `path`, by topic: (log time ns, CDR bytes), and each
/// topic's schema name.
type Topics = BTreeMap<String, Vec<(u64, Vec<u8>)>>;

fn read_mcap(path: &Path) -> (Topics, BTreeMap<String, String>, ::mcap::Summary) {
    let buf = std::fs::read(path).unwrap();
    let (mut topics, mut types) = (Topics::new(), BTreeMap::new());
    for m in ::mcap::MessageStream::new(&buf).unwrap() {
        let m = m.unwrap();
        assert_eq!(m.channel.message_encoding, "cdr");
        let schema = m
            .channel
            .schema
            .as_ref()
            .expect("every channel has a schema");
        assert_eq!(schema.encoding, "ros2msg");
        assert_eq!(m.log_time, m.publish_time);
        types.insert(m.channel.topic.clone(), schema.name.clone());
        topics
            .entry(m.channel.topic.clone())
            .or_default()
            .push((m.log_time, m.data.into_owned()));
    }
    let summary = ::mcap::Summary::read(&buf).unwrap().expect("a summary");
    (topics, types, summary)
}

fn metadata(path: &Path, name: &str) -> Vec<BTreeMap<String, String>> {
    let buf = std::fs::read(path).unwrap();
    let summary = ::mcap::Summary::read(&buf).unwrap().unwrap();
    summary
        .metadata_indexes
        .iter()
        .filter(|i| i.name == name)
        .map(|i| ::mcap::read::metadata(&buf, i).unwrap().metadata)
        .collect()
}

fn stamp(t_s: f64) -> (i32, u32) {
    let s = Stamp::of_s(t_s).unwrap();
    (s.sec, s.nanosec)
}

fn eq1_kinematic() -> Rollout {
    let config = Config::preset(Preset::Variational);
    let mut env = KinematicEnv::new(config.task.clone(), config.tissue.build().unwrap());
    rollout(&mut env, &mut Eq1::for_task(&config.task), 0)
}

const STEP_TOPICS: [(&str, &str); 12] = [
    ("measured_cf", "geometry_msgs/msg/WrenchStamped"),
    ("measured_cp", "geometry_msgs/msg/PoseStamped"),
    ("measured_cv", "geometry_msgs/msg/TwistStamped"),
    ("servo_cv", "geometry_msgs/msg/TwistStamped"),
    ("truth/x_m", "std_msgs/msg/Float64"),
    ("truth/force_n", "std_msgs/msg/Float64"),
    ("truth/v_m_s", "std_msgs/msg/Float64"),
    ("truth/pressure_pa", "std_msgs/msg/Float64"),
    ("truth/peak_pressure_pa", "std_msgs/msg/Float64"),
    ("target_m", "std_msgs/msg/Float64"),
    ("eq1_speed_m_s", "std_msgs/msg/Float64"),
    ("reward", "std_msgs/msg/Float64"),
];

/// Every step topic of `r` under `ns` in `topics` holds one message per
/// step, stamped `start_s + t_s`, with the step's values exactly.
/// `r` alone written to `path` in the kinematic layout, without metadata,
/// and read back: its topics and their types.
fn write_and_read_one(path: &Path, r: &Rollout) -> (Topics, BTreeMap<String, String>) {
    let episodes = [McapEpisode::new(DEFAULT_NAMESPACE, r, None)];
    write_mcap(
        path,
        false,
        &episodes,
        &McapLayout::kinematic(),
        &BTreeMap::new(),
    )
    .unwrap();
    let (topics, types, _) = read_mcap(path);
    (topics, types)
}

fn assert_episode(topics: &Topics, ns: &str, r: &Rollout, start_s: f64) {
    let n = r.steps.len();
    for (name, _) in STEP_TOPICS {
        let t = format!("{ns}/{name}");
        let msgs = &topics[&t];
        assert_eq!(msgs.len(), n, "{t}");
        for ((log_ns, _), s) in msgs.iter().zip(&r.steps) {
            assert_eq!(*log_ns, Stamp::of_s(start_s + s.t_s).unwrap().ns, "{t}");
        }
    }
    let along = |name: &str, f: fn(&neuroretract::control::StepRecord) -> f64| {
        for ((_, data), s) in topics[&format!("{ns}/{name}")].iter().zip(&r.steps) {
            let mut c = Cdr::new(data);
            assert_eq!(c.header(), (stamp(start_s + s.t_s), "world".into()));
            assert_eq!(c.xyz(), [f(s), 0.0, 0.0], "{name} at {}", s.t_s);
            assert_eq!(c.xyz(), [0.0; 3], "{name}: no torque or turn");
            c.done();
        }
    };
    // The CRTK topics carry what the sensors read.
    along("measured_cf", |s| s.sensed_force_n);
    along("measured_cv", |s| s.sensed_v_m_s);
    along("servo_cv", |s| s.v_cmd_m_s);
    for ((_, data), s) in topics[&format!("{ns}/measured_cp")].iter().zip(&r.steps) {
        let mut c = Cdr::new(data);
        assert_eq!(c.header(), (stamp(start_s + s.t_s), "world".into()));
        assert_eq!(c.xyz(), [s.sensed_x_m, 0.0, 0.0]);
        assert_eq!([c.f64(), c.f64(), c.f64(), c.f64()], [0.0, 0.0, 0.0, 1.0]);
        c.done();
    }
    let scalar = |name: &str, f: &dyn Fn(&neuroretract::control::StepRecord) -> f64| {
        for ((_, data), s) in topics[&format!("{ns}/{name}")].iter().zip(&r.steps) {
            let mut c = Cdr::new(data);
            assert_eq!(c.f64().to_bits(), f(s).to_bits(), "{name} at {}", s.t_s);
            c.done();
        }
    };
    // The truth on its own topics.
    scalar("truth/x_m", &|s| s.x_m);
    scalar("truth/force_n", &|s| s.force_n);
    scalar("truth/v_m_s", &|s| s.v_m_s);
    scalar("truth/pressure_pa", &|s| s.pressure_pa);
    scalar("truth/peak_pressure_pa", &|s| s.peak_pressure_pa);
    scalar("target_m", &|_| r.x_d_m);
    scalar("eq1_speed_m_s", &|s| s.v_eq1_m_s);
    scalar("reward", &|s| s.reward);
}

#[test]
fn a_kinematic_episode_reads_back_one_cdr_message_per_step_with_its_exact_values() {
    let r = eq1_kinematic();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("eq1.mcap");
    let episodes = [McapEpisode::new(DEFAULT_NAMESPACE, &r, None)];
    let meta = BTreeMap::from([("preset".to_string(), "variational".to_string())]);
    write_mcap(&path, false, &episodes, &McapLayout::kinematic(), &meta).unwrap();
    let (topics, types, summary) = read_mcap(&path);
    // Exactly the step topics (no frames: no /tf, no joints).
    let expected: BTreeMap<String, String> = STEP_TOPICS
        .iter()
        .map(|(t, ty)| (format!("/neuroretract/{t}"), ty.to_string()))
        .collect();
    assert_eq!(types, expected);
    assert!(r.steps.len() > 10);
    assert_episode(&topics, "/neuroretract", &r, 0.0);
    // The summary's statistics agree, and the schemas carry their
    // dependencies as rosbag2 writes them.
    let stats = summary.stats.unwrap();
    assert_eq!(
        stats.message_count,
        STEP_TOPICS.len() as u64 * r.steps.len() as u64
    );
    let wrench = summary
        .schemas
        .values()
        .find(|s| s.name == "geometry_msgs/msg/WrenchStamped")
        .unwrap();
    let text = std::str::from_utf8(&wrench.data).unwrap();
    assert!(text.starts_with("std_msgs/Header header\ngeometry_msgs/Wrench wrench\n"));
    for dep in [
        "std_msgs/Header",
        "builtin_interfaces/Time",
        "geometry_msgs/Wrench",
    ] {
        assert!(
            text.contains(&format!("{}\nMSG: {dep}\n", "=".repeat(80))),
            "{dep}"
        );
    }
    assert_eq!(metadata(&path, "neuroretract"), vec![meta.clone()]);
    let ep = &metadata(&path, "episode_0")[0];
    assert_eq!(ep["steps"], r.steps.len().to_string());
    assert_eq!(ep["j"].parse::<f64>().unwrap().to_bits(), r.j.to_bits());
    // Written once: the same call again is refused, with force it is not.
    let again = write_mcap(&path, false, &episodes, &McapLayout::kinematic(), &meta);
    assert!(again.unwrap_err().to_string().contains("already exists"));
    write_mcap(&path, true, &episodes, &McapLayout::kinematic(), &meta).unwrap();
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(left.len(), 1, "no temporary file left beside it");
}

#[test]
fn episodes_side_by_side_share_a_start_and_pairs_follow_end_to_end() {
    let (a, b) = (eq1_kinematic(), eq1_kinematic());
    let groups = vec![
        vec![
            McapEpisode::new("/nr", &a, None),
            McapEpisode::new("/nr/eq1", &b, None),
        ],
        vec![
            McapEpisode::new("/nr", &b, None),
            McapEpisode::new("/nr/eq1", &a, None),
        ],
    ];
    let episodes = lay_end_to_end(groups);
    let d = a.steps.last().unwrap().t_s;
    let starts: Vec<f64> = episodes.iter().map(|e| e.start_s).collect();
    assert_eq!(starts, [0.0, 0.0, d, d]);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("pairs.mcap");
    let layout = McapLayout::kinematic();
    write_mcap(&path, false, &episodes, &layout, &BTreeMap::new()).unwrap();
    let (topics, _, _) = read_mcap(&path);
    let n = a.steps.len();
    assert_eq!(topics["/nr/measured_cf"].len(), 2 * n);
    assert_eq!(topics["/nr/eq1/measured_cf"].len(), 2 * n);
    // Each topic's second episode is the same episode again, shifted.
    let split = |t: &str| {
        let m = topics[t].clone();
        let second = m[n..].to_vec();
        (m[..n].to_vec(), second)
    };
    let (first, second) = split("/nr/truth/x_m");
    for (((t0, d0), (t1, d1)), s) in first.iter().zip(&second).zip(&a.steps) {
        assert_eq!(d0, d1);
        assert_eq!(*t0, Stamp::of_s(s.t_s).unwrap().ns);
        assert_eq!(*t1, Stamp::of_s(d + s.t_s).unwrap().ns);
    }
}

#[test]
fn an_arm_episode_carries_its_links_on_tf_and_its_urdf_joints_on_measured_js() {
    let config = Config::preset(Preset::Variational);
    let mut env = ArmEnv::default_arm(config.task.clone(), config.tissue.build().unwrap()).unwrap();
    let (r, frames) = filmed_rollout(&mut env, &mut Eq1::for_task(&config.task), 0, None);
    assert_eq!(frames.len(), r.steps.len() + 1);
    let layout = McapLayout::arm(env.world());
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("arm.mcap");
    let episodes = [McapEpisode::new(DEFAULT_NAMESPACE, &r, Some(&frames))];
    write_mcap(&path, false, &episodes, &layout, &BTreeMap::new()).unwrap();
    let (topics, types, _) = read_mcap(&path);
    assert_eq!(types["/tf"], "tf2_msgs/msg/TFMessage");
    assert_eq!(
        types["/neuroretract/measured_js"],
        "sensor_msgs/msg/JointState"
    );
    // The reset's frame and one per step, on both.
    assert_eq!(topics["/tf"].len(), frames.len());
    assert_eq!(topics["/neuroretract/measured_js"].len(), frames.len());
    for ((log_ns, data), f) in topics["/tf"].iter().zip(&frames) {
        assert_eq!(*log_ns, Stamp::of_s(f.t_s).unwrap().ns);
        let mut c = Cdr::new(data);
        assert_eq!(c.u32() as usize, f.links.len());
        for l in &f.links {
            assert_eq!(c.header(), (stamp(f.t_s), "world".into()));
            assert_eq!(c.string(), l.link);
            assert_eq!(c.xyz(), l.translation_m.map(f64::from));
            let q = [c.f64(), c.f64(), c.f64(), c.f64()];
            assert_eq!(q, l.rotation_xyzw.map(f64::from));
        }
        c.done();
    }
    // The joint positions put the blade link where the frame has it
    // (forward kinematics of the URDF chain; single-precision poses).
    let world = env.world();
    let names = world.model().joint_names();
    let blade = neuroretract::arm::BLADE_LINK;
    for ((_, data), f) in topics["/neuroretract/measured_js"].iter().zip(&frames) {
        let mut c = Cdr::new(data);
        assert_eq!(c.header(), (stamp(f.t_s), "world".into()));
        let n = c.u32() as usize;
        let got: Vec<String> = (0..n).map(|_| c.string()).collect();
        assert_eq!(got, names);
        let q = c.f64_seq();
        assert_eq!(q.len(), names.len());
        assert!(c.f64_seq().is_empty() && c.f64_seq().is_empty());
        c.done();
        let fk = world
            .model()
            .chain
            .evaluate(&q)
            .tool_link_pose
            .translation
            .vector;
        let link = f.links.iter().find(|l| l.link == blade).unwrap();
        let recorded = nalgebra::Vector3::from(link.translation_m.map(f64::from));
        assert!((fk - recorded).norm() < 1e-5, "{fk:?} vs {recorded:?}");
    }
    // The blade's pose on the retraction line: origin plus x along the axis.
    let line = world.line();
    let (_, data) = topics["/neuroretract/measured_cp"].last().unwrap();
    let mut c = Cdr::new(data);
    c.header();
    let p = c.xyz();
    let s = r.steps.last().unwrap();
    let expected = line.origin.coords + line.axis.into_inner() * s.sensed_x_m;
    assert_eq!(p, [expected.x, expected.y, expected.z]);
}

#[test]
fn eval_mcap_writes_the_controller_and_eq1_episodes_against_the_report() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("eval.mcap");
    let p = path.display().to_string();
    let (code, out, err) = neuroretract(&["eval", "--json", "--mcap", &p]);
    assert_eq!(code, 0, "{err}");
    let report: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    let steps = report["steps"].as_u64().unwrap() as usize;
    let (topics, _, _) = read_mcap(&path);
    // The same episode the library writes, under both namespaces.
    let r = eq1_kinematic();
    assert_eq!(steps, r.steps.len());
    assert_episode(&topics, "/neuroretract", &r, 0.0);
    assert_episode(&topics, "/neuroretract/eq1", &r, 0.0);
    let force = |data: &Vec<u8>| Cdr::new(data).f64();
    let peak = topics["/neuroretract/truth/force_n"]
        .iter()
        .map(|(_, d)| force(d))
        .fold(0.0, f64::max);
    assert_eq!(peak, report["peak_force_N"].as_f64().unwrap());
    let meta = &metadata(&path, "neuroretract")[0];
    assert_eq!(meta["controller"], "eq1");
    assert_eq!(meta["episodes"], "1");
    // Written once; --force writes over it.
    assert_bad_input(&[(
        vec!["eval", "--mcap", p.as_str()],
        vec!["--mcap", p.as_str(), "--force"],
    )]);
    let (code, _, err) = neuroretract(&["eval", "--mcap", &p, "--force"]);
    assert_eq!(code, 0, "{err}");
}

#[test]
fn on_a_noisy_task_measured_topics_carry_the_sensors_and_truth_topics_the_truth() {
    // `robust` reads the blade through noisy sensors: the CRTK topics carry
    // the readings the controller and the shield were given, the truth
    // goes to `truth/*`, and the two differ.
    let config = Config::preset(Preset::Robust);
    let mut env = neuroretract::env::build::kinematic(&config).unwrap();
    let r = rollout(&mut env, &mut Eq1::for_task(&config.task), 0);
    let differ_f = r
        .steps
        .iter()
        .filter(|s| s.sensed_force_n != s.force_n)
        .count();
    let differ_x = r.steps.iter().filter(|s| s.sensed_x_m != s.x_m).count();
    assert!(
        differ_f * 2 > r.steps.len(),
        "{differ_f} of {}",
        r.steps.len()
    );
    assert!(
        differ_x * 2 > r.steps.len(),
        "{differ_x} of {}",
        r.steps.len()
    );
    let dir = tempfile::tempdir().unwrap();
    let (topics, _) = write_and_read_one(&dir.path().join("robust.mcap"), &r);
    assert_episode(&topics, "/neuroretract", &r, 0.0);
}

#[test]
fn eval_mcap_refuses_a_folder_a_wrong_name_a_missing_or_unwritable_folder_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().display().to_string();
    let folder = dir.path().join("folder.mcap");
    std::fs::create_dir(&folder).unwrap();
    let folder = folder.display().to_string();
    let rrd = dir.path().join("episode.rrd").display().to_string();
    let missing = dir.path().join("no/such/e.mcap").display().to_string();
    let existing = dir.path().join("kept.mcap");
    std::fs::write(&existing, b"not mine").unwrap();
    let existing_s = existing.display().to_string();
    // Root writes anywhere on a normal file system; /proc refuses new files.
    let unwritable = "/proc/neuroretract-test.mcap".to_string();
    let cases: Vec<(Vec<&str>, Vec<&str>)> = vec![
        (vec!["eval", "--mcap", &d], vec!["--mcap", &d, "folder"]),
        (
            vec!["eval", "--mcap", &folder],
            vec!["--mcap", &folder, "folder"],
        ),
        (vec!["eval", "--mcap", &rrd], vec!["--mcap", &rrd, ".mcap"]),
        (
            vec!["eval", "--mcap", &missing],
            vec!["--mcap", &missing, "does not exist"],
        ),
        (
            vec!["eval", "--mcap", &existing_s],
            vec!["--mcap", &existing_s, "already exists"],
        ),
        (
            vec!["eval", "--mcap", &unwritable],
            vec!["--mcap", &unwritable, "not writable"],
        ),
    ];
    assert_bad_input(&cases);
    assert_eq!(std::fs::read(&existing).unwrap(), b"not mine");
    let mut left: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    left.sort();
    assert_eq!(left, ["folder.mcap", "kept.mcap"]);
}

#[test]
fn a_surgery_episode_carries_the_rooms_signals_as_its_controller_saw_them() {
    let config = Config::preset(Preset::Surgery);
    let mut env = neuroretract::env::build::kinematic(&config).unwrap();
    let mut hold = neuroretract::surgery::OperatingRoom::new(
        neuroretract::surgery::rules::ConstantPosition(6e-3),
        &env,
    );
    let r = rollout(&mut env, &mut hold, 2);
    let rooms: Vec<_> = r.steps.iter().map(|s| s.room.unwrap()).collect();
    // The procedure pauses and the blood pressure moves: the signals vary.
    assert!(rooms.iter().any(|n| n.demand) && rooms.iter().any(|n| !n.demand));
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("surgery.mcap");
    let (topics, types) = write_and_read_one(&path, &r);
    assert_eq!(types["/neuroretract/room/demand"], "std_msgs/msg/Bool");
    assert!(!types.contains_key("/neuroretract/room/flow_fraction"));
    let demand = &topics["/neuroretract/room/demand"];
    assert_eq!(demand.len(), r.steps.len());
    for (((log_ns, data), s), now) in demand.iter().zip(&r.steps).zip(&rooms) {
        assert_eq!(*log_ns, Stamp::of_s(s.t_s).unwrap().ns);
        assert_eq!(data.as_slice(), [0, 1, 0, 0, u8::from(now.demand)]);
    }
    for (name, f) in [
        (
            "mean_arterial_mmhg",
            (|n: &neuroretract::env::SurgeryNow| n.mean_arterial_mmhg)
                as fn(&neuroretract::env::SurgeryNow) -> f64,
        ),
        ("exposure_m", |n| n.exposure_m),
    ] {
        let msgs = &topics[&format!("/neuroretract/room/{name}")];
        assert_eq!(msgs.len(), rooms.len(), "{name}");
        for ((_, data), now) in msgs.iter().zip(&rooms) {
            assert_eq!(Cdr::new(data).f64().to_bits(), f(now).to_bits(), "{name}");
        }
    }
    // The replay reads them back as the stream's room.
    let stream = neuroretract::record::read_crtk_stream(&path, DEFAULT_NAMESPACE).unwrap();
    assert_eq!(stream.room.demand.len(), r.steps.len());
    assert_eq!(
        stream.room.exposure_m.last().unwrap().value,
        rooms.last().unwrap().exposure_m
    );
}

#[test]
fn bench_mcap_writes_the_scored_controllers_first_patients_end_to_end() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bench.mcap");
    let p = path.display().to_string();
    // Refused before any work: no controller to record, too many patients.
    let kept = dir.path().join("kept.mcap");
    std::fs::write(&kept, b"not mine").unwrap();
    let k = kept.display().to_string();
    assert_bad_input(&[
        (
            vec!["bench", "surgery", "--patients", "2", "--mcap", p.as_str()],
            vec!["--mcap", "--controller"],
        ),
        (
            vec![
                "bench",
                "surgery",
                "--controller",
                "mpc",
                "--patients",
                "2",
                "--mcap",
                p.as_str(),
                "--mcap-patients",
                "3",
            ],
            vec!["--mcap-patients", "3"],
        ),
        (
            vec![
                "bench",
                "surgery",
                "--controller",
                "mpc",
                "--mcap",
                k.as_str(),
            ],
            vec!["--mcap", k.as_str(), "already exists"],
        ),
    ]);
    assert!(!path.exists());
    assert_eq!(std::fs::read(&kept).unwrap(), b"not mine");
    let (code, _, err) = neuroretract(&[
        "bench",
        "surgery",
        "--controller",
        "mpc",
        "--patients",
        "3",
        "--json",
        "--mcap",
        &p,
        "--mcap-patients",
        "2",
    ]);
    assert_eq!(code, 0, "{err}");
    let (topics, types, _) = read_mcap(&path);
    let episodes: Vec<_> = (0..2)
        .map(|k| metadata(&path, &format!("episode_{k}"))[0].clone())
        .collect();
    let steps: usize = episodes
        .iter()
        .map(|e| e["steps"].parse::<usize>().unwrap())
        .sum();
    // Two 60-min procedures at 1 s, end to end.
    assert_eq!(steps, 7200);
    assert_eq!(episodes[1]["start_s"], "3600");
    for (t, _) in STEP_TOPICS {
        assert_eq!(topics[&format!("/neuroretract/{t}")].len(), steps, "{t}");
    }
    assert_eq!(topics["/neuroretract/room/demand"].len(), steps);
    assert_eq!(
        types["/neuroretract/servo_cv"],
        "geometry_msgs/msg/TwistStamped"
    );
    let meta = &metadata(&path, "neuroretract")[0];
    assert_eq!(
        (meta["suite"].as_str(), meta["controller"].as_str()),
        ("surgery", "mpc")
    );
    assert_eq!(meta["seed"], "1000000");
    // The file replays: the shield never steps in, and the MPC yardstick
    // replayed on its own episodes gives every command to the bit.
    let r =
        neuroretract::run::replay::replay(&neuroretract::run::replay::Request::new(&path), false)
            .unwrap();
    assert_eq!(r.steps, steps);
    assert_eq!(r.interventions, 0);
    assert_eq!(r.episodes[1].seed, 1_000_001);
    for e in &r.episodes {
        assert_eq!(e.mpc.as_ref().unwrap().same_as_recorded, e.steps);
    }
}

#[test]
fn bench_mcap_through_the_arm_films_the_links_and_joints_of_every_episode() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("arm.mcap");
    let p = path.display().to_string();
    let (code, _, err) = neuroretract(&[
        "bench",
        "seed",
        "--env",
        "arm",
        "--controller",
        "eq1",
        "--patients",
        "2",
        "--mcap",
        &p,
        "--mcap-patients",
        "2",
    ]);
    assert_eq!(code, 0, "{err}");
    let (topics, types, _) = read_mcap(&path);
    assert_eq!(types["/tf"], "tf2_msgs/msg/TFMessage");
    let steps: usize = (0..2)
        .map(|k| {
            metadata(&path, &format!("episode_{k}"))[0]["steps"]
                .parse::<usize>()
                .unwrap()
        })
        .sum();
    assert!(steps > 0);
    // Each episode's reset frame, then one per step, on both topics.
    assert_eq!(topics["/tf"].len(), steps + 2);
    assert_eq!(topics["/neuroretract/measured_js"].len(), steps + 2);
    assert_eq!(topics["/neuroretract/measured_cf"].len(), steps);
    // The frames lie on the episodes' clock, end to end.
    let stamps: Vec<u64> = topics["/tf"].iter().map(|(t, _)| *t).collect();
    assert!(stamps.windows(2).all(|w| w[0] <= w[1]), "{stamps:?}");
}

#[test]
fn the_main_jobs_mcap_holds_its_final_arm_evaluation_against_the_report() {
    use neuroretract::run::main_job::{run, Options, DEPTHS_M};
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("train_arm.mcap");
    // A short job: one warm-start episode, no fine-tuning in the arm.
    let short = |out: &str| Options {
        out: dir.path().join(out),
        episodes: 1,
        warm_patience: 1,
        arm_episodes: 0,
        mcap: Some(path.clone()),
        ..Options::default()
    };
    // An existing file is refused before any work: no run folder.
    std::fs::write(&path, b"not mine").unwrap();
    let e = run(&short("refused")).unwrap_err().to_string();
    assert!(e.contains("--mcap") && e.contains("already exists"), "{e}");
    assert!(!dir.path().join("refused").exists());
    assert_eq!(std::fs::read(&path).unwrap(), b"not mine");
    std::fs::remove_file(&path).unwrap();
    let report = run(&short("run")).unwrap();
    assert!(report.files.contains(&path));
    let (topics, types, _) = read_mcap(&path);
    let n = DEPTHS_M.len();
    let (mut agent_steps, mut eq1_steps) = (0, 0);
    for (k, depth) in report.results.iter().enumerate() {
        let a = &metadata(&path, &format!("episode_{}", 2 * k))[0];
        let b = &metadata(&path, &format!("episode_{}", 2 * k + 1))[0];
        assert_eq!(a["namespace"], "/neuroretract");
        assert_eq!(b["namespace"], "/neuroretract/eq1");
        assert_eq!(a["x_d_m"].parse::<f64>().unwrap(), depth.x_d);
        assert_eq!(a["j"].parse::<f64>().unwrap(), depth.j);
        assert_eq!(b["j"].parse::<f64>().unwrap(), depth.j_eq1);
        agent_steps += a["steps"].parse::<usize>().unwrap();
        eq1_steps += b["steps"].parse::<usize>().unwrap();
        assert_eq!(
            a["frames"].parse::<usize>().unwrap(),
            a["steps"].parse::<usize>().unwrap() + 1
        );
    }
    assert_eq!(report.results.len(), n);
    for (t, _) in STEP_TOPICS {
        assert_eq!(
            topics[&format!("/neuroretract/{t}")].len(),
            agent_steps,
            "{t}"
        );
        assert_eq!(
            topics[&format!("/neuroretract/eq1/{t}")].len(),
            eq1_steps,
            "{t}"
        );
    }
    // Filmed: the links on /tf and the joints, one more per episode.
    assert_eq!(topics["/tf"].len(), agent_steps + n);
    assert_eq!(topics["/neuroretract/eq1/tf"].len(), eq1_steps + n);
    assert_eq!(
        types["/neuroretract/measured_js"],
        "sensor_msgs/msg/JointState"
    );
    let meta = &metadata(&path, "neuroretract")[0];
    assert_eq!(
        (meta["env"].as_str(), meta["controller"].as_str()),
        ("arm", "agent")
    );
}

#[test]
fn bench_mcap_records_a_trained_agents_scored_episodes() {
    // `bench --agent --mcap`: the file holds the agent's first patients,
    // the very episodes scored (their J's mean is the scorecard's), and
    // says which agent drove them.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("agent.mcap");
    let agent = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("bench/agents/surgery-deep-ddpg-seed0")
        .display()
        .to_string();
    let (code, out, err) = neuroretract(&[
        "bench",
        "surgery-deep",
        "--agent",
        &agent,
        "--patients",
        "2",
        "--json",
        "--mcap",
        path.to_str().unwrap(),
        "--mcap-patients",
        "2",
    ]);
    assert_eq!(code, 0, "{err}");
    let card: serde_json::Value = serde_json::from_str(&out).unwrap();
    let line = &card["controllers"][0];
    assert!(line["name"].as_str().unwrap().starts_with("agent "));
    let j: Vec<f64> = (0..2)
        .map(|k| {
            metadata(&path, &format!("episode_{k}"))[0]["j"]
                .parse()
                .unwrap()
        })
        .collect();
    let mean = (j[0] + j[1]) / 2.0;
    let scored = line["j_mean"]["value"].as_f64().unwrap();
    assert!(
        (mean - scored).abs() <= 1e-9 * scored.abs().max(1.0),
        "{j:?} against the scorecard's mean {scored}"
    );
    let meta = &metadata(&path, "neuroretract")[0];
    assert_eq!(meta["suite"], "surgery-deep");
    assert_eq!(meta["controller"], "agent");
    let (topics, _, _) = read_mcap(&path);
    let steps: usize = (0..2)
        .map(|k| {
            metadata(&path, &format!("episode_{k}"))[0]["steps"]
                .parse::<usize>()
                .unwrap()
        })
        .sum();
    assert_eq!(topics["/neuroretract/servo_cv"].len(), steps);
}
