#!/usr/bin/env bash
# Renders the README's pictures (docs/img/) from the demo's own output: the map that
# ./scripts/demo.sh builds (bags/demo/demo.o3dsim) and the demo's offline query ("the farthest shelf"
# from the demo's start). Run ./scripts/demo.sh first; this only draws.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${O3DSIM_BIN:-target/debug/o3dsim}
map=bags/demo/demo.o3dsim
if [[ ! -f $map || ! -x $bin ]]; then
  echo "error: $map or $bin missing: run ./scripts/demo.sh first" >&2
  exit 1
fi
mkdir -p docs/img
"$bin" map render "$map" -o docs/img/demo_map.png --px-per-m 60
"$bin" goal "$map" "the farthest shelf" --start 3.70,0.95,1.5708 --png docs/img/demo_goal.png --png-scale 2 >/dev/null
echo "wrote docs/img/demo_map.png and docs/img/demo_goal.png"
