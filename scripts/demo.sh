#!/usr/bin/env bash
# The main job on the embedded demo, from a fresh clone: builds, fetches ONNX Runtime and the
# MiniLM text model on first use, generates the demo room (cached in bags/demo/), builds the
# O3D-SIM map from its bag, starts the query-side nodes (map_server, clip_query, llm_bridge) as
# separate processes, sends them spoken-style commands over DDS and prints each command, the
# chosen instance and the goal heard on /goal_pose (drawn in bags/demo/goals.png), then scores
# the whole pipeline on the scene's query set.
# Anything that opens DDS runs inside ../shared/tools/netns-lo (loopback only).
# The build is the test command's build (dev profile; dependencies and the pixel crates are
# optimised, see Cargo.toml), so running both README commands compiles the workspace once.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
for s in scripts/fetch_onnxruntime.sh scripts/fetch_minilm.sh; do bash "$s" >/dev/null; done
export ORT_DYLIB_PATH=${ORT_DYLIB_PATH:-$root/.cache/onnxruntime/libonnxruntime.so}
export O3DSIM_MINILM_DIR=${O3DSIM_MINILM_DIR:-$root/.cache/minilm}
cargo build --workspace --bins -q
bin=$root/target/debug/o3dsim
demo=$root/bags/demo

echo "== demo scene (generated on first use) =="
[[ -f $demo/scene.mcap ]] || "$bin" synth --seed 7 -o "$demo"
"$bin" bag info "$demo/scene.mcap"

echo "== map =="
"$bin" map build "$demo/scene.mcap" -o "$demo/demo.o3dsim"
"$bin" map render "$demo/demo.o3dsim" -o "$demo/map.png"

echo "== commands over DDS (nodes: params/demo.yaml) =="
netns=${O3DSIM_NETNS_LO:-$root/../shared/tools/netns-lo}
[[ -x $netns ]] || { echo "error: $netns not found: the DDS part of the demo runs in a private loopback namespace" >&2; exit 1; }
"$netns" scripts/demo_commands.sh "$root/target/debug" "$demo/goals.png" \
  "go to the sofa" \
  "go to the second chair from the left" \
  "stop between the bed and the tv" \
  "go to the chair" \
  "go to the unicorn" \
  "go to the bed, then face the tv"

echo "== one query offline, with its path (o3dsim goal) =="
"$bin" goal "$demo/demo.o3dsim" "the shelf" --start 3.70,0.95,1.5708 --png "$demo/goal_shelf.png"

echo "== success rate on the scene's query set =="
"$bin" eval --scenes "$demo"
echo "pictures: $demo/map.png $demo/goals.png $demo/goal_shelf.png"
