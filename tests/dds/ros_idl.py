"""What the independent DDS peers in tests/dds/ share: the loopback-only guard, the ROS 2 IDL
types more than one peer uses, and their QoS helpers, on Cyclone DDS (PyPI `cyclonedds`).

The types are written by hand from the ROS 2 (Jazzy) .msg definitions (builtin_interfaces,
std_msgs, geometry_msgs, tf2_msgs, rosgraph_msgs, sensor_msgs, unique_identifier_msgs) and from
this repository's msgs/ros/o3dsim_msgs/msg/CommandStatus.msg, in the rmw naming
`pkg::msg::dds_::Name_`; nothing is taken from o3dsim's Rust types. Types only one peer
uses, and layouts that differ between peers (Jazzy vs Humble results, the request header of the
cyclone service mapping), stay in that peer.

CYCLONEDDS_URI must be set before `cyclonedds` is imported, so this module imports only the
standard library until a peer calls `loopback_only("name.py")` first:

    import ros_idl
    ros_idl.loopback_only("goal_listener.py")
    from ros_idl import DomainParticipant, PoseStamped, ...  # noqa: E402

which exits unless run inside `shared/tools/netns-lo`, points Cyclone DDS at loopback, then
imports cyclonedds and defines the names below (the cyclonedds classes peers use, re-exported).
"""
import dataclasses
import hashlib
import math
import os
import sys
import time

LOOPBACK_URI = (
    "<CycloneDDS><Domain><General><Interfaces><NetworkInterface name=\"lo\" multicast=\"true\"/>"
    "</Interfaces></General></Domain></CycloneDDS>"
)

_defined = {}


def loopback_only(script):
    """Exit unless inside `shared/tools/netns-lo`; set CYCLONEDDS_URI to loopback (unless set),
    then import cyclonedds and define this module's DDS names."""
    if os.environ.get("O3DSIM_IN_NETNS") != "1":
        sys.exit(f"{script} opens DDS: run it inside shared/tools/netns-lo")
    os.environ.setdefault("CYCLONEDDS_URI", LOOPBACK_URI)
    if not _defined:
        _defined.update(_dds_names())
        globals().update(_defined)


def __getattr__(name):
    if not name.startswith("__") and not _defined:
        raise AttributeError(f"ros_idl.{name}: call ros_idl.loopback_only(script) first")
    raise AttributeError(f"module 'ros_idl' has no attribute {name!r}")


def add_domain_arg(ap):
    """`--domain N`, defaulting to $ROS_DOMAIN_ID (0)."""
    ap.add_argument("--domain", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "0")))


def wait_matched(writer, reader, deadline):
    """Wait until `writer` has a matched subscription and `reader` a matched publication (a
    service client's request writer and reply reader): True, or False at `deadline`."""
    while time.time() < deadline:
        if writer.get_matched_subscriptions() and reader.get_matched_publications():
            return True
        time.sleep(0.02)
    return False


def call_until_reply(writer, reader, deadline, retry_s, request, accept):
    """A service call: write `request(n)` (n = 1, 2, ...), again every `retry_s` while unanswered,
    until `reader` takes a sample `accept(sample, n)` passes. (sample, n), or (None, n) at `deadline`."""
    n = 0
    sent_at = 0.0
    while time.time() < deadline:
        if time.time() - sent_at >= retry_s:
            n += 1
            writer.write(request(n))
            sent_at = time.time()
        for r in reader.take(N=10):
            if accept(r, n):
                return r, n
        time.sleep(0.005)
    return None, n


def as_bytes(v):
    """A uint8/int8 sequence as bytes, whichever way the binding delivered it."""
    if isinstance(v, (bytes, bytearray, memoryview)):
        return bytes(v)
    return bytes((x + 256) % 256 for x in v)


def bytes_summary(b, signed=False):
    """{"len", "sha256"} of a byte field, with its `values` when short (as int8 with `signed`)."""
    out = {"len": len(b), "sha256": hashlib.sha256(b).hexdigest()}
    if len(b) <= 64:
        out["values"] = [x - 256 if signed and x > 127 else x for x in b]
    return out


def finite(v):
    """JSON has no NaN/inf: they are written as strings."""
    if isinstance(v, float) and not math.isfinite(v):
        return repr(v)
    return v


def to_json(v, signed_data=()):
    """A decoded message as JSON-ready values, every field; a `data` byte field summarised by
    `bytes_summary` (int8 values for the struct types in `signed_data`)."""
    if dataclasses.is_dataclass(v):
        out = {}
        for f in dataclasses.fields(v):
            x = getattr(v, f.name)
            if f.name == "data" and not isinstance(x, str):
                out[f.name] = bytes_summary(as_bytes(x), signed=isinstance(v, signed_data))
            else:
                out[f.name] = to_json(x, signed_data)
        return out
    if isinstance(v, (bytes, bytearray)):
        return bytes_summary(bytes(v))
    if isinstance(v, (list, tuple)):
        return [to_json(x, signed_data) for x in v]
    return finite(v)


def _dds_names():
    from dataclasses import dataclass

    from cyclonedds.core import Policy, Qos
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.idl import IdlStruct
    from cyclonedds.idl.types import (array, float32, float64, int8, int16, int32, int64, sequence, uint8,
                                      uint16, uint32, uint64)
    from cyclonedds.pub import DataWriter
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic
    from cyclonedds.util import duration

    # --- builtin_interfaces, unique_identifier_msgs, std_msgs, rosgraph_msgs ------------------
    @dataclass
    class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
        sec: int32
        nanosec: uint32

    @dataclass
    class Duration(IdlStruct, typename="builtin_interfaces::msg::dds_::Duration_"):
        sec: int32
        nanosec: uint32

    @dataclass
    class UUID(IdlStruct, typename="unique_identifier_msgs::msg::dds_::UUID_"):
        uuid: array[uint8, 16]

    @dataclass
    class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
        stamp: Time
        frame_id: str

    @dataclass
    class Clock(IdlStruct, typename="rosgraph_msgs::msg::dds_::Clock_"):
        clock: Time

    @dataclass
    class String(IdlStruct, typename="std_msgs::msg::dds_::String_"):
        data: str

    # --- geometry_msgs, tf2_msgs --------------------------------------------------------------
    @dataclass
    class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
        x: float64
        y: float64
        z: float64

    @dataclass
    class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
        x: float64
        y: float64
        z: float64

    @dataclass
    class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
        x: float64
        y: float64
        z: float64
        w: float64

    @dataclass
    class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
        position: Point
        orientation: Quaternion

    @dataclass
    class PoseStamped(IdlStruct, typename="geometry_msgs::msg::dds_::PoseStamped_"):
        header: Header
        pose: Pose

    @dataclass
    class Transform(IdlStruct, typename="geometry_msgs::msg::dds_::Transform_"):
        translation: Vector3
        rotation: Quaternion

    @dataclass
    class TransformStamped(IdlStruct, typename="geometry_msgs::msg::dds_::TransformStamped_"):
        header: Header
        child_frame_id: str
        transform: Transform

    @dataclass
    class TFMessage(IdlStruct, typename="tf2_msgs::msg::dds_::TFMessage_"):
        transforms: sequence[TransformStamped]

    # --- sensor_msgs --------------------------------------------------------------------------
    @dataclass
    class Image(IdlStruct, typename="sensor_msgs::msg::dds_::Image_"):
        header: Header
        height: uint32
        width: uint32
        encoding: str
        is_bigendian: uint8
        step: uint32
        data: sequence[uint8]

    @dataclass
    class RegionOfInterest(IdlStruct, typename="sensor_msgs::msg::dds_::RegionOfInterest_"):
        x_offset: uint32
        y_offset: uint32
        height: uint32
        width: uint32
        do_rectify: bool

    @dataclass
    class CameraInfo(IdlStruct, typename="sensor_msgs::msg::dds_::CameraInfo_"):
        header: Header
        height: uint32
        width: uint32
        distortion_model: str
        d: sequence[float64]
        k: array[float64, 9]
        r: array[float64, 9]
        p: array[float64, 12]
        binning_x: uint32
        binning_y: uint32
        roi: RegionOfInterest

    # --- o3dsim_msgs, from msgs/ros/o3dsim_msgs/msg/CommandStatus.msg ----------------------------
    @dataclass
    class CommandStatus(IdlStruct, typename="o3dsim_msgs::msg::dds_::CommandStatus_"):
        header: Header
        command_id: uint64
        command: str
        state: uint8
        program: str
        step: uint32
        num_steps: uint32
        instance_id: int64
        instance_label: str
        goal: PoseStamped
        message: str

    def time_from_ns(ns):
        """builtin_interfaces/Time of nanoseconds since the epoch."""
        return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    # --- QoS ----------------------------------------------------------------------------------
    # XCDR1, what rmw_cyclonedds / rmw_fastrtps write.
    XCDR1 = Policy.DataRepresentation(use_cdrv0_representation=True)

    def _with(policies, xcdr1):
        return Qos(*policies, XCDR1) if xcdr1 else Qos(*policies)

    def reliable_qos(depth=10, xcdr1=False):
        """Reliable, volatile, keep last `depth` (10); XCDR1 with `xcdr1`."""
        return _with((Policy.Reliability.Reliable(max_blocking_time=duration(seconds=1)),
                      Policy.Durability.Volatile, Policy.History.KeepLast(depth)), xcdr1)

    def latched_qos(xcdr1=False):
        """Reliable, transient local, keep last 1 (rclcpp's latched publishers); XCDR1 with `xcdr1`."""
        return _with((Policy.Reliability.Reliable(max_blocking_time=duration(seconds=1)),
                      Policy.Durability.TransientLocal, Policy.History.KeepLast(1)), xcdr1)

    def sensor_qos():
        """Best effort, volatile, keep last 5 (rclcpp's sensor data)."""
        return Qos(Policy.Reliability.BestEffort, Policy.Durability.Volatile, Policy.History.KeepLast(5))

    names = {k: v for k, v in locals().items() if not k.startswith("_")}
    del names["dataclass"]
    return names
