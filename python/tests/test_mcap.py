"""`neuroretract eval --mcap` files read back with the MCAP tools of the ROS 2
world (the `mcap` and `mcap-ros2-support` packages): every CRTK topic has one
message per control step, the ROS 2 types, and the values of the `--json`
report (the truth on `truth/*`, the sensors' readings on `measured_*`); the
arm's links and joints are on /tf and measured_js."""

from __future__ import annotations

import math
import struct
from collections import defaultdict

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from conftest import run_cli

NS = "/neuroretract"
EQ1 = "/neuroretract/eq1"
STEP_TOPICS = {
    "measured_cf": "geometry_msgs/msg/WrenchStamped",
    "measured_cp": "geometry_msgs/msg/PoseStamped",
    "measured_cv": "geometry_msgs/msg/TwistStamped",
    "servo_cv": "geometry_msgs/msg/TwistStamped",
    "truth/x_m": "std_msgs/msg/Float64",
    "truth/force_n": "std_msgs/msg/Float64",
    "truth/v_m_s": "std_msgs/msg/Float64",
    "truth/pressure_pa": "std_msgs/msg/Float64",
    "truth/peak_pressure_pa": "std_msgs/msg/Float64",
    "target_m": "std_msgs/msg/Float64",
    "eq1_speed_m_s": "std_msgs/msg/Float64",
    "reward": "std_msgs/msg/Float64",
}


class Msg:
    """One decoded message: its ROS 2 message and the record's times, ns."""

    def __init__(self, message, ros_msg):
        self.ros_msg = ros_msg
        self.log_time_ns = message.log_time
        self.publish_time_ns = message.publish_time


def read(path):
    """Decoded messages by topic, each topic's schema name, and the file's
    metadata records (name -> list of dicts)."""
    by_topic, types = defaultdict(list), {}
    meta = defaultdict(list)
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, ros_msg in reader.iter_decoded_messages():
            assert channel.message_encoding == "cdr"
            assert schema.encoding == "ros2msg"
            types[channel.topic] = schema.name
            by_topic[channel.topic].append(Msg(message, ros_msg))
        for rec in reader.iter_metadata():
            meta[rec.name].append(dict(rec.metadata))
    return by_topic, types, meta


def stamp_ns(msg):
    s = msg.ros_msg.header.stamp
    return s.sec * 1_000_000_000 + s.nanosec


def check_steps(by_topic, types, ns, report, ts_s):
    steps = report["steps"]
    for name, ty in STEP_TOPICS.items():
        topic = f"{ns}/{name}"
        assert types[topic] == ty, topic
        assert len(by_topic[topic]) == steps, topic
    cf = by_topic[f"{ns}/measured_cf"]
    # Header stamps are the steps' sim times, the log times the same instant.
    for k, m in enumerate(cf):
        assert m.ros_msg.header.frame_id == "world"
        assert stamp_ns(m) == m.log_time_ns == m.publish_time_ns
        assert abs(stamp_ns(m) - (k + 1) * ts_s * 1e9) <= 2, k
    # The report is the truth's.
    assert max(m.ros_msg.data for m in by_topic[f"{ns}/truth/force_n"]) == report["peak_force_N"]
    assert by_topic[f"{ns}/truth/x_m"][-1].ros_msg.data == report["x_end"]
    assert {m.ros_msg.data for m in by_topic[f"{ns}/target_m"]} == {report["x_d"]}
    peak = max(m.ros_msg.data for m in by_topic[f"{ns}/truth/peak_pressure_pa"])
    assert peak == report["peak_pressure_Pa"]


def test_a_kinematic_eq1_episode_reads_back_with_the_reports_values(cli, tmp_path):
    path = tmp_path / "eq1.mcap"
    report = run_cli(cli, "eval", "--json", "--mcap", str(path))
    by_topic, types, meta = read(path)
    (info,) = meta["neuroretract"]
    assert info["controller"] == "eq1" and info["env"] == "kinematic"
    ts_s = float(info["ts_s"])
    check_steps(by_topic, types, NS, report, ts_s)
    # The Eq. 1 comparison of the same seed: for --controller eq1 the same
    # episode, message for message.
    check_steps(by_topic, types, EQ1, report, ts_s)
    for a, b in zip(by_topic[f"{NS}/measured_cp"], by_topic[f"{EQ1}/measured_cp"]):
        assert a.ros_msg.pose.position.x == b.ros_msg.pose.position.x
        assert (a.ros_msg.pose.position.y, a.ros_msg.pose.position.z) == (0.0, 0.0)
        assert a.ros_msg.pose.orientation.w == 1.0
    # The kinematic model has no links or joints.
    assert "/tf" not in types and f"{NS}/measured_js" not in types
    # Along +X exactly; the seed's task has exact sensors, so the force
    # sensed is the truth to the last bit.
    cf = by_topic[f"{NS}/measured_cf"]
    assert max(m.ros_msg.wrench.force.x for m in cf) == report["peak_force_N"]
    truth = by_topic[f"{NS}/truth/force_n"]
    assert [m.ros_msg.wrench.force.x for m in cf] == [m.ros_msg.data for m in truth]
    episodes = [meta["episode_0"][0], meta["episode_1"][0]]
    assert [e["namespace"] for e in episodes] == [NS, EQ1]
    assert float(episodes[0]["j"]) == report["J"]
    assert float(episodes[1]["j"]) == report["J_eq1"]


def test_on_a_noisy_task_measured_cf_is_the_sensors_reading_not_the_truth(cli, tmp_path):
    """`robust` reads the force through a noisy sensor: `measured_cf` holds
    the readings, `truth/force_n` the contact force, and they differ by the
    sensor's noise (a few percent of the peak at most)."""
    path = tmp_path / "robust.mcap"
    report = run_cli(cli, "eval", "--preset", "robust", "--json", "--mcap", str(path))
    by_topic, types, meta = read(path)
    check_steps(by_topic, types, NS, report, float(meta["neuroretract"][0]["ts_s"]))
    sensed = [m.ros_msg.wrench.force.x for m in by_topic[f"{NS}/measured_cf"]]
    truth = [m.ros_msg.data for m in by_topic[f"{NS}/truth/force_n"]]
    differ = sum(a != b for a, b in zip(sensed, truth))
    assert differ > len(truth) // 2, (differ, len(truth))
    worst = max(abs(a - b) for a, b in zip(sensed, truth))
    assert 0.0 < worst < 0.1 * report["peak_force_N"], worst


def test_a_one_episode_arm_evaluation_has_links_on_tf_and_urdf_joints(cli, tmp_path):
    path = tmp_path / "arm.mcap"
    report = run_cli(cli, "eval", "--env", "arm", "--json", "--mcap", str(path))
    by_topic, types, meta = read(path)
    (info,) = meta["neuroretract"]
    assert info["env"] == "arm"
    check_steps(by_topic, types, NS, report, float(info["ts_s"]))
    steps = report["steps"]
    assert types["/tf"] == "tf2_msgs/msg/TFMessage"
    assert types[f"{EQ1}/tf"] == "tf2_msgs/msg/TFMessage"
    assert types[f"{NS}/measured_js"] == "sensor_msgs/msg/JointState"
    tf = by_topic["/tf"]
    # The reset's pose, then one per step.
    assert len(tf) == steps + 1
    links = [t.child_frame_id for t in tf[0].ros_msg.transforms]
    assert "blade" in links and len(links) >= 7
    for m in tf:
        assert [t.child_frame_id for t in m.ros_msg.transforms] == links
        for t in m.ros_msg.transforms:
            assert t.header.frame_id == "world"
            q = t.transform.rotation
            assert abs(q.x**2 + q.y**2 + q.z**2 + q.w**2 - 1.0) < 1e-5
    js = by_topic[f"{NS}/measured_js"]
    assert len(js) == steps + 1
    names = list(js[0].ros_msg.name)
    assert len(names) == 6 and len(set(names)) == 6
    for m in js:
        assert list(m.ros_msg.name) == names
        assert len(m.ros_msg.position) == 6
        assert all(math.isfinite(q) for q in m.ros_msg.position)
        assert list(m.ros_msg.velocity) == [] and list(m.ros_msg.effort) == []
    # The blade moves: its link's translation changes over the episode.
    def blade(m):
        t = next(t for t in m.ros_msg.transforms if t.child_frame_id == "blade")
        return (t.transform.translation.x, t.transform.translation.y, t.transform.translation.z)

    assert math.dist(blade(tf[0]), blade(tf[-1])) > 0.5 * report["x_end"]


def test_the_cdr_layout_is_aligned_from_the_end_of_the_encapsulation_header(cli, tmp_path):
    """The bytes themselves, without a ROS decoder: a WrenchStamped is the
    little-endian header 00 01 00 00, then (offsets from its end) sec at 0,
    nanosec at 4, the frame's length 6 at 8, "world\\0" at 12..18, padding
    to 24 and the force's doubles from 24 (8-byte aligned)."""
    path = tmp_path / "eq1.mcap"
    report = run_cli(cli, "eval", "--json", "--mcap", str(path))
    with open(path, "rb") as f:
        raw = [
            m.data
            for _, _, m in make_reader(f).iter_messages(topics=[f"{NS}/measured_cf"])
        ]
    assert len(raw) == report["steps"]
    data = raw[-1]
    assert data[:4] == b"\x00\x01\x00\x00"
    body = data[4:]
    sec, nanosec, n = struct.unpack_from("<iII", body, 0)
    assert n == len("world") + 1 and body[12:18] == b"world\x00"
    assert body[18:24] == bytes(6)
    fx, fy, fz, tx, ty, tz = struct.unpack_from("<6d", body, 24)
    assert len(body) == 24 + 6 * 8
    assert (fy, fz, tx, ty, tz) == (0.0,) * 5
    assert 0.0 <= fx <= report["peak_force_N"]
    assert sec * 10**9 + nanosec > 0
