# 3D instance fusion (O3D-SIM / ConceptGraphs-style), node `map_builder`.
# Units are in the names. Every key is optional; these are the defaults.
# `o3dsim map build --params` reads the fusion keys; the online node reads all of them.
map_builder:
  ros__parameters:
    # The online node (`map_builder --ros-args --params-file params/map_builder.yaml`):
    map_path: map.o3dsim         # map file written on SIGINT/SIGTERM, every save_every_frames, and on empty save requests
    maps_dir: ""                 # the only folder ~/save and ~/save_map may name files in ("" = folder of map_path); no '..', no symlinks
    perception_params_file: params/perception.yaml  # perception roles and models (relative: to the working directory)
    fusion_params_file: ""       # another file's fusion keys instead of this node's own ("" = the keys below)
    iceoryx_service: o3dsim/rgbd_frames  # iceoryx2 service of posed frames (rgbd_ingest's iceoryx_service)
    ground_truth: false          # detections from /semantic/instance_ids + /semantic/labels (simulators) instead of the networks
    save_every_frames: 100       # also save every N fused frames (0 = never)
    publish_every_frames: 10     # hand the map to map_server on /o3dsim/map_update every N fused frames (0 = on save requests only)
    service_mapping: auto        # ~/save_map request/reply wire mapping: auto (from RMW_IMPLEMENTATION: rmw_cyclonedds_cpp -> cyclone, fastrtps/unset -> enhanced), enhanced, cyclone or basic
    label_wait_frames: 300       # ground truth: frames held until /semantic/labels arrives (oldest dropped beyond this)
    # The fusion:
    voxel_size_m: 0.025          # voxel size of instance clouds, m (paper: 0.025)
    min_depth_m: 0.1             # ignore depth closer than this, m
    max_depth_m: 6.0             # ignore depth farther than this, m
    min_mask_area_px: 100        # ignore detections with a smaller mask, pixels at 640x480 (scaled by pixel count: 25 at 320x240, 300 at 1280x720), so one object at one range is kept or dropped at any resolution
    mask_sample_spacing_frac: 0.5  # sample mask pixels no denser than half a voxel at the median depth (0 = every pixel, as the paper)
    min_score: 0.0               # ignore detections scoring lower (the detector already thresholds)
    part_box_containment_min: 0.6  # drop a detector box lying this much inside a larger same-label box of its frame (a part; ground truth exempt; 0 = off)
    background_classes: [wall, floor, ceiling]  # structure labels dropped before fusion (case-insensitive)
    dbscan_eps_m: 0.075          # DBSCAN radius, m (paper: 0.075)
    dbscan_min_points: 10        # DBSCAN core-point neighbours incl. self (paper: 10)
    detection_min_points: 16     # drop a detection with fewer points after DBSCAN
    delta_nn_m: 0.025            # nnratio neighbour radius, m (paper: the voxel size)
    match_threshold: 1.2         # join best instance when semantic + volumetric similarity > this (0..2)
    assoc_other_box_share_min: 0.5  # don't join an instance whose visible points project this share into another box of the frame and less into this one (0 = off; 0..1)
    assoc_trim_vetoed_points: true  # with that guard: drop a detection's points near an instance it vetoed (another box's object leaking in; box-mode clutter seeds: merged 0.070 -> 0.049)
    box_carve_margin_frac: 0.05  # after a frame: drop an instance's points seen outside its own detection's box (grown by this share of its size + 1 px) and inside another box: a neighbour's surface a box mask took in from another view (0 = off; 0..1)
    box_carve_shared_points: true  # with box carving: also drop a seen point inside its own box that another box's instance holds within delta_nn_m (the seam two box masks both took goes to neither)
    refine_every_frames: 25      # merge + filter instances every N frames (0 = only at the end)
    merge_overlap_min: 0.7       # refinement merge: nnratio either way at least this (0..1)
    merge_semantic_min: 0.9      # refinement merge: (1 + cos) / 2 at least this (0.9 = cosine 0.8)
    merge_apart_codetected_frames: 0  # refinement: never merge two instances detected (as separate detections) in this many common frames (0 = off), frames
    merge_fragments_min_box_frames: 2  # refinement: merge same-label instances when one lay inside the box that fused into the other (itself undetected) in this many frames and in at least half the frames both were in view (the one same-label box it lay in): parts of one object that box masks saw apart, e.g. an office chair's base and seat (0 = off), frames
    merge_fragments_max_codetected_share: 0.25  # ... and they were detected in one frame in at most this share of the frames both were in view (one object gets one box a frame, touching objects two; a stray other-label detection may join one) (0..1)
    merge_fragments_max_gap_m: 0.15  # ... and their boxes meet, each grown by this, and it lies no more than this behind the detection's points (an office chair's base and seat are 7-11 cm apart; a same-label object or background seen through the box lies farther), m
    obj_min_points: 50           # drop instances with fewer points
    obj_min_detections: 2        # drop instances fused from fewer detections
    obj_min_detection_rate: 0.1  # final filter: drop instances detected in fewer than this share of the frames that had them in view (0 = off)
    visibility_depth_tolerance_m: 0.05  # an instance point is in view where it projects onto measured depth within this, m
    filter_grace_frames: 25      # periodic filter spares instances seen in the last N frames (final filter spares none)
    scene_voxel_size_m: 0.05     # voxel size of the scene cloud for the occupancy grid, m
    scene_pixel_stride: 4        # scene cloud samples every n-th pixel in u and v
    floor_clearance_m: 0.025     # drop object points less than this above the estimated floor, m (box masks hold the floor around an object's feet; 0 = keep)
    floor_min_share: 0.05        # floor = lowest 3 cm slab of scene samples (z up) with at least this share, below the camera
    free_space_resolution_m: 0.05  # cell size of the free space the depth rays carve for navigation, m (0 = off)
    free_space_min_height_m: 0.05  # rays count as free space from this height above the floor, m
    free_space_max_height_m: 0.5   # ... up to this: a pass at h only shows nothing taller than h stands there, m
    free_space_max_extent_m: 200.0 # largest side of the free-space grid, m (a frame beyond it is skipped)
    keyframe_min_translation_m: 0.0  # fuse a frame only when the camera moved this far since the last fused one, m (0 = every frame)
    keyframe_min_rotation_deg: 0.0   # ... or turned this much, degrees (0 = off)
    nn_backend: voxel_hash       # nnratio neighbours: voxel_hash or kd_tree (kiddo); brute_force only to benchmark the paper's way
