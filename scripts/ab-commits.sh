#!/usr/bin/env bash
# Times the same frames with the voxcast of two commits, in interleaved
# rounds (the machines are shared and noisy: only ratios measured in the same
# run compare). Each commit is built in a worktree under target/ab/ (the
# dependencies' build is shared); then every round renders, with each
# binary in turn and each method, `render <flags> --frames 7 --json` and
# keeps the median GPU ms of frames 2-7 (`--measure frame`, the default),
# the scene's preparation (`--measure prepare`: `prepare_ms`) or a
# transfer-function change that rebuilds the skipping structures
# (`--measure transfer`: `transfer_change_ms.rebuilt`).
#
#   bash scripts/ab-commits.sh [--rounds K] [--methods M1,M2] [--measure frame|prepare|transfer]
#        [--flags-a "FLAGS"] [--flags-b "FLAGS"] REV_A REV_B [-- render flags]
#
# e.g. bash scripts/ab-commits.sh --methods polyfit,none 38da5ce HEAD -- \
#        --volume ../shared/data/engine.nrrd --size 512x512
# --flags-a and --flags-b add render flags (split at spaces) to one side
# only, so that one commit times two settings: --flags-b "--quads off" HEAD HEAD.
# Prints, per method, each commit's median over rounds, its samples per
# frame, and B / A as the median (and range) of the per-round ratios.
# VOXCAST_BIN_A and VOXCAST_BIN_B, if both set, are the binaries to time
# instead (REV_A and REV_B are then only their labels; the tests use this).
set -euo pipefail
cd "$(dirname "$0")/.."

usage() {
  echo "usage: bash scripts/ab-commits.sh [--rounds K] [--methods M1,M2] [--measure frame|prepare|transfer] [--flags-a FLAGS] [--flags-b FLAGS] REV_A REV_B [-- render flags]" >&2
  exit 2
}

rounds=5
side_flags=("" "")
methods=polyfit
measure=frame
revs=()
while [ $# -gt 0 ]; do
  case "$1" in
    --rounds) [ $# -ge 2 ] || usage; rounds=$2; shift 2 ;;
    --methods) [ $# -ge 2 ] || usage; methods=$2; shift 2 ;;
    --measure) [ $# -ge 2 ] || usage; measure=$2; shift 2 ;;
    --flags-a) [ $# -ge 2 ] || usage; side_flags[0]=$2; shift 2 ;;
    --flags-b) [ $# -ge 2 ] || usage; side_flags[1]=$2; shift 2 ;;
    --) shift; break ;;
    -*) usage ;;
    *) revs+=("$1"); shift ;;
  esac
done
[ ${#revs[@]} -eq 2 ] || usage
[[ "$rounds" =~ ^[1-9][0-9]*$ ]] || { echo "ab-commits: --rounds needs a positive integer" >&2; exit 2; }
case "$measure" in
  frame | prepare | transfer) ;;
  *) echo "ab-commits: --measure takes frame, prepare or transfer, not $measure" >&2; exit 2 ;;
esac
flags=("$@")

bash scripts/setup.sh
root=$(pwd)
mkdir -p target/ab
bins=()
if [ -n "${VOXCAST_BIN_A:-}" ] && [ -n "${VOXCAST_BIN_B:-}" ]; then
  bins=("$VOXCAST_BIN_A" "$VOXCAST_BIN_B")
  revs_to_build=()
else
  revs_to_build=("${revs[@]}")
fi
for rev in ${revs_to_build[@]+"${revs_to_build[@]}"}; do
  sha=$(git rev-parse --verify --quiet "$rev^{commit}") || { echo "ab-commits: no commit $rev" >&2; exit 2; }
  bin="$root/target/ab/voxcast-$sha"
  if [ ! -x "$bin" ]; then
    tree="$root/target/ab/tree-$sha"
    [ -d "$tree" ] || git worktree add --force --detach "$tree" "$sha" >/dev/null
    echo "ab-commits: building $rev ($sha)" >&2
    # One target directory for both trees: the dependencies build once.
    (cd "$tree" && CARGO_TARGET_DIR="$root/target/ab/build" cargo build --release --locked --quiet)
    cp "$root/target/ab/build/release/voxcast" "$bin"
  fi
  bins+=("$bin")
done

results=$(mktemp)
trap 'rm -f "$results"' EXIT
IFS=, read -r -a method_list <<<"$methods"
for round in $(seq "$rounds"); do
  for side in 0 1; do
    read -r -a extra <<<"${side_flags[$side]}"
    for method in "${method_list[@]}"; do
      json=$("${bins[$side]}" render "${flags[@]}" ${extra[@]+"${extra[@]}"} --correction "$method" --frames 7 --json \
        --out "$root/target/ab/frame.png" 2>/dev/null) || {
        echo "ab-commits: ${revs[$side]} failed to render with $method" >&2
        exit 1
      }
      echo "$round $side $method $json" >>"$results"
    done
  done
  echo "ab-commits: round $round/$rounds done" >&2
done

label() { echo "$1${2:+ $2}"; } # a side's commit and its own flags
python3 - "$results" "$(label "${revs[0]}" "${side_flags[0]}")" "$(label "${revs[1]}" "${side_flags[1]}")" "$rounds" "$measure" <<'EOF'
import json, statistics, sys
path, rev_a, rev_b, rounds, measure = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4]), sys.argv[5]
value, what = {
    "frame": (lambda d: d["median_gpu_ms"], "GPU ms: median of frames 2-7, then of rounds"),
    "prepare": (lambda d: d["prepare_ms"], "ms: prepare_ms, median of rounds"),
    "transfer": (lambda d: d["transfer_change_ms"]["rebuilt"],
                 "ms: transfer_change_ms.rebuilt, median of rounds"),
}[measure]
ms, samples, device = {}, {}, None
for line in open(path):
    r, side, method, text = line.split(" ", 3)
    d = json.loads(text)
    device = d["device"] + "; " + d["driver"]
    ms.setdefault((method, int(side)), []).append(value(d))
    samples[(method, int(side))] = d["samples"]
print(f"device: {device}; {rounds} interleaved rounds; {what}")
print(f"| method | {rev_a} ms | {rev_a} samples | {rev_b} ms | {rev_b} samples | {rev_b} / {rev_a} (range) |")
print("|---|---|---|---|---|---|")
for method in dict.fromkeys(m for m, _ in ms):
    a, b = ms[(method, 0)], ms[(method, 1)]
    ratios = [y / x for x, y in zip(a, b)]
    print(f"| {method} | {statistics.median(a):.1f} | {samples[(method, 0)]} | "
          f"{statistics.median(b):.1f} | {samples[(method, 1)]} | "
          f"{statistics.median(ratios):.2f} ({min(ratios):.2f}-{max(ratios):.2f}) |")
EOF
