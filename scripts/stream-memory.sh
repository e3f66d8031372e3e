#!/usr/bin/env bash
# A volume read whole against the same volume streamed (`render --stream`):
# the 512^3 float32 Marschner-Lobb volume (512 MiB) at 512x512, in
# interleaved rounds. Per run: the volume's read (read whole only; streamed,
# the reads are inside the prepare), the prepare, read + prepare, a new
# transfer function with the skipping structures rebuilt, and the peak
# resident memory (VmHWM); then the median of each. The image digests must
# agree. Usage: bash scripts/stream-memory.sh [ROUNDS] [-- RENDER FLAGS]
set -euo pipefail
cd "$(dirname "$0")/.."
export VOXCAST_VALIDATION=${VOXCAST_VALIDATION:-0}
rounds=${1:-3}
shift || true
[ "${1:-}" = "--" ] && shift
flags=("$@")
[ ${#flags[@]} -eq 0 ] && flags=(--ml-size 512 --ml-type float32 --size 512x512)
cargo build --release --quiet --bin voxcast
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
for round in $(seq "$rounds"); do
  for mode in whole streamed; do
    extra=()
    [ "$mode" = streamed ] && extra=(--stream)
    target/release/voxcast render "${flags[@]}" "${extra[@]}" --json --out "$out/$mode.png" \
      2>/dev/null | sed "s/^/$mode /" >>"$out/runs"
  done
done
python3 - "$out/runs" <<'EOF'
import json, statistics, sys
runs = {}
for line in open(sys.argv[1]):
    mode, text = line.split(" ", 1)
    runs.setdefault(mode, []).append(json.loads(text))
digests = {r["image_digest"] for rs in runs.values() for r in rs}
assert len(digests) == 1, f"the images differ: {digests}"
first = runs["whole"][0]
print(f"device: {first['device']} ({first['driver']})")
print(f"volume: {first['settings']['volume_dims']} {first['settings']['voxel_type']}, "
      f"{len(runs['whole'])} rounds, one image")
print("| | read ms | prepare ms | read + prepare ms | new transfer function ms | peak resident MiB |")
print("|---|---|---|---|---|---|")
for mode, rs in runs.items():
    med = lambda f: statistics.median(f(r) for r in rs)
    print(f"| {mode} | {med(lambda r: r['read_ms']):.0f} | {med(lambda r: r['prepare_ms']):.0f} "
          f"| {med(lambda r: r['read_ms'] + r['prepare_ms']):.0f} "
          f"| {med(lambda r: r['transfer_change_ms']['rebuilt']):.0f} "
          f"| {med(lambda r: r['peak_host_bytes']) / 2**20:.0f} |")
EOF
