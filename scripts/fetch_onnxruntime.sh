#!/usr/bin/env bash
# Fetch the ONNX Runtime shared library that `ort` (load-dynamic) opens at run time.
#
# Downloads the `onnxruntime` wheel from PyPI (no other package is installed) and
# unpacks `onnxruntime/capi/libonnxruntime.so.*` into the data folder, with a stable
# symlink `libonnxruntime.so`. The binaries look there when ORT_DYLIB_PATH is unset.
# Idempotent: does nothing when the library is already in place. Says what it fetches.
#
# Data folder: $O3DSIM_HOME/onnxruntime if O3DSIM_HOME is set (an installation; the binaries
# look there first), else $O3DSIM_CACHE/onnxruntime, else <repo>/.cache/onnxruntime (the source
# checkout's, which its binaries fall back to).
# Version: $ORT_VERSION (default 1.32.0; `ort` 2.0.0-rc.15 with api-31 needs >= 1.31).
#
# GPU (opt-in): `fetch_onnxruntime.sh --gpu` (or ORT_GPU=1) fetches the `onnxruntime-gpu` wheel
# instead, the same way, into <data folder>/onnxruntime-gpu: libonnxruntime.so plus the CUDA and
# TensorRT provider libraries (libonnxruntime_providers_*.so). Point ORT_DYLIB_PATH at its
# libonnxruntime.so and set `execution_provider: cuda` (or tensorrt) in params/perception.yaml.
# The providers need the CUDA 12 runtime and cuDNN 9 (and TensorRT for tensorrt) on the library
# path; without them the session falls back to the CPU with a warning. The wheel is large
# (a few hundred MB).
set -euo pipefail

gpu="${ORT_GPU:-0}"
for arg in "$@"; do
    case "$arg" in
        --gpu) gpu=1 ;;
        *) echo "usage: $0 [--gpu]" >&2; exit 2 ;;
    esac
done

repo_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cache_root="${O3DSIM_HOME:-${O3DSIM_CACHE:-$repo_root/.cache}}"
version="${ORT_VERSION:-1.32.0}"
if [[ "$gpu" == 1 ]]; then
    package=onnxruntime-gpu
    dest="$cache_root/onnxruntime-gpu"
else
    package=onnxruntime
    dest="$cache_root/onnxruntime"
fi
stamp="$dest/.version"

if [[ -e "$dest/libonnxruntime.so" && -f "$stamp" && "$(cat "$stamp")" == "$version" ]]; then
    echo "$package $version already at $dest/libonnxruntime.so"
    exit 0
fi

mkdir -p "$dest"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT

echo "fetching ONNX Runtime: PyPI package $package==$version (wheel, no dependencies) into $dest"
python3 -m pip download --progress-bar off --disable-pip-version-check --no-deps --only-binary=:all: \
    "$package==$version" -d "$tmp"
wheel="$(ls "$tmp"/onnxruntime*.whl | head -n1)"
python3 - "$wheel" "$dest" <<'PY'
import sys, zipfile, os, shutil
wheel, dest = sys.argv[1], sys.argv[2]
with zipfile.ZipFile(wheel) as zf:
    # libonnxruntime.so.* and, in the GPU wheel, libonnxruntime_providers_{shared,cuda,tensorrt}.so.
    names = [n for n in zf.namelist()
             if n.startswith("onnxruntime/capi/libonnxruntime.so")
             or (n.startswith("onnxruntime/capi/libonnxruntime_providers_") and n.endswith(".so"))]
    if not names:
        sys.exit(f"no onnxruntime/capi/libonnxruntime.so.* in {wheel}")
    for n in names:
        target = os.path.join(dest, os.path.basename(n))
        with zf.open(n) as src, open(target, "wb") as out:
            shutil.copyfileobj(src, out)
        print("unpacked", target)
PY
lib="$(ls "$dest"/libonnxruntime.so.* | sort | tail -n1)"
ln -sfn "$(basename "$lib")" "$dest/libonnxruntime.so"
echo "$version" > "$stamp"
echo "$package $version ready: $dest/libonnxruntime.so -> $(basename "$lib")"
if [[ "$gpu" == 1 ]]; then
    echo "use it with: ORT_DYLIB_PATH=$dest/libonnxruntime.so and execution_provider: cuda in params/perception.yaml"
fi
