#!/usr/bin/env python3
"""Independent DDS peer: a simulator's clock on Cyclone DDS (PyPI `cyclonedds`). Publishes
`rosgraph_msgs/msg/Clock` on `/clock` (DDS topic `rt/clock`, type
`rosgraph_msgs::msg::dds_::Clock_`, written here from rosgraph_msgs/msg/Clock.msg
`builtin_interfaces/Time clock` and builtin_interfaces/msg/Time.msg `int32 sec, uint32 nanosec`),
with the QoS a simulator's clock publisher uses (reliable, volatile, keep last 1), at
`--rate-hz`, always the same time `--sec`/`--nanosec` (or advancing by the wall time elapsed
with `--advance`), until killed or `--duration-s` passes.

Prints `clock_publisher: publishing SEC.NANOSEC` once the writer exists. Run inside
`shared/tools/netns-lo` only. Usage:
  clock_publisher.py [--domain N] --sec S [--nanosec NS] [--rate-hz 20] [--advance] [--duration-s 60]
"""
import argparse
import os
import sys
import time
from dataclasses import dataclass

if os.environ.get("O3DSIM_IN_NETNS") != "1":
    sys.exit("clock_publisher.py opens DDS: run it inside shared/tools/netns-lo")
os.environ.setdefault(
    "CYCLONEDDS_URI",
    "<CycloneDDS><Domain><General><Interfaces><NetworkInterface name=\"lo\" multicast=\"true\"/>"
    "</Interfaces></General></Domain></CycloneDDS>",
)

from cyclonedds.core import Policy, Qos  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.idl import IdlStruct  # noqa: E402
from cyclonedds.idl.types import int32, uint32  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32
    nanosec: uint32


@dataclass
class Clock(IdlStruct, typename="rosgraph_msgs::msg::dds_::Clock_"):
    clock: Time


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--domain", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "0")))
    ap.add_argument("--sec", type=int, required=True)
    ap.add_argument("--nanosec", type=int, default=0)
    ap.add_argument("--rate-hz", type=float, default=20.0)
    ap.add_argument("--advance", action="store_true", help="advance with the wall time elapsed")
    ap.add_argument("--duration-s", type=float, default=120.0)
    a = ap.parse_args()

    dp = DomainParticipant(a.domain)
    qos = Qos(Policy.Reliability.Reliable(max_blocking_time=duration(seconds=1)),
              Policy.Durability.Volatile, Policy.History.KeepLast(1),
              Policy.DataRepresentation(use_cdrv0_representation=True))
    writer = DataWriter(dp, Topic(dp, "rt/clock", Clock), qos=qos)
    print(f"clock_publisher: publishing {a.sec}.{a.nanosec:09d}", flush=True)
    start = time.time()
    base_ns = a.sec * 1_000_000_000 + a.nanosec
    while time.time() - start < a.duration_s:
        ns = base_ns + (int((time.time() - start) * 1e9) if a.advance else 0)
        writer.write(Clock(clock=Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)))
        time.sleep(1.0 / a.rate_hz)


if __name__ == "__main__":
    main()
