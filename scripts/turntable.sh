#!/usr/bin/env bash
# A turntable against separate renders: 36 frames of the engine CT at
# 256x256 (x5 polyfit, the default scene otherwise), once with
# `render --orbit 36` (one prepared scene) and once as 36 `voxcast render`
# runs at the same azimuths, each writing its PNG; wall-clock time of each,
# per frame, and the ratio. Also what a camera change costs in the orbit
# (its JSON) and what a transfer-function change costs (`render --json`'s
# transfer_change_ms: rebuilt where the transparent entries move, kept where
# not). Usage: bash scripts/turntable.sh [VOLUME]
set -euo pipefail
cd "$(dirname "$0")/.."
# Timings without the validation layer's checks (VOXCAST_VALIDATION=1 keeps them).
export VOXCAST_VALIDATION=${VOXCAST_VALIDATION:-0}
volume=${1:-../shared/data/engine.nrrd}
cargo build --release --quiet --bin voxcast
out=target/turntable
rm -rf "$out"
mkdir -p "$out/separate"
scene=(--volume "$volume" --size 256x256)
now() { python3 -c 'import time; print(time.monotonic())'; }
start=$(now)
target/release/voxcast render "${scene[@]}" --orbit 36 --json --out "$out/orbit/" 2>/dev/null >"$out/orbit.json"
orbit_s=$(python3 -c "print($(now) - $start)")
start=$(now)
for i in $(seq 0 35); do
  target/release/voxcast render "${scene[@]}" --azimuth $((30 + 10 * i)) \
    --out "$out/separate/frame-$(printf %04d "$i").png" 2>/dev/null
done
separate_s=$(python3 -c "print($(now) - $start)")
target/release/voxcast render "${scene[@]}" --json --out "$out/one.png" 2>/dev/null >"$out/one.json"
python3 - "$orbit_s" "$separate_s" "$out/orbit.json" "$out/one.json" <<'PY'
import json, sys
orbit_s, separate_s = float(sys.argv[1]), float(sys.argv[2])
orbit, one = json.load(open(sys.argv[3])), json.load(open(sys.argv[4]))
print("| run | wall s | ms a frame |")
print("|---|---|---|")
print(f"| render --orbit 36 | {orbit_s:.2f} | {orbit_s / 36 * 1e3:.1f} |")
print(f"| 36 x render | {separate_s:.2f} | {separate_s / 36 * 1e3:.1f} |")
print()
print(f"The orbit is {separate_s / orbit_s:.1f}x faster a frame. In it: preparing {orbit['prepare_ms']:.0f} ms, "
      f"{orbit['frames_per_second']:.1f} frames/s after, a camera change {orbit['median_camera_change_ms'] * 1e3:.0f} us "
      f"(median); a transfer-function change {one['transfer_change_ms']['rebuilt']:.1f} ms rebuilt, "
      f"{one['transfer_change_ms']['kept']:.1f} ms kept.")
PY
