#!/usr/bin/env bash
# Part of ./scripts/demo.sh, run inside ../shared/tools/netns-lo: starts the query-side nodes
# (params/demo.yaml: o3dsim_map_server, clip_query, llm_bridge) as separate processes, sends the demo's
# commands over DDS with `o3dsim command`, prints each outcome and the goals heard on
# /goal_pose, draws them on the map, then stops the nodes.
# usage: scripts/demo_commands.sh BIN_DIR OUT_PNG COMMAND...
set -euo pipefail
bin_dir=$1 png=$2
shift 2
cd "$(dirname "$0")/.."
[[ ${O3DSIM_IN_NETNS:-} == 1 ]] || { echo "run me under ../shared/tools/netns-lo (DDS must stay on loopback)" >&2; exit 2; }
log=$(mktemp -t o3dsim_demo_nodes.XXXXXX.log)
"$bin_dir/o3dsim" launch params/demo.yaml >"$log" 2>&1 &
launcher=$!
stop() {
  kill -INT "$launcher" 2>/dev/null || true
  wait "$launcher" 2>/dev/null || true
}
trap stop EXIT
status=0
"$bin_dir/o3dsim" command --map bags/demo/demo.o3dsim --png "$png" --wait-bridge-s 60 "$@" || status=$?
stop
trap - EXIT
# The commands' outcomes are printed above; from the nodes' own logs, their start-up lines and
# any ERROR (a clean stop has none).
errors=$(grep -c " ERROR " "$log" || true)
echo "-- node logs: $(wc -l <"$log") lines, $errors ERROR; the nodes' start-up lines: --"
grep -E "\[ *(llm_bridge|o3dsim_map_server|clip_query)\].*( ready | map loaded )" "$log" \
  | sed -e 's/\x1b\[[0-9;]*m//g' | head -20 || true
grep " ERROR " "$log" | sed -e 's/\x1b\[[0-9;]*m//g' | head -20 || true
[[ $status -eq 0 ]] || { echo "node log: $log" >&2; exit "$status"; }
rm -f "$log"
