# Robot-laptop deployment: the node suite on the host network (DDS discovery with the robot's
# Nav2 and camera driver), shared memory for iceoryx2 frames, parameters and maps mounted.
services:
  o3dsim:
    image: o3dsim:latest
    build:
      context: ..
      dockerfile: docker/Dockerfile
    network_mode: host
    ipc: host            # iceoryx2 zero-copy frames between ingest and map builder
    shm_size: "2gb"
    environment:
      ROS_DOMAIN_ID: "${ROS_DOMAIN_ID:-0}"
      RUST_LOG: "${RUST_LOG:-}"  # empty: o3dsim at info, dependencies quiet
      O3DSIM_HOME: /opt/o3dsim   # onnxruntime/, minilm/ (in the image) and models/ (mount below to map here)
    volumes:
      - ../params:/opt/o3dsim/params:ro
      - ../maps:/opt/o3dsim/maps   # put the map built on the GPU server here as maps/map.o3dsim
      # - ../models:/opt/o3dsim/models:ro   # detector/embedder models, for map_builder on the robot
    command: ["launch", "params/robot.yaml"]
    restart: unless-stopped
