# o3dsim: multi-stage image. Stage 1 builds the workspace; stage 2 is a slim runtime with the
# binaries, ONNX Runtime (from the PyPI wheel) and the MiniLM text model, for a robot laptop.
# Build from the repository root:  docker build -f docker/Dockerfile -t o3dsim .
# Data folder: O3DSIM_HOME=/opt/o3dsim holds onnxruntime/, minilm/ and models/ (mount detector
# models at /opt/o3dsim/models to run map_builder on the robot); the binaries look there first.
FROM rust:1.95-bookworm AS build
RUN apt-get update && apt-get install -y --no-install-recommends python3-pip unzip && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY . .
# The release profile strips debug info (Cargo.toml): the seven binaries stay small.
ENV O3DSIM_HOME=/opt/o3dsim
RUN cargo build --release --workspace --bins --exclude o3dsim_fuzz \
 && bash scripts/fetch_onnxruntime.sh \
 && bash scripts/fetch_minilm.sh

FROM debian:bookworm-slim AS runtime
RUN apt-get update && apt-get install -y --no-install-recommends ca-certificates libgomp1 && rm -rf /var/lib/apt/lists/*
COPY --from=build /src/target/release/o3dsim /src/target/release/rgbd_ingest \
     /src/target/release/map_builder /src/target/release/map_server /src/target/release/clip_query \
     /src/target/release/goal_planner /src/target/release/llm_bridge /usr/local/bin/
COPY --from=build /opt/o3dsim /opt/o3dsim
COPY params /opt/o3dsim/params
# No RUST_LOG: o3dsim logs at info, its dependencies quiet (set RUST_LOG=info to hear them too).
ENV O3DSIM_HOME=/opt/o3dsim
WORKDIR /opt/o3dsim
ENTRYPOINT ["o3dsim"]
CMD ["launch", "params/robot.yaml"]
