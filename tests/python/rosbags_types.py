#!/usr/bin/env python3
"""The o3dsim_msgs (and vision_msgs) message types round-tripped through rosbag2 MCAP with
`rosbags` (PyPI), an independent implementation of ROS 2 CDR and rosbag2.

The types come from rosbags' Jazzy type store plus this repository's ROS interface files
(msgs/ros/o3dsim_msgs/msg/*.msg, msgs/ros/vision_msgs/msg/*.msg), never from the Rust types.

  rosbags_types.py write OUT_DIR   writes a rosbag2 folder (metadata.yaml + .mcap) with one
                                   message per topic of SAMPLES below
  rosbags_types.py check FILE.mcap reads an MCAP file written by o3dsim (BagWriter), decodes
                                   each message with rosbags and compares it with SAMPLES;
                                   exits 1 naming every difference

The sample values are mirrored by nodes/rgbd_ingest/tests/rosbags_types.rs; change both together.
"""
import hashlib
import math
import pathlib
import sys

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

REPO = pathlib.Path(__file__).resolve().parents[2]


def typestore():
    ts = get_typestore(Stores.ROS2_JAZZY)
    for pkg in ("o3dsim_msgs", "vision_msgs"):
        types = {}
        for path in sorted((REPO / "msgs/ros" / pkg / "msg").glob("*.msg")):
            types.update(get_types_from_msg(path.read_text(), f"{pkg}/msg/{path.stem}"))
        ts.register(types)
    return ts


TS = typestore()
T = TS.types
STAMP_NS = 1_700_000_000_123_456_789
SNAPSHOT_DATA = bytes(range(256)) * 3


def header(frame, ns=STAMP_NS):
    sec, nsec = divmod(ns, 1_000_000_000)
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=frame)


def point(x, y, z):
    return T["geometry_msgs/msg/Point"](x=x, y=y, z=z)


def pose(x, y, z, qz, qw):
    return T["geometry_msgs/msg/Pose"](position=point(x, y, z),
                                       orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=qz, w=qw))


def vec3(x, y, z):
    return T["geometry_msgs/msg/Vector3"](x=x, y=y, z=z)


def instance(id_, label, conf, c, half, qz, qw, npts, ndet):
    return T["o3dsim_msgs/msg/Instance"](
        id=id_, label=label, label_confidence=conf, centroid=point(*c),
        aabb_min=point(*(a - h for a, h in zip(c, half))), aabb_max=point(*(a + h for a, h in zip(c, half))),
        obb_pose=pose(*c, qz, qw), obb_size=vec3(*(2 * h for h in half)), num_points=npts, num_detections=ndet)


def samples():
    """(topic, type, message) of every sample."""
    q45 = (math.sin(math.pi / 8), math.cos(math.pi / 8))
    goal = T["geometry_msgs/msg/PoseStamped"](header=header("map", STAMP_NS + 5), pose=pose(1.5, -2.25, 0.0, *q45))
    return [
        ("/o3dsim/instances", "o3dsim_msgs/msg/InstanceArray", T["o3dsim_msgs/msg/InstanceArray"](
            header=header("map"),
            instances=[instance(3, "sofa", 0.75, (4.5, 1.0, 0.5), (0.8, 0.4, 0.3), *q45, 1234, 7),
                       instance(7, "chaise longue é", 0.5, (-1.0, 2.5, 0.25), (0.2, 0.2, 0.25), 0.0, 1.0, 1, 2)])),
        ("/o3dsim/command_status", "o3dsim_msgs/msg/CommandStatus", T["o3dsim_msgs/msg/CommandStatus"](
            header=header("map"), command_id=42, command="go to the sofa", state=2,
            program='{"steps":[{"go_near":"sofa"}]}', step=1, num_steps=2, instance_id=-1, instance_label="",
            goal=goal, message="going to sofa #3")),
        ("/o3dsim/query_result", "o3dsim_msgs/msg/QueryResult", T["o3dsim_msgs/msg/QueryResult"](
            header=header("map"), query="the sofa", embedding_space="text", ids=np.array([3, 1], dtype=np.uint32),
            scores=np.array([0.9, 0.25], dtype=np.float32), labels=["sofa", "chair"], matched=True, message="")),
        ("/o3dsim/map_snapshot", "o3dsim_msgs/msg/MapSnapshot", T["o3dsim_msgs/msg/MapSnapshot"](
            header=header("map"), version=5, sha256=hashlib.sha256(SNAPSHOT_DATA).hexdigest(), source="room.o3dsim",
            num_instances=2, data=np.frombuffer(SNAPSHOT_DATA, dtype=np.uint8))),
        ("/semantic/labels", "o3dsim_msgs/msg/LabelTable", T["o3dsim_msgs/msg/LabelTable"](
            header=header("camera"), ids=np.array([1, 2, 40000], dtype=np.uint32), labels=["chair", "sofa", ""])),
        ("/o3dsim/detections", "vision_msgs/msg/Detection3DArray", T["vision_msgs/msg/Detection3DArray"](
            header=header("map"),
            detections=[T["vision_msgs/msg/Detection3D"](
                header=header("map"),
                results=[T["vision_msgs/msg/ObjectHypothesisWithPose"](
                    hypothesis=T["vision_msgs/msg/ObjectHypothesis"](class_id="sofa", score=0.75),
                    pose=T["geometry_msgs/msg/PoseWithCovariance"](
                        pose=pose(4.5, 1.0, 0.5, *q45), covariance=np.array([0.5 * k for k in range(36)])))],
                bbox=T["vision_msgs/msg/BoundingBox3D"](center=pose(4.5, 1.0, 0.5, *q45), size=vec3(1.6, 0.8, 0.6)),
                id="3")])),
    ]


def differences(path, got, want):
    """Paths where two decoded values differ."""
    if hasattr(want, "__dataclass_fields__"):
        if type(got).__name__ != type(want).__name__:
            return [f"{path}: type {type(got).__name__} != {type(want).__name__}"]
        out = []
        for name in want.__dataclass_fields__:
            out += differences(f"{path}.{name}", getattr(got, name), getattr(want, name))
        return out
    if isinstance(want, np.ndarray) or isinstance(got, np.ndarray):
        g, w = np.asarray(got), np.asarray(want)
        if g.shape != w.shape or g.dtype != w.dtype or not np.array_equal(g, w):
            return [f"{path}: {g.dtype}{g.shape} {g[:8]} != {w.dtype}{w.shape} {w[:8]}"]
        return []
    if isinstance(want, list):
        if len(got) != len(want):
            return [f"{path}: {len(got)} items != {len(want)}"]
        return [d for i, (g, w) in enumerate(zip(got, want)) for d in differences(f"{path}[{i}]", g, w)]
    if type(got) is not type(want) or got != want:
        return [f"{path}: {got!r} != {want!r}"]
    return []


def write(out):
    with Writer(out, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        for k, (topic, ty, msg) in enumerate(samples()):
            c = w.add_connection(topic, ty, typestore=TS)
            w.write(c, STAMP_NS + k, TS.serialize_cdr(msg, ty))
    print(f"wrote {len(samples())} messages to {out}")


def check(path):
    from mcap.reader import make_reader

    want = {topic: (ty, msg) for topic, ty, msg in samples()}
    seen, problems = set(), []
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            if channel.topic not in want:
                problems.append(f"unexpected topic {channel.topic}")
                continue
            ty, expected = want[channel.topic]
            if schema.name != ty:
                problems.append(f"{channel.topic}: schema {schema.name!r}, want {ty!r}")
                continue
            if channel.message_encoding != "cdr":
                problems.append(f"{channel.topic}: message encoding {channel.message_encoding!r}")
            seen.add(channel.topic)
            problems += differences(channel.topic, TS.deserialize_cdr(message.data, ty), expected)
    problems += [f"{t}: missing" for t in want if t not in seen]
    if problems:
        print("\n".join(problems), file=sys.stderr)
        sys.exit(1)
    print(f"{len(seen)} messages equal the samples")


def main():
    if len(sys.argv) != 3 or sys.argv[1] not in ("write", "check"):
        sys.exit(__doc__)
    (write if sys.argv[1] == "write" else check)(sys.argv[2])


if __name__ == "__main__":
    main()
