#!/usr/bin/env python3
"""Writes a rosbag2 MCAP recording of TF with `rosbags` (an independent writer), as a robot's
odometry would record it, for `o3dsim bag import --tf-from`.

Usage: write_tf_bag.py OUT_DIR --start-s S --end-s E [--rate-hz R] [--gap-s A B]
                       [--speed-mps V] [--mount-z-m Z]

- /tf_static: base_link -> camera_base, Z m up (a camera mounted on the robot).
- /tf: map -> base_link at R Hz from S to E s (stamps and log times in ns), none in [A, B];
  the robot drives along +x at V m/s from x = 0 at S.
OUT_DIR is a rosbag2 folder (metadata.yaml + one .mcap). Prints a JSON summary.
"""
import argparse
import json

from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--start-s", type=float, required=True)
    ap.add_argument("--end-s", type=float, required=True)
    ap.add_argument("--rate-hz", type=float, default=50.0)
    ap.add_argument("--gap-s", type=float, nargs=2, default=None)
    ap.add_argument("--speed-mps", type=float, default=0.5)
    ap.add_argument("--mount-z-m", type=float, default=0.5)
    args = ap.parse_args()

    ts = get_typestore(Stores.ROS2_HUMBLE)
    TFMessage = ts.types["tf2_msgs/msg/TFMessage"]
    TransformStamped = ts.types["geometry_msgs/msg/TransformStamped"]
    Transform = ts.types["geometry_msgs/msg/Transform"]
    Vector3 = ts.types["geometry_msgs/msg/Vector3"]
    Quaternion = ts.types["geometry_msgs/msg/Quaternion"]
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]

    def stamped(stamp_ns, parent, child, x, z):
        sec, nsec = divmod(stamp_ns, 1_000_000_000)
        return TransformStamped(
            header=Header(stamp=Time(sec=sec, nanosec=nsec), frame_id=parent),
            child_frame_id=child,
            transform=Transform(translation=Vector3(x=x, y=0.0, z=z), rotation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)),
        )

    start_ns = round(args.start_s * 1e9)
    end_ns = round(args.end_s * 1e9)
    period_ns = round(1e9 / args.rate_hz)
    gap = [round(g * 1e9) for g in args.gap_s] if args.gap_s else None
    written = []
    with Writer(args.out, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        msgtype = TFMessage.__msgtype__
        tf_static = w.add_connection("/tf_static", msgtype, typestore=ts)
        tf = w.add_connection("/tf", msgtype, typestore=ts)
        mount = TFMessage(transforms=[stamped(start_ns, "base_link", "camera_base", 0.0, args.mount_z_m)])
        w.write(tf_static, start_ns, ts.serialize_cdr(mount, msgtype))
        t = start_ns
        while t <= end_ns:
            if not (gap and gap[0] <= t <= gap[1]):
                x = args.speed_mps * (t - start_ns) * 1e-9
                msg = TFMessage(transforms=[stamped(t, "map", "base_link", x, 0.0)])
                w.write(tf, t, ts.serialize_cdr(msg, msgtype))
                written.append(t)
            t += period_ns
    print(json.dumps({"tf": len(written), "first_ns": written[0] if written else None,
                      "last_ns": written[-1] if written else None}))


if __name__ == "__main__":
    main()
