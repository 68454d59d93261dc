# goal_planner: occupancy grid from the map's scene cloud + reachable goal next to the target.
# Frames: map (REP 105, z up). Defaults match goal_planner::{GridParams, PlannerParams}.
goal_planner:
  ros__parameters:
    map_path: ""                   # [path] .o3dsim map: its scene cloud gives the grid, its instances the targets
    nav2_mode: topic               # [topic|action|both] /goal_pose, the navigate_to_pose action, or both
    nav2_distro: jazzy             # [jazzy|humble] NavigateToPose result layout
    nav2_action: navigate_to_pose  # [name] action name (relative names resolve in the node's namespace)
    minilm_model_dir: ""           # [path] MiniLM folder for phrase ranking (empty = $O3DSIM_HOME/minilm)
    service_mapping: auto          # [auto|enhanced|cyclone|basic] request/reply wire mapping of the action's services (auto: from RMW_IMPLEMENTATION, cyclonedds -> cyclone, else enhanced)
    map_frame: map                 # [frame] frame of the grid and of the goals sent to Nav2
    robot_frame: base_link         # [frame] robot pose is looked up as TF map -> robot_frame
    use_tf_start: true             # [bool] take the start from TF; false = always use start_pose
    start_pose: [0.0, 0.0, 0.0]    # [m, m, rad] x, y, yaw used when TF is unavailable or disabled
    grid:
      resolution_m: 0.05           # [m] cell size
      estimate_floor: true         # [bool] floor height = floor_percentile of point z (false: floor_z_m)
      floor_percentile: 2.0        # [%] percentile of z taken as the floor height
      floor_z_m: 0.0               # [m] fixed floor height when estimate_floor is false
      floor_tolerance_m: 0.05      # [m] points within this of the floor are floor (free)
      obstacle_min_height_m: 0.10  # [m] lower edge of the obstacle band above the floor
      obstacle_max_height_m: 1.8   # [m] upper edge of the obstacle band (ceiling above is ignored)
      min_obstacle_points: 1       # [points] obstacle points a cell needs to be occupied
      robot_radius_m: 0.25         # [m] inflation radius (cells this close to an obstacle are blocked)
      padding_m: 0.5               # [m] unknown margin around the cloud's bounds
      hole_fill_iterations: 1      # [passes] unknown cells surrounded by free cells become free
      hole_fill_min_free_neighbors: 5  # [cells, of 8] free neighbours needed to fill a hole
      max_cells: 50000000          # [cells] refuse larger grids (far outlier points)
      max_extent_m: 200.0          # [m] grid side at most this around the cloud's median (outlier points skipped, not stretching it)
      min_free_ray_frames: 1       # [frames] free where the map's rays crossed a cell at robot height (0 = ignore)
      trajectory_free_radius_m: 0.25  # [m] free this close to the map's sensor trajectory (0 = ignore)
      occupy_instance_footprints: true  # [bool] with observed free space: object box footprints are obstacles
    planner:
      standoff_m: 0.0              # [m] go_to: minimum goal distance from the object's footprint
      near_standoff_m: 0.5         # [m] go_near: minimum goal distance from the object's footprint
      side_offset_m: 0.5           # [m] left_of/right_of/in_front_of/behind: gap beyond the object's extent
      max_goal_distance_m: 1.0     # [m] goal farther than this from the target region = unreachable
      start_search_radius_m: 1.0   # [m] blocked start: search this far for the nearest free cell
      allow_unknown_start: true    # [bool] a start in unknown space is allowed (Nav2); false: moved like a blocked one
    # Phrase grounding: the same values as llm_bridge.yaml (a test compares them), so the
    # goal_planner node, `o3dsim goal` and the llm_bridge pick the same instance for the same words.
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
