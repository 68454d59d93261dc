# 3D instance fusion (O3D-SIM / ConceptGraphs-style), node `map_builder`.
# Units are in the names. Every key is optional; these are the defaults.
map_builder:
  ros__parameters:
    voxel_size_m: 0.025          # voxel size of instance clouds, m (paper: 0.025)
    min_depth_m: 0.1             # ignore depth closer than this, m
    max_depth_m: 6.0             # ignore depth farther than this, m
    min_mask_area_px: 100        # ignore detections with a smaller mask, pixels
    mask_sample_spacing_frac: 0.5  # sample mask pixels no denser than half a voxel at the median depth (0 = every pixel, as the paper)
    min_score: 0.0               # ignore detections scoring lower (the detector already thresholds)
    background_classes: [wall, floor, ceiling]  # structure labels dropped before fusion (case-insensitive)
    dbscan_eps_m: 0.075          # DBSCAN radius, m (paper: 0.075)
    dbscan_min_points: 10        # DBSCAN core-point neighbours incl. self (paper: 10)
    detection_min_points: 16     # drop a detection with fewer points after DBSCAN
    delta_nn_m: 0.025            # nnratio neighbour radius, m (paper: the voxel size)
    match_threshold: 1.2         # join best instance when semantic + volumetric similarity > this (0..2)
    refine_every_frames: 25      # merge + filter instances every N frames (0 = only at the end)
    merge_overlap_min: 0.7       # refinement merge: nnratio either way at least this (0..1)
    merge_semantic_min: 0.9      # refinement merge: (1 + cos) / 2 at least this (0.9 = cosine 0.8)
    obj_min_points: 50           # drop instances with fewer points
    obj_min_detections: 2        # drop instances fused from fewer detections
    filter_grace_frames: 25      # periodic filter spares instances seen in the last N frames (final filter spares none)
    scene_voxel_size_m: 0.05     # voxel size of the scene cloud for the occupancy grid, m
    scene_pixel_stride: 4        # scene cloud samples every n-th pixel in u and v
    nn_backend: voxel_hash       # nnratio neighbours: voxel_hash or kd_tree (kiddo); brute_force only to benchmark the paper's way
