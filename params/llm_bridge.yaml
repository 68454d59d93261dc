# llm_bridge: spoken-style commands -> typed programs -> Nav2 goals (issue 8).
llm_bridge:
  ros__parameters:
    map_path: ""                    # [path] .o3dsim map whose instances commands refer to (loaded at start)
    goal_source: grid               # grid = goal_planner's occupancy grid, region labels + A* (goal_planner.yaml defaults); geometric = obstacle-blind
    nav2_mode: action               # action = NavigateToPose and wait for its result; topic = /goal_pose only; both
    nav2_distro: jazzy              # jazzy | humble: NavigateToPose result layout
    nav2_action: navigate_to_pose   # action name (relative names resolve in the node's namespace)
    nav2_server_timeout_s: 5.0      # [s] no goal response in this long = no Nav2 server, the step fails
    service_mapping: auto           # auto (from RMW_IMPLEMENTATION: rmw_cyclonedds_cpp -> cyclone, fastrtps/unset -> enhanced) | enhanced | cyclone | basic: request/reply wire mapping
    map_frame: map                  # [frame] frame of the goals (REP 105)
    robot_frame: base_link          # [frame] robot pose = TF map -> robot_frame, for egocentric words and the planner's start
    start_pose: [0.0, 0.0, 0.0]     # [m, m, rad] robot pose when TF has none (or use_tf_start is false)
    use_tf_start: true              # [bool] take the robot pose from TF (no TF = command fails, nothing sent)
    query_space: auto               # auto = labels, then clip_query's MiniLM text query vs the map's text embeddings; labels = labels only
    minilm_model_dir: ""            # [path] MiniLM folder (empty = $O3DSIM_HOME/minilm)
    backend: rules                  # rules | llm | rules_then_llm; rules is offline and deterministic
    max_input_chars: 1000           # longer commands are rejected before any backend sees them
    limits:
      max_steps: 8                  # most steps in one command ("..., then ...")
      max_description_chars: 64     # longest noun phrase accepted as a description
      max_relations: 3              # most spatial relations on one reference
      max_depth: 3                  # deepest anchor nesting ("the chair by the table under the window" = 2)
    llm:
      base_url: "http://127.0.0.1:8080/v1"   # OpenAI-compatible endpoint; https built in (feature `tls`)
      model: "gpt-4o-mini"          # model name sent in the request
      api_key_env: "OPENAI_API_KEY" # env var holding the key; "" sends none. With a key, http:// is
                                    # refused unless the host is loopback (127.0.0.0/8, ::1, localhost)
      timeout_s: 10.0               # whole-request timeout per attempt, seconds
      max_retries: 2                # extra attempts on timeout, HTTP 5xx/429, garbage replies
      retry_backoff_ms: 200         # pause before retry n is n x this
      temperature: 0.0              # 0 = most repeatable programs
      json_mode: true               # send response_format json_object (supported by OpenAI, vLLM, llama.cpp)
      max_reply_bytes: 1048576      # larger replies are cut and rejected
      max_input_chars: 1000         # same cap as above, for the LLM path
    resolver:
      policy: ask                   # ask = name candidates on ties (robot); best_guess = always answer (ReferIt3D)
      tie_margin_m: 0.15            # runner-up within this cost of the best -> ambiguous (ask policy)
      support_gap_m: 0.25           # "on": target bottom within this of the anchor top
      vertical_slack_m: 0.1         # "above"/"below": how far boxes may reach into each other vertically
      between_off_segment_weight: 2.0   # "between": cost per metre beyond the segment's ends
      side_convention: observer_facing_front  # left/right of objects with a front, as seen facing it (Sr3D: 98% vs 94%)
      side_sector_half_angle_rad: 1.0471975511965979  # pi/3: left/right/front/behind hold within 60 deg of the side direction
      distance: box                 # closest/farthest by box gap (Sr3D 99-100%) or center
      loose_vertical: true          # "the box under the table" holds though the table's box reaches the floor
    matcher:
      threshold: 0.5                # label score needed to match (1 same, 0.9 label ends phrase, 0.7 phrase ends label, 0.6 same head noun)
      variant_penalty: 0.08         # the literal label beats its plural/synonym variants when both exist
    planner:
      standoff_m: 0.5               # go_to: gap between the object's box and the goal
      near_m: 1.0                   # go_near: looser gap
      side_offset_m: 0.5            # go_left_of / go_right_of / go_in_front_of: gap beside the box
    exec:
      step_timeout_s: 120.0         # longest one step may drive before it fails as timed out
      update_viewer: true           # egocentric words ("leftmost") are measured from where the previous step ended
