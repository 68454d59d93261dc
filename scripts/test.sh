#!/usr/bin/env bash
# The test command: sets up what the tests need (Python peers, ONNX Runtime, the MiniLM text
# model; each cached after the first run) and runs every test inside a private network namespace
# with only loopback (../shared/tools/netns-lo), so DDS traffic never leaves the machine.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)

python3 -m pip install -q --disable-pip-version-check -r tests/requirements.txt
for s in scripts/fetch_onnxruntime.sh scripts/fetch_minilm.sh; do
  [[ -f $s ]] && bash "$s"
done
export ORT_DYLIB_PATH=${ORT_DYLIB_PATH:-$root/.cache/onnxruntime/libonnxruntime.so}
export O3DSIM_MINILM_DIR=${O3DSIM_MINILM_DIR:-$root/.cache/minilm}

netns=${O3DSIM_NETNS_LO:-$root/../shared/tools/netns-lo}
if [[ ! -x $netns ]]; then
  echo "error: $netns not found: DDS tests must run in a private loopback namespace" >&2
  exit 1
fi
cargo build --workspace --bins
exec "$netns" cargo test --workspace --no-fail-fast "$@"
