#!/usr/bin/env python3
"""Independent DDS peer: a subscriber of the topics the o3dsim nodes publish, on Cyclone DDS
(PyPI `cyclonedds`).

The types below (and the common ones, in ros_idl.py) are written by hand from the ROS 2 (Jazzy) .msg definitions (sensor_msgs,
visualization_msgs, vision_msgs 4.x, nav_msgs, geometry_msgs, tf2_msgs, rosgraph_msgs, std_msgs)
and from this repository's msgs/ros/o3dsim_msgs/msg/*.msg, in the rmw naming
`pkg::msg::dds_::Name_` and DDS topic `rt/<topic>`; nothing is taken from the Rust types.

Each `--sub TOPIC=TYPE[:QOS[:COUNT]]` opens one reader (QOS `latched`: reliable, transient local, keep
last 1, as rclcpp's latched publishers and RViz/Nav2 map subscribers; `reliable`: reliable,
volatile, keep last 10; `sensor`: best effort, volatile, keep last 5). Prints `MATCHED TOPIC` when
a writer matched, then one JSON line per message received:
  {"topic": "/o3dsim/instances", "type": "o3dsim_msgs/msg/InstanceArray", "msg": {...}}
with every field decoded. Byte arrays are summarised as {"len", "sha256"} (and `values` when
short); a PointCloud2 also gets `points` (x, y, z per point, read with the offsets and datatypes
its `fields` announce) and `rgb` ([r, g, b] from the packed rgb/rgba field); an OccupancyGrid's
data gets `counts` per cell value. With `--flat`, each message is instead printed as one line per
leaf field, `TOPIC<TAB>N<TAB>PATH<TAB>VALUE` (N: the message's index on its topic, PATH dotted
with list indices, VALUE as JSON with strings unquoted), for readers without a JSON parser.
With `--save-data DIR`, the bytes of each message's `data` field are also written to
DIR/<topic, '/' as '_'>.<N>.bin and the summary names that `file` (to decode a MapSnapshot's map).
Exits 0 once every reader has COUNT (default `--count`) messages, 1 on timeout. With
`--until-signal` it goes on reading after that, until SIGTERM or SIGINT (or the timeout), then
exits 0 if every reader had COUNT messages by then, else 1.

Run inside `shared/tools/netns-lo` only.
Usage: topic_subscriber.py [--domain N] [--timeout-s 30] [--count 1] [--save-data DIR] [--until-signal] --sub /o3dsim/map=nav_msgs/msg/OccupancyGrid:latched ...
"""
import argparse
import json
import os
import signal
import struct
import sys
import time
from dataclasses import dataclass

import ros_idl

ros_idl.loopback_only("topic_subscriber.py")
from ros_idl import (CameraInfo, Clock, CommandStatus, DataReader, DomainParticipant, Duration, Header,  # noqa: E402
                     IdlStruct, Image, Point, Pose, PoseStamped, String, TFMessage, Time, Topic, Vector3, array,
                     as_bytes, finite, float32, float64, int8, int32, latched_qos, reliable_qos, sensor_qos,
                     sequence, uint8, uint32, uint64)


# std_msgs (String, builtin_interfaces, rosgraph_msgs, tf2_msgs, the common geometry_msgs and
# sensor_msgs and o3dsim_msgs/CommandStatus: ros_idl.py)
@dataclass
class ColorRGBA(IdlStruct, typename="std_msgs::msg::dds_::ColorRGBA_"):
    r: float32
    g: float32
    b: float32
    a: float32


# geometry_msgs
@dataclass
class PoseWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::PoseWithCovariance_"):
    pose: Pose
    covariance: array[float64, 36]


# sensor_msgs
@dataclass
class PointField(IdlStruct, typename="sensor_msgs::msg::dds_::PointField_"):
    name: str
    offset: uint32
    datatype: uint8
    count: uint32


@dataclass
class PointCloud2(IdlStruct, typename="sensor_msgs::msg::dds_::PointCloud2_"):
    header: Header
    height: uint32
    width: uint32
    fields: sequence[PointField]
    is_bigendian: bool
    point_step: uint32
    row_step: uint32
    data: sequence[uint8]
    is_dense: bool


@dataclass
class CompressedImage(IdlStruct, typename="sensor_msgs::msg::dds_::CompressedImage_"):
    header: Header
    format: str
    data: sequence[uint8]


# visualization_msgs (Jazzy: texture, uv_coordinates, mesh_file)
@dataclass
class UVCoordinate(IdlStruct, typename="visualization_msgs::msg::dds_::UVCoordinate_"):
    u: float32
    v: float32


@dataclass
class MeshFile(IdlStruct, typename="visualization_msgs::msg::dds_::MeshFile_"):
    filename: str
    data: sequence[uint8]


@dataclass
class Marker(IdlStruct, typename="visualization_msgs::msg::dds_::Marker_"):
    header: Header
    ns: str
    id: int32
    type: int32
    action: int32
    pose: Pose
    scale: Vector3
    color: ColorRGBA
    lifetime: Duration
    frame_locked: bool
    points: sequence[Point]
    colors: sequence[ColorRGBA]
    texture_resource: str
    texture: CompressedImage
    uv_coordinates: sequence[UVCoordinate]
    text: str
    mesh_resource: str
    mesh_file: MeshFile
    mesh_use_embedded_materials: bool


@dataclass
class MarkerArray(IdlStruct, typename="visualization_msgs::msg::dds_::MarkerArray_"):
    markers: sequence[Marker]


# vision_msgs 4.x
@dataclass
class ObjectHypothesis(IdlStruct, typename="vision_msgs::msg::dds_::ObjectHypothesis_"):
    class_id: str
    score: float64


@dataclass
class ObjectHypothesisWithPose(IdlStruct, typename="vision_msgs::msg::dds_::ObjectHypothesisWithPose_"):
    hypothesis: ObjectHypothesis
    pose: PoseWithCovariance


@dataclass
class BoundingBox3D(IdlStruct, typename="vision_msgs::msg::dds_::BoundingBox3D_"):
    center: Pose
    size: Vector3


@dataclass
class Detection3D(IdlStruct, typename="vision_msgs::msg::dds_::Detection3D_"):
    header: Header
    results: sequence[ObjectHypothesisWithPose]
    bbox: BoundingBox3D
    id: str


@dataclass
class Detection3DArray(IdlStruct, typename="vision_msgs::msg::dds_::Detection3DArray_"):
    header: Header
    detections: sequence[Detection3D]


# nav_msgs
@dataclass
class MapMetaData(IdlStruct, typename="nav_msgs::msg::dds_::MapMetaData_"):
    map_load_time: Time
    resolution: float32
    width: uint32
    height: uint32
    origin: Pose


@dataclass
class OccupancyGrid(IdlStruct, typename="nav_msgs::msg::dds_::OccupancyGrid_"):
    header: Header
    info: MapMetaData
    data: sequence[int8]


# o3dsim_msgs, from msgs/ros/o3dsim_msgs/msg/*.msg
@dataclass
class Instance(IdlStruct, typename="o3dsim_msgs::msg::dds_::Instance_"):
    id: uint32
    label: str
    label_confidence: float32
    centroid: Point
    aabb_min: Point
    aabb_max: Point
    obb_pose: Pose
    obb_size: Vector3
    num_points: uint32
    num_detections: uint32


@dataclass
class InstanceArray(IdlStruct, typename="o3dsim_msgs::msg::dds_::InstanceArray_"):
    header: Header
    instances: sequence[Instance]


@dataclass
class MapSnapshot(IdlStruct, typename="o3dsim_msgs::msg::dds_::MapSnapshot_"):
    header: Header
    version: uint64
    sha256: str
    source: str
    num_instances: uint32
    data: sequence[uint8]


TYPES = {
    "std_msgs/msg/String": String,
    "rosgraph_msgs/msg/Clock": Clock,
    "geometry_msgs/msg/PoseStamped": PoseStamped,
    "tf2_msgs/msg/TFMessage": TFMessage,
    "sensor_msgs/msg/PointCloud2": PointCloud2,
    "sensor_msgs/msg/Image": Image,
    "sensor_msgs/msg/CompressedImage": CompressedImage,
    "sensor_msgs/msg/CameraInfo": CameraInfo,
    "visualization_msgs/msg/MarkerArray": MarkerArray,
    "vision_msgs/msg/Detection3DArray": Detection3DArray,
    "nav_msgs/msg/OccupancyGrid": OccupancyGrid,
    "o3dsim_msgs/msg/InstanceArray": InstanceArray,
    "o3dsim_msgs/msg/MapSnapshot": MapSnapshot,
    "o3dsim_msgs/msg/CommandStatus": CommandStatus,
}

# sensor_msgs/PointField datatypes → struct format (little endian added below).
POINT_FIELD_FORMATS = {1: "b", 2: "B", 3: "h", 4: "H", 5: "i", 6: "I", 7: "f", 8: "d"}


def to_json(v):
    """Every field as JSON-ready values; an OccupancyGrid's data as int8."""
    return ros_idl.to_json(v, signed_data=(OccupancyGrid,))


def cloud_points(m):
    """x, y, z of every point and [r, g, b] from the packed colour, by the announced fields."""
    data = as_bytes(m.data)
    order = ">" if m.is_bigendian else "<"
    fields = {f.name: f for f in m.fields}
    if not all(k in fields for k in "xyz"):
        return {"error": f"no x, y, z fields in {sorted(fields)}"}
    n = m.width * m.height
    if n * m.point_step > len(data):
        return {"error": f"{n} points of {m.point_step} bytes but {len(data)} data bytes"}
    unpack = {}
    for k in ("x", "y", "z"):
        fmt = POINT_FIELD_FORMATS.get(fields[k].datatype)
        if fmt is None:
            return {"error": f"field {k} datatype {fields[k].datatype}"}
        unpack[k] = (order + fmt, fields[k].offset)
    colour = fields.get("rgb") or fields.get("rgba")
    points, rgb = [], []
    for i in range(n):
        base = i * m.point_step
        points.append([finite(struct.unpack_from(f, data, base + off)[0]) for f, off in (unpack[k] for k in "xyz")])
        if colour is not None:
            # PCL packs 0x00RRGGBB into the 4 bytes of a FLOAT32 (or UINT32) field.
            packed = struct.unpack_from(order + "I", data, base + colour.offset)[0]
            rgb.append([(packed >> 16) & 0xFF, (packed >> 8) & 0xFF, packed & 0xFF])
    return {"points": points, "rgb": rgb if colour is not None else None}


def describe(m):
    out = to_json(m)
    if isinstance(m, PointCloud2):
        out.update(cloud_points(m))
    if isinstance(m, OccupancyGrid):
        counts = {}
        for b in as_bytes(m.data):
            v = b - 256 if b > 127 else b
            counts[str(v)] = counts.get(str(v), 0) + 1
        out["data"]["counts"] = counts
    return out


def flat_lines(prefix, v):
    """(path, value) of every leaf of a JSON-like value."""
    if isinstance(v, dict):
        for k, x in v.items():
            yield from flat_lines(f"{prefix}.{k}" if prefix else k, x)
    elif isinstance(v, list):
        for i, x in enumerate(v):
            yield from flat_lines(f"{prefix}.{i}" if prefix else str(i), x)
    elif isinstance(v, str):
        yield prefix, json.dumps(v)[1:-1]
    else:
        yield prefix, json.dumps(v)


def qos_for(kind):
    if kind == "latched":
        return latched_qos()
    if kind == "reliable":
        return reliable_qos()
    if kind == "sensor":
        return sensor_qos()
    sys.exit(f"unknown QoS {kind!r} (latched, reliable, sensor)")


def parse_sub(spec):
    topic, sep, rest = spec.partition("=")
    if not sep or not topic.startswith("/"):
        sys.exit(f"--sub {spec!r}: want /topic=pkg/msg/Type[:qos]")
    ty, _, rest = rest.partition(":")
    kind, _, count = rest.partition(":")
    if ty not in TYPES:
        sys.exit(f"--sub {spec!r}: unknown type {ty!r} (known: {', '.join(sorted(TYPES))})")
    if count and not count.isdigit():
        sys.exit(f"--sub {spec!r}: count {count!r} is not a number")
    return topic, ty, kind or "reliable", int(count) if count else None


def main():
    ap = argparse.ArgumentParser()
    ros_idl.add_domain_arg(ap)
    ap.add_argument("--timeout-s", type=float, default=30.0)
    ap.add_argument("--count", type=int, default=1, help="messages to wait for on each topic")
    ap.add_argument("--sub", action="append", required=True,
                    help="/topic=pkg/msg/Type[:latched|reliable|sensor[:count]]")
    ap.add_argument("--flat", action="store_true", help="one TOPIC<TAB>N<TAB>PATH<TAB>VALUE line per field")
    ap.add_argument("--save-data", metavar="DIR", help="write each message's data bytes to DIR/<topic>.<N>.bin")
    ap.add_argument("--until-signal", action="store_true",
                    help="keep reading after COUNT messages until SIGTERM/SIGINT (or the timeout)")
    a = ap.parse_args()
    stop = []
    if a.until_signal:
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, lambda *_: stop.append(True))

    dp = DomainParticipant(a.domain)
    readers = []
    for spec in a.sub:
        topic, ty, kind, count = parse_sub(spec)
        cls = TYPES[ty]
        readers.append({
            "topic": topic, "type": ty, "cls": cls, "got": 0, "matched": False,
            "want": a.count if count is None else count,
            "reader": DataReader(dp, Topic(dp, "rt" + topic, cls), qos=qos_for(kind)),
        })
    deadline = time.time() + a.timeout_s

    def more():
        if a.until_signal:
            return not stop
        return any(r["got"] < r["want"] for r in readers)

    while time.time() < deadline and more():
        for r in readers:
            if not r["matched"] and len(r["reader"].get_matched_publications()) > 0:
                r["matched"] = True
                print(f"MATCHED {r['topic']}", flush=True)
            if r["got"] >= r["want"] and not a.until_signal:
                continue
            for m in r["reader"].take(N=10):
                if not isinstance(m, r["cls"]) or (r["got"] >= r["want"] and not a.until_signal):
                    continue
                out = describe(m)
                if a.save_data and isinstance(out.get("data"), dict):
                    path = os.path.join(a.save_data, f"{r['topic'].strip('/').replace('/', '_')}.{r['got']}.bin")
                    with open(path, "wb") as f:
                        f.write(as_bytes(m.data))
                    out["data"]["file"] = path
                if a.flat:
                    for path, value in flat_lines("", out):
                        print(f"{r['topic']}\t{r['got']}\t{path}\t{value}")
                    sys.stdout.flush()
                else:
                    print(json.dumps({"topic": r["topic"], "type": r["type"], "msg": out}), flush=True)
                r["got"] += 1
        time.sleep(0.005)
    missing = [f"{r['topic']} ({r['got']} of {r['want']}, writer {'matched' if r['matched'] else 'not matched'})"
               for r in readers if r["got"] < r["want"]]
    if missing:
        print("topic_subscriber: timed out waiting for " + ", ".join(missing), file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
