#!/usr/bin/env bash
# One frame's latency, bytes and messages against the number of MPI ranks:
# the engine CT (256^3 uint8) at 512x512, x16 polyfit, in one process and
# with mpirun -np 2 and 4, every rank on the default device. On lavapipe each
# rank renders on one thread (LP_NUM_THREADS=1 unless set), so that K ranks
# take K of this machine's cores, as K processes would take K GPUs, up to
# its 2: at 4 ranks two share a core. Four ways:
#   chain, 1 band       64 MiB budget (each rank keeps its bricks), --bands 1
#   chain, 4K bands     64 MiB, the default bands (4 a rank)
#   binary swap         64 MiB, no early termination (--termination 2)
#   chain, streamed     12 MiB (no rank keeps its bricks: the default, 1 band)
# Per run: the median of frames 2..6 (frames start together, so each is one
# frame's latency), the busiest rank's passes, the most bytes and messages
# one rank sent in the last frame, and the largest difference of the float
# image from one process's (and, for the binary swap's scene, the one-process
# f32 image's own difference from the f64 CPU reference). Prints a Markdown table and writes every run's
# figures to target/scaling/ranks.jsonl (scripts/scaling-plots.sh plots
# them). Needs OpenMPI (scripts/setup.sh); builds with the mpi feature.
# Usage: bash scripts/ranks-scaling.sh [VOLUME]
set -euo pipefail
cd "$(dirname "$0")/.."
# Timings without the validation layer's checks (VOXCAST_VALIDATION=1 keeps them).
export VOXCAST_VALIDATION=${VOXCAST_VALIDATION:-0}
export LP_NUM_THREADS=${LP_NUM_THREADS:-1}
volume=${1:-../shared/data/engine.nrrd}
cargo build --release --quiet --features mpi --bin voxcast
out=target/scaling
mkdir -p "$out"
: >"$out/ranks.jsonl"
common=(render --volume "$volume" --size 512x512 --oversample 16 --frames 6 --json --out "$out/ranks.png")
row='import json, sys
sys.path.insert(0, "scripts")
from importlib import import_module
difference = import_module("npy-difference").difference
way, ranks, image, one = sys.argv[1:5]
d = json.load(sys.stdin)
per = d.get("per_rank") or [{"passes_ms": d["median_frame_ms"], "sent_bytes": 0, "messages": 0}]
diff = difference(image, one)
r = {"way": way, "ranks": int(ranks), "bands": d.get("bands", 1), "compositing": d.get("compositing", "-"),
     "frame_ms": d["median_frame_ms"], "busiest_passes_ms": max(p["passes_ms"] for p in per),
     "sent_bytes": max(p["sent_bytes"] for p in per), "messages": max(p["messages"] for p in per),
     "max_difference": diff, "digest": d["image_digest"]}
with open(sys.argv[5], "a") as f:
    f.write(json.dumps(r) + "\n")
cells = [way, ranks, r["bands"], round(r["frame_ms"]), round(r["busiest_passes_ms"]), r["sent_bytes"], r["messages"], f"{diff:.2g}", r["digest"]]
print("| " + " | ".join(str(c) for c in cells) + " |")'
echo "| way | ranks | bands | frame ms | busiest rank's passes ms | bytes a rank | messages a rank | max difference | image digest |"
echo "|---|---|---|---|---|---|---|---|---|"
ways=("chain, 1 band|--memory-budget 64MiB|--bands 1"
  "chain, 4K bands|--memory-budget 64MiB|"
  "binary swap|--memory-budget 64MiB --termination 2|--compositing binary-swap"
  "chain, streamed|--memory-budget 12MiB|")
for entry in "${ways[@]}"; do
  IFS='|' read -r way scene ranked <<<"$entry"
  read -ra scene <<<"$scene"
  read -ra ranked <<<"$ranked"
  one="$out/ranks-one.npy"
  target/release/voxcast "${common[@]}" "${scene[@]}" --out-float "$one" 2>/dev/null \
    | python3 -c "$row" "$way" 1 "$one" "$one" "$out/ranks.jsonl"
  for k in 2 4; do
    image="$out/ranks-$k.npy"
    mpirun --allow-run-as-root --oversubscribe -x LP_NUM_THREADS -np "$k" target/release/voxcast "${common[@]}" \
      "${scene[@]}" "${ranked[@]}" --out-float "$image" 2>/dev/null \
      | python3 -c "$row" "$way" "$k" "$image" "$one" "$out/ranks.jsonl"
  done
done
# The renderer's own rounding in binary swap's scene: its f32 image against
# the f64 CPU reference's.
scene=(render --volume "$volume" --size 512x512 --oversample 16 --memory-budget 64MiB --termination 2)
for backend in gpu cpu-f64; do
  target/release/voxcast "${scene[@]}" --backend "$backend" --out "$out/ranks-$backend.png" \
    --out-float "$out/ranks-$backend.npy" 2>/dev/null
done
echo
echo "Binary swap's scene in one process: the f32 image is" \
  "$(python3 scripts/npy-difference.py "$out/ranks-gpu.npy" "$out/ranks-cpu-f64.npy") from the f64 CPU reference's."
