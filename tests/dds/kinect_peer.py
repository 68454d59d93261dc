#!/usr/bin/env python3
"""Independent DDS peer: an Azure-Kinect-driver-like publisher on Cyclone DDS (PyPI `cyclonedds`).

Publishes, on the driver's topic names (DDS names prefixed `rt/`), with the ROS 2 type names
(`sensor_msgs::msg::dds_::Image_` ...):
  /tf_static  base_link -> rgb_camera_link, translation (0, 0, 0.5)     (transient local)
  /tf         map -> base_link, translation (0.1 * i, 0, 0) per frame i
  /rgb/camera_info, /rgb/image_raw (bgra8), /depth_to_rgb/image_raw (16UC1, 1000 + i mm)
So frame i is expected at world_from_camera translation (0.1 * i, 0, 0.5), depth 1 + i/1000 m,
and colour pixel (x, y) = RGB (x % 256, y % 256, i % 256).

Run inside `shared/tools/netns-lo` only. Usage:
  kinect_peer.py --frames 10 --width 64 --height 48 --rate 15 [--domain N]
"""
import argparse
import sys
import time

import ros_idl

ros_idl.loopback_only("kinect_peer.py")
from ros_idl import (CameraInfo, DataWriter, DomainParticipant, Header, Image, Quaternion,  # noqa: E402
                     RegionOfInterest, TFMessage, Topic, Transform, TransformStamped, Vector3, latched_qos,
                     reliable_qos, time_from_ns as stamp)


def tf(ns, parent, child, x, y, z):
    return TransformStamped(
        header=Header(stamp=stamp(ns), frame_id=parent),
        child_frame_id=child,
        transform=Transform(translation=Vector3(x=x, y=y, z=z), rotation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)),
    )


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--width", type=int, default=64)
    ap.add_argument("--height", type=int, default=48)
    ap.add_argument("--rate", type=float, default=15.0)
    ros_idl.add_domain_arg(ap)
    ap.add_argument("--wait-s", type=float, default=20.0, help="wait this long for the node's readers")
    a = ap.parse_args()

    dp = DomainParticipant(a.domain)
    reliable = reliable_qos()
    latched = latched_qos()

    def writer(name, ty, qos):
        return DataWriter(dp, Topic(dp, "rt" + name, ty), qos=qos)

    w_static = writer("/tf_static", TFMessage, latched)
    w_tf = writer("/tf", TFMessage, reliable)
    w_info = writer("/rgb/camera_info", CameraInfo, reliable)
    w_rgb = writer("/rgb/image_raw", Image, reliable)
    w_depth = writer("/depth_to_rgb/image_raw", Image, reliable)

    deadline = time.time() + a.wait_s
    while time.time() < deadline:
        if all(len(w.get_matched_subscriptions()) > 0 for w in (w_rgb, w_depth, w_tf, w_info)):
            break
        time.sleep(0.05)
    else:
        print("kinect_peer: no subscriber matched; publishing anyway", file=sys.stderr)
    time.sleep(0.5)

    W, H = a.width, a.height
    t0 = 1_700_000_000_000_000_000
    w_static.write(TFMessage(transforms=[tf(t0, "base_link", "rgb_camera_link", 0.0, 0.0, 0.5)]))
    fx = fy = W * 0.8
    info = dict(
        height=H, width=W, distortion_model="plumb_bob", d=[0.0] * 5,
        k=[fx, 0.0, W / 2, 0.0, fy, H / 2, 0.0, 0.0, 1.0],
        r=[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p=[fx, 0.0, W / 2, 0.0, 0.0, fy, H / 2, 0.0, 0.0, 0.0, 1.0, 0.0],
        binning_x=0, binning_y=0, roi=RegionOfInterest(0, 0, 0, 0, False),
    )
    period = 1.0 / a.rate
    for i in range(a.frames):
        ns = t0 + i * 33_333_333
        hdr = Header(stamp=stamp(ns), frame_id="rgb_camera_link")
        w_tf.write(TFMessage(transforms=[tf(ns, "map", "base_link", 0.1 * i, 0.0, 0.0)]))
        w_info.write(CameraInfo(header=hdr, **info))
        bgra = bytearray(W * H * 4)
        for y in range(H):
            for x in range(W):
                o = (y * W + x) * 4
                bgra[o:o + 4] = bytes((i % 256, y % 256, x % 256, 255))
        w_rgb.write(Image(header=hdr, height=H, width=W, encoding="bgra8", is_bigendian=0, step=W * 4, data=list(bgra)))
        mm = 1000 + i
        depth = bytes((mm & 0xFF, mm >> 8)) * (W * H)
        w_depth.write(Image(header=hdr, height=H, width=W, encoding="16UC1", is_bigendian=0, step=W * 2, data=list(depth)))
        time.sleep(period)
    time.sleep(1.0)  # let reliable writers finish
    print(f"kinect_peer: published {a.frames} frames", file=sys.stderr)


if __name__ == "__main__":
    main()
