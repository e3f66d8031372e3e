#!/usr/bin/env bash
# Adaptive sampling against uniform x8 `table` on every scan in ../shared/data:
# `voxcast study`'s adaptive series (table at auto:E for each target E,
# interleaved frame by frame with table at uniform x8), for each scan under
# two transfer functions over its data range, `ramp` and `translucent` (low
# opacity rising smoothly: rays go deep); at an oblique view (azimuth 35,
# elevation 25), 128x128 rays, the study's converged reference (CPU, f64, pow
# at N = 128). Writes one study folder per case under OUT (default
# target/adaptive-study) and prints a Markdown table per case: the fastest
# target that reaches uniform x8's error (within the study's 1% error
# resolution), its time against uniform x8, and whether every target's RMSE
# stayed within the target.
# VOXCAST_BIN names a binary already built (default: build and take the release one).
#   bash scripts/adaptive-study.sh [OUT] [extra study flags...]
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-target/adaptive-study}
shift || true
bin=${VOXCAST_BIN:-}
if [ -z "$bin" ]; then
  cargo build --release --quiet
  bin=./target/release/voxcast
fi
data=${VOXCAST_DATA:-../shared/data}
translucent="0:0,0,0,0;0.2:0.2,0.4,0.9,0;0.5:0.9,0.6,0.3,0.03;1:1,1,0.9,0.12"
mkdir -p "$out"
for volume in engine hydrogen walnut nucleon mri_head; do
  for tf in ramp translucent; do
    points=$tf
    [ "$tf" = translucent ] && points=$translucent
    "$bin" study --allow-cpu --volume "$data/$volume.nrrd" --tf "$points" \
      --azimuth 35 --elevation 25 --size 128x128 --methods table --factors 8 \
      --auto-targets 0.01,0.003,0.001,0.0003,0.0001,0.00003 --frames 9 --warmup 2 \
      --out "$out/$volume-$tf" "$@" >/dev/null
  done
done
python3 - "$out" <<'EOF'
import json, os, sys
out = sys.argv[1]
resolution = 1.01  # the study's ERROR_RESOLUTION: errors within 1% are one accuracy
print("| scan | transfer function | x8 RMSE | fastest auto:E at x8's error | its RMSE | time / x8 | samples / x8 | every RMSE <= E |")
print("|---|---|---|---|---|---|---|---|")
for case in sorted(os.listdir(out)):
    path = os.path.join(out, case, "study.json")
    if not os.path.exists(path):
        continue
    d = json.load(open(path))
    scan, tf = case.rsplit("-", 1)
    uniform, autos = d["adaptive"][0], d["adaptive"][1:]
    x8 = uniform["vs_converged"]["rmse"]
    reaching = [r for r in autos if r["vs_converged"]["rmse"] <= resolution * x8]
    within = all(r["vs_converged"]["rmse"] <= r["target"] for r in autos)
    if reaching:
        best = min(reaching, key=lambda r: r["ratio_to_uniform"])
        samples = best["samples_per_pixel"] / uniform["samples_per_pixel"]
        print(f"| {scan} | {tf} | {x8:.2e} | auto:{best['target']:g} | {best['vs_converged']['rmse']:.2e} "
              f"| {best['ratio_to_uniform']:.2f} | {samples:.2f} | {'yes' if within else 'NO'} |")
    else:
        print(f"| {scan} | {tf} | {x8:.2e} | none | | | | {'yes' if within else 'NO'} |")
print()
print(f"Device: {d['device']} ({d['driver']}; Vulkan {d['api_version']}), {d['cpus']} CPUs.")
EOF
