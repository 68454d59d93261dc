#!/usr/bin/env python3
"""Writes the CDR fixtures and message definitions that the Rust types are checked against.

An independent implementation (`rosbags`, PyPI) serialises sample messages; the bytes and the
values go to msgs/tests/fixtures/, and the full ros2msg definition text of every type goes to
msgs/definitions/ (what the MCAP schemas carry). Run by hand: `python3 msgs/scripts/make_fixtures.py`.
"""
import json
import pathlib

import numpy as np
from rosbags.typesys import Stores, get_typestore, get_types_from_msg

HERE = pathlib.Path(__file__).resolve().parent.parent
ts = get_typestore(Stores.ROS2_JAZZY)

# Our own interfaces, from the ROS package's .msg files.
own = {}
for path in sorted((HERE / "ros/o3dsim_msgs/msg").glob("*.msg")):
    own.update(get_types_from_msg(path.read_text(), f"o3dsim_msgs/msg/{path.stem}"))
ts.register(own)
# nav2_msgs/action/NavigateToPose (Jazzy), as the three messages rosbag2 and rosidl see.
goal, result, feedback = (HERE / "ros/nav2_msgs/NavigateToPose_jazzy.action").read_text().split("---\n")
ts.register(get_types_from_msg(goal, "nav2_msgs/action/NavigateToPose_Goal"))
ts.register(get_types_from_msg(result, "nav2_msgs/action/NavigateToPose_Result"))
ts.register(get_types_from_msg(feedback, "nav2_msgs/action/NavigateToPose_Feedback"))
# vision_msgs 4.x (Jazzy) is not in rosbags' store: its fields, from msgs/ros/vision_msgs/msg.
vision = {}
for path in sorted((HERE / "ros/vision_msgs/msg").glob("*.msg")):
    vision.update(get_types_from_msg(path.read_text(), f"vision_msgs/msg/{path.stem}"))
ts.register(vision)

TYPES = [
    "builtin_interfaces/msg/Time", "builtin_interfaces/msg/Duration", "std_msgs/msg/Header",
    "std_msgs/msg/String", "std_msgs/msg/ColorRGBA", "geometry_msgs/msg/Point",
    "geometry_msgs/msg/Vector3", "geometry_msgs/msg/Quaternion", "geometry_msgs/msg/Pose",
    "geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/Transform",
    "geometry_msgs/msg/TransformStamped", "geometry_msgs/msg/Twist",
    "geometry_msgs/msg/PoseWithCovariance",
    "sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage", "sensor_msgs/msg/CameraInfo",
    "sensor_msgs/msg/PointCloud2", "sensor_msgs/msg/PointField", "tf2_msgs/msg/TFMessage",
    "nav_msgs/msg/OccupancyGrid", "nav_msgs/msg/MapMetaData", "nav_msgs/msg/Odometry",
    "visualization_msgs/msg/Marker", "visualization_msgs/msg/MarkerArray",
    "nav2_msgs/action/NavigateToPose_Goal", "nav2_msgs/action/NavigateToPose_Result",
    "nav2_msgs/action/NavigateToPose_Feedback",
] + sorted(own) + sorted(vision)

for name in TYPES:
    text, _ = ts.generate_msgdef(name, ros_version=2)
    (HERE / "definitions" / (name.replace("/", "__") + ".msg")).write_text(text)

T = ts.types


def stamp(sec, nsec):
    return T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)


def header(frame, sec=1700000000, nsec=123456789):
    return T["std_msgs/msg/Header"](stamp=stamp(sec, nsec), frame_id=frame)


def point(x, y, z):
    return T["geometry_msgs/msg/Point"](x=x, y=y, z=z)


def vec3(x, y, z):
    return T["geometry_msgs/msg/Vector3"](x=x, y=y, z=z)


def quat(x, y, z, w):
    return T["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w)


def pose(p, q):
    return T["geometry_msgs/msg/Pose"](position=p, orientation=q)


def color(r, g, b, a):
    return T["std_msgs/msg/ColorRGBA"](r=r, g=g, b=b, a=a)


def dur(sec, nsec):
    return T["builtin_interfaces/msg/Duration"](sec=sec, nanosec=nsec)


P0 = pose(point(1.5, -2.25, 0.125), quat(0.0, 0.0, 0.5, 0.75))
PS = T["geometry_msgs/msg/PoseStamped"](header=header("map"), pose=P0)
TRANSFORM = T["geometry_msgs/msg/TransformStamped"](
    header=header("map"), child_frame_id="rgb_camera_link",
    transform=T["geometry_msgs/msg/Transform"](translation=vec3(0.5, 1.0, 1.25), rotation=quat(-0.5, 0.5, -0.5, 0.5)))
POINT_FIELDS = [T["sensor_msgs/msg/PointField"](name=n, offset=4 * i, datatype=7, count=1) for i, n in enumerate("xyz")]
INSTANCE = T["o3dsim_msgs/msg/Instance"](
    id=7, label="chair", label_confidence=0.75, centroid=point(1.0, 2.0, 0.5),
    aabb_min=point(0.5, 1.5, 0.0), aabb_max=point(1.5, 2.5, 1.0), obb_pose=P0,
    obb_size=vec3(1.0, 1.0, 1.0), num_points=1234, num_detections=17)

def detection(det_id, label, score, centre, size):
    hyp = T["vision_msgs/msg/ObjectHypothesisWithPose"](
        hypothesis=T["vision_msgs/msg/ObjectHypothesis"](class_id=label, score=score),
        pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=centre, covariance=np.zeros(36, dtype=np.float64)))
    return T["vision_msgs/msg/Detection3D"](
        header=header("map"), results=[hyp],
        bbox=T["vision_msgs/msg/BoundingBox3D"](center=centre, size=size), id=det_id)


SAMPLES = {
    "std_msgs/msg/String": T["std_msgs/msg/String"](data="go to the sofa, then to the fridge"),
    "geometry_msgs/msg/PoseStamped": PS,
    "geometry_msgs/msg/TransformStamped": TRANSFORM,
    "tf2_msgs/msg/TFMessage": T["tf2_msgs/msg/TFMessage"](transforms=[TRANSFORM, TRANSFORM]),
    "sensor_msgs/msg/Image": T["sensor_msgs/msg/Image"](
        header=header("rgb_camera_link"), height=2, width=3, encoding="16UC1", is_bigendian=0,
        step=6, data=np.array([0, 1, 2, 3, 250, 255, 7, 8, 9, 10, 11, 12], dtype=np.uint8)),
    "sensor_msgs/msg/CompressedImage": T["sensor_msgs/msg/CompressedImage"](
        header=header("rgb_camera_link"), format="jpeg", data=np.array([255, 216, 255, 217], dtype=np.uint8)),
    "sensor_msgs/msg/CameraInfo": T["sensor_msgs/msg/CameraInfo"](
        header=header("rgb_camera_link"), height=720, width=1280, distortion_model="rational_polynomial",
        d=np.array([0.5, -0.25, 0.0, 0.001, 0.125, 0.5, -0.25, 0.0625]),
        k=np.array([600.5, 0, 640.25, 0, 600.75, 360.5, 0, 0, 1], dtype=np.float64),
        r=np.array([1, 0, 0, 0, 1, 0, 0, 0, 1], dtype=np.float64),
        p=np.array([600.5, 0, 640.25, 0, 0, 600.75, 360.5, 0, 0, 0, 1, 0], dtype=np.float64),
        binning_x=0, binning_y=0,
        roi=T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)),
    "sensor_msgs/msg/PointCloud2": T["sensor_msgs/msg/PointCloud2"](
        header=header("map"), height=1, width=1, fields=POINT_FIELDS, is_bigendian=False, point_step=12,
        row_step=12, data=np.array([0, 0, 128, 63, 0, 0, 0, 64, 0, 0, 64, 64], dtype=np.uint8), is_dense=True),
    "nav_msgs/msg/OccupancyGrid": T["nav_msgs/msg/OccupancyGrid"](
        header=header("map"), info=T["nav_msgs/msg/MapMetaData"](
            map_load_time=stamp(5, 6), resolution=0.05, width=3, height=2, origin=P0),
        data=np.array([-1, 0, 100, 0, 0, -1], dtype=np.int8)),
    "nav_msgs/msg/Odometry": T["nav_msgs/msg/Odometry"](
        header=header("odom"), child_frame_id="base_link",
        pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=P0, covariance=np.arange(36, dtype=np.float64) * 0.5),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](
            twist=T["geometry_msgs/msg/Twist"](linear=vec3(0.25, 0, 0), angular=vec3(0, 0, -0.5)),
            covariance=np.arange(36, dtype=np.float64))),
    "visualization_msgs/msg/MarkerArray": T["visualization_msgs/msg/MarkerArray"](markers=[
        T["visualization_msgs/msg/Marker"](
            header=header("map"), ns="instances", id=3, type=1, action=0, pose=P0, scale=vec3(1, 2, 3),
            color=color(1.0, 0.5, 0.25, 1.0), lifetime=dur(0, 0), frame_locked=False,
            points=[point(1, 2, 3)], colors=[color(0, 0, 0, 1)], texture_resource="",
            texture=T["sensor_msgs/msg/CompressedImage"](header=header(""), format="", data=np.array([], dtype=np.uint8)),
            uv_coordinates=[T["visualization_msgs/msg/UVCoordinate"](u=0.5, v=0.25)], text="chair #3",
            mesh_resource="", mesh_file=T["visualization_msgs/msg/MeshFile"](filename="", data=np.array([], dtype=np.uint8)),
            mesh_use_embedded_materials=False)]),
    "nav2_msgs/action/NavigateToPose_Goal": T["nav2_msgs/action/NavigateToPose_Goal"](pose=PS, behavior_tree=""),
    "nav2_msgs/action/NavigateToPose_Result": T["nav2_msgs/action/NavigateToPose_Result"](error_code=9003, error_msg="timeout"),
    "nav2_msgs/action/NavigateToPose_Feedback": T["nav2_msgs/action/NavigateToPose_Feedback"](
        current_pose=PS, navigation_time=dur(3, 500), estimated_time_remaining=dur(10, 0),
        number_of_recoveries=-2, distance_remaining=1.5),
    "o3dsim_msgs/msg/InstanceArray": T["o3dsim_msgs/msg/InstanceArray"](header=header("map"), instances=[INSTANCE, INSTANCE]),
    "o3dsim_msgs/msg/QueryResult": T["o3dsim_msgs/msg/QueryResult"](
        header=header("map"), query="the second chair", embedding_space="text",
        ids=np.array([7, 2], dtype=np.uint32), scores=np.array([0.75, 0.5], dtype=np.float32),
        labels=["chair", "sofa"], matched=True, message="ok"),
    "o3dsim_msgs/msg/CommandStatus": T["o3dsim_msgs/msg/CommandStatus"](
        header=header("map"), command_id=42, command="go to the sofa", state=3, program='[{"go_to":"sofa"}]',
        step=1, num_steps=1, instance_id=-1, instance_label="", goal=PS, message="done"),
    "o3dsim_msgs/msg/LabelTable": T["o3dsim_msgs/msg/LabelTable"](
        header=header("map"), ids=np.array([1, 2], dtype=np.uint32), labels=["chair", "table"]),
    "vision_msgs/msg/Detection3DArray": T["vision_msgs/msg/Detection3DArray"](header=header("map"), detections=[
        detection("7", "chair", 0.75, P0, vec3(0.5, 0.625, 1.0)),
        detection("12", "coffee table", 1.0, pose(point(-3.0, 0.5, 0.25), quat(0, 0, 0, 1)), vec3(1.25, 0.75, 0.5))]),
}


def to_plain(v):
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (list, tuple)):
        return [to_plain(x) for x in v]
    if hasattr(v, "__dataclass_fields__"):
        return {k: to_plain(getattr(v, k)) for k in v.__dataclass_fields__ if k != "__msgtype__"}
    if isinstance(v, (np.generic,)):
        return v.item()
    return v


index = []
for name, msg in SAMPLES.items():
    stem = name.replace("/", "__")
    (HERE / "tests/fixtures" / f"{stem}.cdr").write_bytes(bytes(ts.serialize_cdr(msg, name)))
    (HERE / "tests/fixtures" / f"{stem}.json").write_text(json.dumps(to_plain(msg), indent=1) + "\n")
    index.append(name)
print(f"wrote {len(TYPES)} definitions and {len(index)} fixtures")
