"""ROS 2 launch file for users with ROS installed: `ros2 launch nodes/o3dsim/launch/o3dsim.launch.py`.

Starts the same node suite as `o3dsim launch params/robot.yaml`, from the cargo-built binaries
(`target/release/` when built there, else `target/debug/` as `./scripts/demo.sh` builds; set
O3DSIM_BIN_DIR to change it), each with its params YAML.
"""
import os
import pathlib

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

ROOT = pathlib.Path(__file__).resolve().parents[3]
_RELEASE = ROOT / "target" / "release"
BIN = pathlib.Path(os.environ.get("O3DSIM_BIN_DIR", _RELEASE if (_RELEASE / "llm_bridge").is_file() else ROOT / "target" / "debug"))
PARAMS = ROOT / "params"


def node(executable, name=None, **overrides):
    """The executable with its params/<executable>.yaml, as ROS node `name` (default: the same)."""
    return Node(
        executable=str(BIN / executable),
        name=name or executable,
        output="screen",
        respawn=True,
        respawn_delay=1.0,
        parameters=[str(PARAMS / f"{executable}.yaml"), overrides],
    )


def generate_launch_description():
    map_path = LaunchConfiguration("map_path")
    return LaunchDescription([
        DeclareLaunchArgument("map_path", default_value=str(ROOT / "bags" / "demo" / "demo.o3dsim")),
        node("rgbd_ingest"),
        # Node o3dsim_map_server, not Nav2's map_server (its /map_server/load_map would clash);
        # the grid is on /o3dsim/map: add remappings=[("/o3dsim/map", "/map")] to the Node to
        # feed /map when no SLAM / Nav2 map server publishes there.
        node("map_server", name="o3dsim_map_server", map_path=map_path),
        node("clip_query", map_path=map_path),
        node("goal_planner", map_path=map_path),
        node("llm_bridge", map_path=map_path),
    ])
