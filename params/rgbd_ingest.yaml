# rgbd_ingest parameters (defaults). Topics are the Azure Kinect ROS driver's; change them
# with remapping: --ros-args -r /rgb/image_raw:=/camera/color/image_raw
rgbd_ingest:
  ros__parameters:
    world_frame: map            # poses are world_from_camera in this frame
    max_stamp_diff_ms: 10.0     # colour/depth (and instance id) pairing tolerance
    tf_tolerance_ms: 50.0       # a TF lookup may use the nearest sample this far outside the data
    tf_cache_s: 10.0            # dynamic TF history kept
    queue_size: 10              # unpaired images / pairs waiting for TF kept per queue
    drop_empty_depth: true      # drop frames whose depth has no valid pixel
    undistort: true             # plumb_bob / rational_polynomial camera_info: remap colour, depth, ids to the pinhole K (fusion back-projects pinhole)
    color_transport: raw        # raw | compressed: image_transport name; compressed = /rgb/image_raw/compressed (jpeg/png, ~20x smaller on DDS)
    depth_transport: raw        # raw | compressedDepth: /depth_to_rgb/image_raw/compressedDepth (16UC1/32FC1 PNG; rvl not read), fewer UDP fragments per frame
    compressed_color: false     # older name: true = color_transport compressed (kept for existing parameter files)
    instance_ids: true          # also match /semantic/instance_ids (simulator ground truth) when published
    reliable_images: false      # best effort matches reliable and best-effort publishers
    iceoryx_service: o3dsim/rgbd_frames   # same-machine zero-copy output ("" = off)
    publish_rgbd_frame: false   # also publish o3dsim_msgs/RgbdFrame on ~/frames (DDS, large)
    stats_period_s: 10.0
