#!/usr/bin/env bash
# A volume larger than the memory budget, rendered in bricks from its file:
# a 1024^3 uint16 Marschner-Lobb volume (2 GiB, made once into target/big/,
# not committed) with --memory-budget 256MiB, against the unbricked render
# of the same file, at 256x256 pixels (both on the default device; where
# the whole volume does not fit the device, e.g. lavapipe's 2 GiB heap, the
# second run is in the fewest bricks the device allows, as "bricks" says).
# Prints each run's JSON summary: frame time, bricks, peak device and host
# memory. Usage: bash scripts/big-volume.sh [SIDE] [BUDGET]
set -euo pipefail
cd "$(dirname "$0")/.."
# Timings without the validation layer's checks (VOXCAST_VALIDATION=1 keeps them).
export VOXCAST_VALIDATION=${VOXCAST_VALIDATION:-0}
side=${1:-1024}
budget=${2:-256MiB}
dir=target/big
volume=$dir/ml-$side-uint16.raw
mkdir -p "$dir"
cargo build --release --quiet --example make_volume --bin voxcast
if [ ! -f "$volume" ]; then
  echo "writing $volume" >&2
  target/release/examples/make_volume "$volume" "$side"
fi
render() {
  target/release/voxcast render --volume "$volume" --dims "${side}x${side}x${side}" --type uint16 \
    --size 256x256 --frames 2 --json --out "$dir/$1.png" "${@:2}"
}
summary='import json, sys
d = json.load(sys.stdin)
b = d.get("bricks") or {}
print(json.dumps({
    "run": sys.argv[1],
    "device": d["device"],
    "median_frame_ms": round(d["median_frame_ms"], 1),
    "samples": d["samples"],
    "bricks": b.get("count"),
    "memory_budget": b.get("memory_budget"),
    "peak_device_bytes": b.get("peak_device_bytes") or d.get("device_bytes"),
    "peak_host_bytes": d["peak_host_bytes"],
    # The passes of the last frame: reading, uploading (with skipping), rendering.
    **{k: round(sum(p[k] or 0 for p in b.get("passes", [])), 1)
       for k in ("read_ms", "upload_ms", "gpu_ms")},
}))'
render bricked --memory-budget "$budget" | python3 -c "$summary" bricked
render whole | python3 -c "$summary" whole
cmp "$dir/bricked.png" "$dir/whole.png" && echo "the same PNG" >&2
