#!/usr/bin/env bash
# Frame time against brick count: the engine CT (256^3 uint8) at 256x256,
# x5 polyfit, unbricked and with memory budgets from one brick to about a
# hundred (the frame itself takes 2.6 MB at this size), on the default device. Per run: the median frame
# (frames 2..5) and, summed over the passes of the last frame, the bricks'
# read, upload (with their skipping structures) and GPU times. Prints a
# Markdown table and writes its rows to target/scaling/bricks.jsonl
# (scripts/scaling-plots.sh plots them).
# Usage: bash scripts/bricks-scaling.sh [VOLUME]
set -euo pipefail
cd "$(dirname "$0")/.."
# Timings without the validation layer's checks (VOXCAST_VALIDATION=1 keeps them).
export VOXCAST_VALIDATION=${VOXCAST_VALIDATION:-0}
volume=${1:-../shared/data/engine.nrrd}
cargo build --release --quiet --bin voxcast
out=target/scaling
mkdir -p "$out"
: >"$out/bricks.jsonl"
run() {
  target/release/voxcast render --volume "$volume" --size 256x256 --frames 5 --json \
    --out target/bricks-scaling.png "$@" 2>/dev/null
}
row='import json, sys
d = json.load(sys.stdin)
b = d.get("bricks")
if b is None:
    cells = ["unbricked", 1, d["median_frame_ms"], "-", "-", d["median_gpu_ms"] or 0, d["device_bytes"]]
else:
    p = b["passes"]
    s = lambda k: sum(x[k] or 0 for x in p)
    cells = [sys.argv[1], b["count"], d["median_frame_ms"], s("read_ms"), s("upload_ms"), s("gpu_ms"), b["peak_device_bytes"]]
names = ["budget", "bricks", "frame_ms", "read_ms", "upload_ms", "gpu_ms", "peak_device_bytes"]
with open(sys.argv[2], "a") as f:
    f.write(json.dumps(dict(zip(names, cells))) + "\n")
print("| " + " | ".join(f"{c:.1f}" if isinstance(c, float) else str(c) for c in cells) + " |")'
echo "| memory budget | bricks | frame ms | read ms | upload ms | GPU ms | peak device bytes |"
echo "|---|---|---|---|---|---|---|"
run | python3 -c "$row" unbricked "$out/bricks.jsonl"
for budget in 64MiB 8MiB 4MiB 3MiB; do
  run --memory-budget "$budget" | python3 -c "$row" "$budget" "$out/bricks.jsonl"
done
