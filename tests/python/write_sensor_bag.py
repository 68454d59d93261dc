#!/usr/bin/env python3
"""Writes a small Azure-Kinect-like rosbag2 MCAP recording with `rosbags` (an independent
writer, its Jazzy type store), for `o3dsim bag play` tests.

Usage: write_sensor_bag.py OUT_DIR [--frames N] [--width W] [--height H]

OUT_DIR is a rosbag2 folder (metadata.yaml + one .mcap). Frame i (0..N) has stamp and log time
T0 + i * PERIOD ns (T0 = 1_700_000_000_000_000_000, PERIOD = 100 ms) on:
- /rgb/image_raw (sensor_msgs/Image rgb8, reliable): pixel (x, y) = [(10 x + i) % 256, (20 y) % 256, 200]
- /depth_to_rgb/image_raw (16UC1 little endian, reliable): every pixel 1000 + i mm
- /rgb/camera_info (best effort, keep last 5): plumb_bob, d = [0.1, -0.2, 0, 0, 0.05],
  fx = fy = 0.8 W, cx = W / 2, cy = H / 2
- /tf (reliable, keep last 100): map -> base_link, x = 0.1 i, yaw 0
and once, at T0, /tf_static (reliable, transient local, keep last 1): base_link ->
rgb_camera_link, (0.1, 0, 0.5). Frames are `rgb_camera_link`. Prints a JSON summary.
"""
import argparse
import json

from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.metadata import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.typesys import Stores, get_typestore

T0 = 1_700_000_000_000_000_000
PERIOD = 100_000_000


def qos(reliability, durability, depth):
    zero = QosTime(sec=0, nsec=0)
    return Qos(
        history=QosHistory.KEEP_LAST, depth=depth, reliability=reliability, durability=durability,
        deadline=zero, lifespan=zero, liveliness=QosLiveliness.AUTOMATIC, liveliness_lease_duration=zero,
        avoid_ros_namespace_conventions=False,
    )


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--frames", type=int, default=5)
    ap.add_argument("--width", type=int, default=8)
    ap.add_argument("--height", type=int, default=6)
    a = ap.parse_args()
    W, H = a.width, a.height

    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types
    import numpy as np

    def header(ns, frame):
        sec, nsec = divmod(ns, 1_000_000_000)
        return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=frame)

    def tf(ns, parent, child, x, y, z):
        return T["tf2_msgs/msg/TFMessage"](transforms=[T["geometry_msgs/msg/TransformStamped"](
            header=header(ns, parent), child_frame_id=child,
            transform=T["geometry_msgs/msg/Transform"](
                translation=T["geometry_msgs/msg/Vector3"](x=x, y=y, z=z),
                rotation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)))])

    reliable = qos(QosReliability.RELIABLE, QosDurability.VOLATILE, 10)
    sensor = qos(QosReliability.BEST_EFFORT, QosDurability.VOLATILE, 5)
    latched = qos(QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL, 1)
    fx = 0.8 * W
    counts = {}
    with Writer(a.out, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        def conn(topic, ty, q):
            return w.add_connection(topic, ty, typestore=ts, offered_qos_profiles=[q])

        c_static = conn("/tf_static", "tf2_msgs/msg/TFMessage", latched)
        c_tf = conn("/tf", "tf2_msgs/msg/TFMessage", qos(QosReliability.RELIABLE, QosDurability.VOLATILE, 100))
        c_info = conn("/rgb/camera_info", "sensor_msgs/msg/CameraInfo", sensor)
        c_rgb = conn("/rgb/image_raw", "sensor_msgs/msg/Image", reliable)
        c_depth = conn("/depth_to_rgb/image_raw", "sensor_msgs/msg/Image", reliable)

        def write(c, t, msg):
            w.write(c, t, ts.serialize_cdr(msg, c.msgtype))
            counts[c.topic] = counts.get(c.topic, 0) + 1

        write(c_static, T0, tf(T0, "base_link", "rgb_camera_link", 0.1, 0.0, 0.5))
        for i in range(a.frames):
            t = T0 + i * PERIOD
            info = T["sensor_msgs/msg/CameraInfo"](
                header=header(t, "rgb_camera_link"), height=H, width=W, distortion_model="plumb_bob",
                d=np.array([0.1, -0.2, 0.0, 0.0, 0.05]),
                k=np.array([fx, 0.0, W / 2, 0.0, fx, H / 2, 0.0, 0.0, 1.0]),
                r=np.array([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]),
                p=np.array([fx, 0.0, W / 2, 0.0, 0.0, fx, H / 2, 0.0, 0.0, 0.0, 1.0, 0.0]),
                binning_x=0, binning_y=0,
                roi=T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False),
            )
            write(c_info, t, info)
            rgb = bytearray()
            for y in range(H):
                for x in range(W):
                    rgb += bytes([(10 * x + i) % 256, (20 * y) % 256, 200])
            write(c_rgb, t, T["sensor_msgs/msg/Image"](
                header=header(t, "rgb_camera_link"), height=H, width=W, encoding="rgb8", is_bigendian=0,
                step=W * 3, data=np.frombuffer(bytes(rgb), dtype=np.uint8)))
            depth = (1000 + i).to_bytes(2, "little") * (W * H)
            write(c_depth, t, T["sensor_msgs/msg/Image"](
                header=header(t, "rgb_camera_link"), height=H, width=W, encoding="16UC1", is_bigendian=0,
                step=W * 2, data=np.frombuffer(depth, dtype=np.uint8)))
            write(c_tf, t, tf(t, "map", "base_link", 0.1 * i, 0.0, 0.0))
    print(json.dumps({"messages": counts, "first_ns": T0, "last_ns": T0 + (a.frames - 1) * PERIOD}))


if __name__ == "__main__":
    main()
