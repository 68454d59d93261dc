"""Runs nodes/o3dsim/launch/o3dsim.launch.py without ROS 2: `launch` and `launch_ros` are
replaced by recorders of what the file asks for, and the node list is computed for the default
launch arguments and for a robot's (namespace, use_sim_time, params_file, live_mapping,
nav2_mode). Prints the nodes as JSON; exits non-zero when the file does not do what its
docstring says."""
import importlib.util
import json
import pathlib
import sys
import types

ROOT = pathlib.Path(__file__).resolve().parents[2]


class Recorder:
    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class LaunchConfiguration:
    def __init__(self, name):
        self.name = name

    def perform(self, context):
        return context[self.name]


launch = types.ModuleType("launch")
launch.LaunchDescription = Recorder
actions = types.ModuleType("launch.actions")
actions.DeclareLaunchArgument = Recorder
actions.OpaqueFunction = Recorder
substitutions = types.ModuleType("launch.substitutions")
substitutions.LaunchConfiguration = LaunchConfiguration
launch_ros = types.ModuleType("launch_ros")
ros_actions = types.ModuleType("launch_ros.actions")
ros_actions.Node = Recorder
sys.modules.update({"launch": launch, "launch.actions": actions, "launch.substitutions": substitutions,
                    "launch_ros": launch_ros, "launch_ros.actions": ros_actions})

spec = importlib.util.spec_from_file_location("o3dsim_launch", ROOT / "nodes/o3dsim/launch/o3dsim.launch.py")
module = importlib.util.module_from_spec(spec)
spec.loader.exec_module(module)
description = module.generate_launch_description()
entities = description.args[0]
declared = {e.args[0]: e.kwargs["default_value"] for e in entities if "default_value" in e.kwargs}
functions = [e.kwargs["function"] for e in entities if "function" in e.kwargs]
assert len(functions) == 1, "one OpaqueFunction builds the nodes"
for name in ["namespace", "use_sim_time", "params_dir", "params_file", "map_path", "live_mapping", "nav2_mode"]:
    assert name in declared, f"launch argument {name} not declared"


def run(**overrides):
    context = dict(declared, **overrides)
    return [dict(n.kwargs) for n in functions[0](context)]


default = run()
robot = run(namespace="robot1", use_sim_time="true", params_file="/robot/overrides.yaml", live_mapping="true",
            nav2_mode="both")
names = lambda nodes: [n["name"] for n in nodes]
assert names(default) == ["rgbd_ingest", "o3dsim_map_server", "clip_query", "goal_planner", "llm_bridge"], names(default)
assert names(robot) == ["rgbd_ingest", "map_builder", "o3dsim_map_server", "clip_query", "goal_planner",
                        "llm_bridge"], names(robot)
for n in default:
    exe = pathlib.Path(n["executable"]).name
    files, overrides = n["parameters"][:-1], n["parameters"][-1]
    assert files == [str(ROOT / "params" / f"{exe}.yaml")], files
    assert (ROOT / "params" / f"{exe}.yaml").is_file(), f"params/{exe}.yaml missing"
    assert overrides["use_sim_time"] is False and n["namespace"] == ""
    assert "nav2_mode" not in overrides
for n in robot:
    exe = pathlib.Path(n["executable"]).name
    files, overrides = n["parameters"][:-1], n["parameters"][-1]
    assert files[-1] == "/robot/overrides.yaml" and len(files) == 2, files
    assert overrides["use_sim_time"] is True and n["namespace"] == "robot1", n
    assert ("nav2_mode" in overrides) == (exe in ("goal_planner", "llm_bridge")), (exe, overrides)
    assert ("map_path" in overrides) == (exe in ("map_server", "clip_query", "goal_planner", "llm_bridge")), exe
try:
    run(use_sim_time="yes please")
    raise AssertionError("a use_sim_time that is not a boolean must be refused")
except ValueError:
    pass
print(json.dumps({"default": names(default), "robot": names(robot)}))
