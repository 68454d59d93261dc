#!/usr/bin/env bash
# The main job on the embedded demo, from a fresh clone: builds, fetches ONNX Runtime and the
# MiniLM text model on first use, generates the demo room (cached in bags/demo/), builds the
# O3D-SIM map from its bag, answers a few commands with reachable goals (printed, and drawn as
# top-down PNGs in bags/demo/), and scores the whole pipeline on the scene's query set.
# Anything that opens DDS runs inside ../shared/tools/netns-lo (loopback only).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
for s in scripts/fetch_onnxruntime.sh scripts/fetch_minilm.sh; do bash "$s" >/dev/null; done
export ORT_DYLIB_PATH=${ORT_DYLIB_PATH:-$root/.cache/onnxruntime/libonnxruntime.so}
export O3DSIM_MINILM_DIR=${O3DSIM_MINILM_DIR:-$root/.cache/minilm}
cargo build --release --bins -q
bin=$root/target/release/o3dsim
demo=$root/bags/demo

echo "== demo scene (generated on first use) =="
[[ -f $demo/scene.mcap ]] || "$bin" synth --seed 7 -o "$demo"
"$bin" bag info "$demo/scene.mcap"

echo "== map =="
"$bin" map build "$demo/scene.mcap" -o "$demo/demo.o3dsim"
"$bin" map render "$demo/demo.o3dsim" -o "$demo/map.png"

echo "== commands =="
i=0
for phrase in "the sofa" "the bed" "the tv" "a unicorn"; do
  i=$((i + 1))
  echo "-- go to $phrase"
  "$bin" goal "$demo/demo.o3dsim" "$phrase" --png "$demo/goal_$i.png" || echo "   (no goal: see the reason above)"
done

echo "== success rate on the scene's query set =="
"$bin" eval --scenes "$demo"
echo "pictures: $demo/map.png $demo/goal_*.png"
