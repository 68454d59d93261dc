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
import time

import ros_idl

ros_idl.loopback_only("clock_publisher.py")
from ros_idl import Clock, DataWriter, DomainParticipant, Topic, reliable_qos, time_from_ns  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ros_idl.add_domain_arg(ap)
    ap.add_argument("--sec", type=int, required=True)
    ap.add_argument("--nanosec", type=int, default=0)
    ap.add_argument("--rate-hz", type=float, default=20.0)
    ap.add_argument("--advance", action="store_true", help="advance with the wall time elapsed")
    ap.add_argument("--duration-s", type=float, default=120.0)
    a = ap.parse_args()

    dp = DomainParticipant(a.domain)
    writer = DataWriter(dp, Topic(dp, "rt/clock", Clock), qos=reliable_qos(depth=1, xcdr1=True))
    print(f"clock_publisher: publishing {a.sec}.{a.nanosec:09d}", flush=True)
    start = time.time()
    base_ns = a.sec * 1_000_000_000 + a.nanosec
    while time.time() - start < a.duration_s:
        ns = base_ns + (int((time.time() - start) * 1e9) if a.advance else 0)
        writer.write(Clock(clock=time_from_ns(ns)))
        time.sleep(1.0 / a.rate_hz)


if __name__ == "__main__":
    main()
