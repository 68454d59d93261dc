# The node suite for a robot laptop, started by `o3dsim launch params/robot.yaml`.
# Each node runs as its own process with its own params file; a crashed node is restarted with
# exponential backoff; Ctrl-C stops all. Paths are relative to this file: the map built on the
# GPU server goes to maps/map.o3dsim (docker/compose.yaml mounts maps/). The demo: params/demo.yaml.
# The nodes inherit the launcher's environment: they find ONNX Runtime, MiniLM and models in
# $O3DSIM_HOME (onnxruntime/, minilm/, models/; /opt/o3dsim in the Docker image; see README).
# The nodes die with the launcher (even on SIGKILL), and a second launch of this file is refused
# while one runs. Per node: name, executable, params_file, parameters, remappings, args, enabled,
# respawn, and on_exhausted: `stop` (default: a node that used up max_restarts stops the launch,
# exit status 1) or `continue` (give up on that node, keep the others).
o3dsim_launch:
  restart:
    initial_backoff_s: 0.5    # first restart delay
    max_backoff_s: 10.0       # largest restart delay
    stable_after_s: 30.0      # a run this long resets the backoff
    max_restarts: 0           # restarts in a row before a node is given up on (see on_exhausted); 0 = never
    stop_timeout_s: 5.0       # SIGTERM grace period before SIGKILL on shutdown
  nodes:
    - name: rgbd_ingest
      executable: rgbd_ingest
      params_file: rgbd_ingest.yaml
    - name: map_builder       # map building usually runs on a GPU server: enable it here to map on the robot
      executable: map_builder
      params_file: map_builder.yaml
      enabled: false
    - name: o3dsim_map_server # not Nav2's map_server: service /o3dsim_map_server/load_map, grid on /o3dsim/map
      executable: map_server
      params_file: map_server.yaml
      parameters: {map_path: ../maps/map.o3dsim}
      # remappings: {/o3dsim/map: /map}   # feed /map only when no SLAM / Nav2 map server publishes it
    - name: clip_query
      executable: clip_query
      params_file: clip_query.yaml
      parameters: {map_path: ../maps/map.o3dsim}
    - name: goal_planner      # phrase or instance id on /o3dsim/goal_request -> Nav2 goal (the bridge plans in-process; this serves other clients)
      executable: goal_planner
      params_file: goal_planner.yaml
      parameters: {map_path: ../maps/map.o3dsim}
    - name: llm_bridge
      executable: llm_bridge
      params_file: llm_bridge.yaml
      parameters: {map_path: ../maps/map.o3dsim}
