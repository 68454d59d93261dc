# o3dsim: multi-stage image. Stage 1 builds the workspace; stage 2 is a slim runtime with the
# binaries, ONNX Runtime (from the PyPI wheel) and the MiniLM text model, for a robot laptop.
# Build from the repository root:  docker build -f docker/Dockerfile -t o3dsim .
FROM rust:1.95-bookworm AS build
RUN apt-get update && apt-get install -y --no-install-recommends python3-pip unzip && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY . .
RUN cargo build --release --workspace --bins \
 && bash scripts/fetch_onnxruntime.sh \
 && bash scripts/fetch_minilm.sh

FROM debian:bookworm-slim AS runtime
RUN apt-get update && apt-get install -y --no-install-recommends ca-certificates libgomp1 && rm -rf /var/lib/apt/lists/*
COPY --from=build /src/target/release/o3dsim /src/target/release/rgbd_ingest \
     /src/target/release/map_builder /src/target/release/map_server /src/target/release/clip_query \
     /src/target/release/goal_planner /src/target/release/llm_bridge /usr/local/bin/
COPY --from=build /src/.cache/onnxruntime /opt/o3dsim/onnxruntime
COPY --from=build /src/.cache/minilm /opt/o3dsim/minilm
COPY params /opt/o3dsim/params
ENV ORT_DYLIB_PATH=/opt/o3dsim/onnxruntime/libonnxruntime.so \
    O3DSIM_MINILM_DIR=/opt/o3dsim/minilm \
    RUST_LOG=info
WORKDIR /opt/o3dsim
ENTRYPOINT ["o3dsim"]
CMD ["launch", "params/robot.yaml"]
