#!/usr/bin/env bash
# Frame time, bytes and messages against the number of MPI ranks: the
# engine CT (256^3 uint8) at 256x256, x5 polyfit, under an 8 MiB budget
# (8 bricks), in one process and with mpirun -np 2 and 4 (every rank on the
# default device; on one 2-core machine the ranks share its cores): medians
# of frames 2..4, and the last frame's passes, bytes and messages summed
# over the ranks (the busiest rank's passes). Prints a Markdown table. Needs OpenMPI (scripts/setup.sh) and builds with the
# mpi feature. Usage: bash scripts/ranks-scaling.sh [VOLUME]
set -euo pipefail
cd "$(dirname "$0")/.."
# Timings without the validation layer's checks (VOXCAST_VALIDATION=1 keeps them).
export VOXCAST_VALIDATION=${VOXCAST_VALIDATION:-0}
volume=${1:-../shared/data/engine.nrrd}
cargo build --release --quiet --features mpi --bin voxcast
args=(render --volume "$volume" --size 256x256 --memory-budget 8MiB --frames 4 --json --out target/ranks-scaling.png)
row='import json, sys
d = json.load(sys.stdin)
ranks = d.get("per_rank") or []
sent = sum(r["sent_bytes"] for r in ranks)
messages = sum(r["messages"] for r in ranks)
busy = max((r["passes_ms"] for r in ranks), default=d["median_frame_ms"])
cells = [sys.argv[1], d["bricks"]["count"], round(d["median_frame_ms"]), round(busy), sent, messages, d["image_digest"]]
print("| " + " | ".join(str(c) for c in cells) + " |")'
echo "| ranks | bricks | frame ms | busiest rank's passes ms | bytes sent | messages | image digest |"
echo "|---|---|---|---|---|---|---|"
target/release/voxcast "${args[@]}" 2>/dev/null | python3 -c "$row" 1
for k in 2 4; do
  mpirun --allow-run-as-root --oversubscribe -np "$k" target/release/voxcast "${args[@]}" 2>/dev/null \
    | python3 -c "$row" "$k"
done
