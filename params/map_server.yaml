# map_server: serves an .o3dsim map as PointCloud2, MarkerArray, InstanceArray and OccupancyGrid.
# Defaults match map_server::MapServerParams (grid: same keys as goal_planner.yaml).
# The ROS node is o3dsim_map_server (not Nav2's map_server, whose /map_server/load_map would
# clash): its service is /o3dsim_map_server/load_map and the grid is on /o3dsim/map (remap with
# `-r /o3dsim/map:=/map`, or `remappings: {/o3dsim/map: /map}` in a launch file, to feed /map
# when no SLAM or Nav2 map server publishes there).
# Every key is a declared ROS 2 parameter (`ros2 param list /o3dsim_map_server`, nested keys with
# dots: grid.resolution_m). `ros2 param set` may change frame_id, publish_inflated_grid,
# markers.* and grid.* while the node runs (the served map is served again, as the next version,
# built with them); the others are read at start and a set is refused with the reason.
# use_sim_time: true stamps with /clock (e.g. `o3dsim bag play --clock`); 0 until the first one.
o3dsim_map_server:
  ros__parameters:
    service_mapping: auto          # [auto|enhanced|cyclone|basic] request/reply wire mapping of ~/load_map (auto: from RMW_IMPLEMENTATION, rmw_cyclonedds_cpp -> cyclone, else enhanced)
    map_path: ""                   # [path] .o3dsim file to load at start (reloaded on request; a corrupt file keeps the old map)
    maps_dir: ""                   # [path] the only folder ~/load_map may name files in ("" = folder of map_path, else the working dir)
    max_map_bytes: 1073741824      # [bytes] largest map file a load request reads (a wrong name cannot exhaust memory)
    frame_id: map                  # [frame] frame of every published message
    publish_inflated_grid: false   # [bool] publish the robot-radius-inflated grid (false: raw grid for Nav2)
    markers:
      solid_boxes: false           # [bool] CUBE markers (true) or LINE_LIST wireframes (false)
      line_width_m: 0.02           # [m] wireframe line width
      text_height_m: 0.15          # [m] label text height
      text_offset_m: 0.10          # [m] label height above the box top
      box_alpha: 0.9               # [0..1] box opacity
    grid:
      resolution_m: 0.05           # [m] cell size
      estimate_floor: true         # [bool] floor height = floor_percentile of point z (false: floor_z_m)
      floor_percentile: 2.0        # [%] percentile of z taken as the floor height
      floor_z_m: 0.0               # [m] fixed floor height when estimate_floor is false
      floor_tolerance_m: 0.05      # [m] points within this of the floor are floor (free)
      obstacle_min_height_m: 0.10  # [m] lower edge of the obstacle band above the floor
      obstacle_max_height_m: 1.8   # [m] upper edge of the obstacle band
      min_obstacle_points: 1       # [points] obstacle points a cell needs to be occupied
      robot_radius_m: 0.25         # [m] inflation radius (only used when publish_inflated_grid)
      padding_m: 0.5               # [m] unknown margin around the cloud's bounds
      hole_fill_iterations: 1      # [passes] unknown cells surrounded by free cells become free
      hole_fill_min_free_neighbors: 5  # [cells, of 8] free neighbours needed to fill a hole
      max_cells: 50000000          # [cells] refuse larger grids
      max_extent_m: 200.0          # [m] grid side at most this around the cloud's median (outlier points skipped, not stretching it)
      min_free_ray_frames: 1       # [frames] free where the map's rays crossed a cell at robot height (0 = ignore)
      trajectory_free_radius_m: 0.25  # [m] free this close to the map's sensor trajectory (0 = ignore)
      occupy_instance_footprints: true  # [bool] with observed free space: object box footprints are obstacles
