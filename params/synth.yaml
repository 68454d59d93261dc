# o3dsim synth: generation settings of the synthetic scenes (synth::SynthConfig).
# `o3dsim synth --seed N -o DIR --params params/synth.yaml`; the values below are the defaults,
# which the demo scene (bags/demo, seed 7) uses.
synth:
  ros__parameters:
    width: 320                  # colour (and registered depth) image, pixels
    height: 240
    focal_over_width: 0.477     # fx = fy = 0.477 * width: the Azure Kinect colour camera's 90° HFOV
    num_frames: 72
    frame_period_ns: 200000000  # 5 Hz
    start_stamp_ns: 1767225600000000000
    camera_height_m: 1.2
    camera_pitch_down_rad: 0.17453292519943295  # 10°
    min_range_m: 0.5            # Azure Kinect NFOV 2x2 binned operating range
    max_range_m: 5.46
    noise_base_m: 0.0015        # depth sigma = 1.5 mm + 2.5 mm/m² * z²
    noise_per_m2: 0.0025
    edge_hole_probability: 0.7  # invalidated mixed pixels on depth discontinuities
    dropout_probability: 0.001
    parallel: true              # rayon; output is identical either way
