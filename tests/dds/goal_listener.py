#!/usr/bin/env python3
"""Independent DDS peer: a Nav2-like `/goal_pose` listener on Cyclone DDS (PyPI `cyclonedds`).

Subscribes `/goal_pose` (DDS topic `rt/goal_pose`, type `geometry_msgs::msg::dds_::PoseStamped_`,
reliable, volatile, as RViz's "2D Goal Pose" and Nav2's bt_navigator use it). Prints one line
`MATCHED` on stdout once a writer is matched, then one JSON line per goal received:
  {"frame_id": "map", "stamp_ns": ..., "x": ..., "y": ..., "z": ..., "qx": ..., "qy": ..., "qz": ..., "qw": ...}
and exits 0 after `--count` goals (1), or 1 on timeout.

Run inside `shared/tools/netns-lo` only. Usage: goal_listener.py [--domain N] [--timeout-s 20] [--count 1]
"""
import argparse
import json
import sys
import time

import ros_idl

ros_idl.loopback_only("goal_listener.py")
from ros_idl import DataReader, DomainParticipant, PoseStamped, Topic, reliable_qos  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ros_idl.add_domain_arg(ap)
    ap.add_argument("--topic", default="/goal_pose")
    ap.add_argument("--timeout-s", type=float, default=20.0)
    ap.add_argument("--count", type=int, default=1)
    a = ap.parse_args()

    dp = DomainParticipant(a.domain)
    reader = DataReader(dp, Topic(dp, "rt" + a.topic, PoseStamped), qos=reliable_qos())
    deadline = time.time() + a.timeout_s
    matched = False
    got = 0
    while time.time() < deadline and got < a.count:
        if not matched and len(reader.get_matched_publications()) > 0:
            matched = True
            print("MATCHED", flush=True)
        for m in reader.take(N=10):
            if not isinstance(m, PoseStamped):
                continue
            p, q = m.pose.position, m.pose.orientation
            print(json.dumps({
                "frame_id": m.header.frame_id,
                "stamp_ns": m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec,
                "x": p.x, "y": p.y, "z": p.z, "qx": q.x, "qy": q.y, "qz": q.z, "qw": q.w,
            }), flush=True)
            got += 1
        time.sleep(0.005)
    if got < a.count:
        print(f"goal_listener: {got} of {a.count} goals before the timeout", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
