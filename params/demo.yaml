# The query-side suite on the embedded demo room, started by `./scripts/demo.sh` as
# `o3dsim launch params/demo.yaml` (under ../shared/tools/netns-lo here). No Nav2 runs in the
# demo, so the bridge publishes its goals on /goal_pose (nav2_mode topic) and the robot is taken
# to stand at the scene's start pose (no TF). Paths are relative to this file.
o3dsim_launch:
  restart:
    initial_backoff_s: 0.5
    max_backoff_s: 5.0
    stable_after_s: 30.0
    max_restarts: 3           # then the node's on_exhausted (default stop) ends the launch, exit status 1
    stop_timeout_s: 5.0
  nodes:
    - name: o3dsim_map_server # map as latched PointCloud2 / MarkerArray / InstanceArray / OccupancyGrid on /o3dsim/map (RViz, Foxglove, Nav2)
      executable: map_server
      params_file: map_server.yaml
      parameters: {map_path: ../bags/demo/demo.o3dsim}
    - name: clip_query        # /o3dsim/query service and topic (ranked instances)
      executable: clip_query
      params_file: clip_query.yaml
      parameters: {map_path: ../bags/demo/demo.o3dsim}
    - name: llm_bridge        # /o3dsim/command -> typed program -> /goal_pose
      executable: llm_bridge
      params_file: llm_bridge.yaml
      parameters:
        map_path: ../bags/demo/demo.o3dsim
        nav2_mode: topic
        use_tf_start: false
        start_pose: [3.70, 0.95, 1.5708]   # the demo scene's start (scene.json "start"), m, m, rad
