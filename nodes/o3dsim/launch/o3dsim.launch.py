"""ROS 2 launch file for users with ROS installed: `ros2 launch nodes/o3dsim/launch/o3dsim.launch.py`.

Starts the same node suite as `o3dsim launch params/robot.yaml`, from the cargo-built binaries
(`target/release/` when built there, else `target/debug/` as `./scripts/demo.sh` builds; set
O3DSIM_BIN_DIR to change it), each with its params YAML.

Arguments (`ros2 launch ... name:=value`):
  namespace     namespace of every node (default: none)
  use_sim_time  take time from /clock, e.g. while `o3dsim bag play --clock` replays (default: false)
  params_dir    folder of the per-node params/<node>.yaml files (default: the repo's params/)
  params_file   one more params file applied to every node after its own (default: none), e.g. a
                robot's overrides with `/**:` or per-node sections
  map_path      the map the query side serves and follows (default: bags/demo/demo.o3dsim)
  live_mapping  also start map_builder, which hands its growing map to map_server (default: false)
  nav2_mode     topic | action | both, for goal_planner and llm_bridge (default: their params)
"""
import os
import pathlib

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

ROOT = pathlib.Path(__file__).resolve().parents[3]
_RELEASE = ROOT / "target" / "release"
BIN = pathlib.Path(os.environ.get("O3DSIM_BIN_DIR", _RELEASE if (_RELEASE / "llm_bridge").is_file() else ROOT / "target" / "debug"))
PARAMS = ROOT / "params"

ARGUMENTS = [
    ("namespace", "", "namespace of every node"),
    ("use_sim_time", "false", "take time from /clock"),
    ("params_dir", str(PARAMS), "folder of the per-node params YAML files"),
    ("params_file", "", "one more params file applied to every node after its own"),
    ("map_path", str(ROOT / "bags" / "demo" / "demo.o3dsim"), "the map to serve"),
    ("live_mapping", "false", "also start map_builder (online mapping into map_server)"),
    ("nav2_mode", "", "topic | action | both for the goal-sending nodes (empty: their params)"),
]

# (executable, ROS node name, takes map_path, sends Nav2 goals, started only with live_mapping)
NODES = [
    ("rgbd_ingest", "rgbd_ingest", False, False, False),
    ("map_builder", "map_builder", False, False, True),
    # Node o3dsim_map_server, not Nav2's map_server (its /map_server/load_map would clash); the
    # grid is on /o3dsim/map: add remappings=[("/o3dsim/map", "/map")] to feed /map when no SLAM /
    # Nav2 map server publishes there.
    ("map_server", "o3dsim_map_server", True, False, False),
    ("clip_query", "clip_query", True, False, False),
    ("goal_planner", "goal_planner", True, True, False),
    ("llm_bridge", "llm_bridge", True, True, False),
]


def _truthy(text):
    """A launch argument as a boolean, as launch's IfCondition reads it."""
    value = text.strip().lower()
    if value not in ("true", "false", "1", "0"):
        raise ValueError(f"expected true or false, not {text!r}")
    return value in ("true", "1")


def nodes(context):
    """The nodes for the launch arguments' values: each with its params file from params_dir,
    then params_file (when given), then the arguments' own parameters."""
    arg = {name: LaunchConfiguration(name).perform(context) for name, _, _ in ARGUMENTS}
    use_sim_time = _truthy(arg["use_sim_time"])
    out = []
    for executable, name, takes_map, sends_goals, live_only in NODES:
        if live_only and not _truthy(arg["live_mapping"]):
            continue
        overrides = {"use_sim_time": use_sim_time}
        if takes_map:
            overrides["map_path"] = arg["map_path"]
        if sends_goals and arg["nav2_mode"]:
            overrides["nav2_mode"] = arg["nav2_mode"]
        files = [str(pathlib.Path(arg["params_dir"]) / f"{executable}.yaml")]
        if arg["params_file"]:
            files.append(arg["params_file"])
        out.append(Node(
            executable=str(BIN / executable),
            name=name,
            namespace=arg["namespace"],
            output="screen",
            respawn=True,
            respawn_delay=1.0,
            parameters=files + [overrides],
        ))
    return out


def generate_launch_description():
    declared = [DeclareLaunchArgument(n, default_value=d, description=why) for n, d, why in ARGUMENTS]
    return LaunchDescription(declared + [OpaqueFunction(function=nodes)])
