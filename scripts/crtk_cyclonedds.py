"""Decode a CRTK device's measured_cf with Eclipse Cyclone DDS (the Python
`cyclonedds` package), a DDS implementation that is not the project's.

    python3 scripts/crtk_cyclonedds.py NAMESPACE SECONDS [LAST_STAMP_S]

Subscribes to `rt/NAMESPACE/measured_cf` (geometry_msgs/msg/WrenchStamped,
ROS 2's DDS type name) for at most SECONDS, or until a sample stamped
LAST_STAMP_S (s) or later arrives, and prints one JSON line per sample: the stamp (s, ns), the frame and the
force (N). Run it where the device runs (the tests: inside their network
namespace).
"""

import json
import sys
import time
from dataclasses import dataclass

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import float64, int32, uint32
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32
    nanosec: uint32


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str


@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: float64
    y: float64
    z: float64


@dataclass
class Wrench(IdlStruct, typename="geometry_msgs::msg::dds_::Wrench_"):
    force: Vector3
    torque: Vector3


@dataclass
class WrenchStamped(IdlStruct, typename="geometry_msgs::msg::dds_::WrenchStamped_"):
    header: Header
    wrench: Wrench


def main() -> int:
    namespace, seconds = sys.argv[1].strip("/"), float(sys.argv[2])
    last_s = float(sys.argv[3]) if len(sys.argv) > 3 else float("inf")
    participant = DomainParticipant(0)
    topic = Topic(participant, f"rt/{namespace}/measured_cf", WrenchStamped)
    # Reliable, keeping every sample (the device's writer is reliable).
    qos = Qos(
        Policy.Reliability.Reliable(duration(seconds=1)),
        Policy.History.KeepLast(1000),
    )
    reader = DataReader(participant, topic, qos=qos)
    seen = 0
    done = False
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and not done:
        for m in reader.take(N=64):
            if not isinstance(m, WrenchStamped):
                continue  # a writer's disposal, not a sample
            f = m.wrench.force
            print(
                json.dumps(
                    {
                        "sec": m.header.stamp.sec,
                        "nanosec": m.header.stamp.nanosec,
                        "frame_id": m.header.frame_id,
                        "force": [f.x, f.y, f.z],
                    }
                ),
                flush=True,
            )
            seen += 1
            done |= m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 >= last_s
        time.sleep(0.002)
    return 0 if seen else 1


if __name__ == "__main__":
    sys.exit(main())
