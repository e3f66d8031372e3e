#!/usr/bin/env bash
# Pre-integration against the baked table on every scan in ../shared/data:
# `voxcast study` of none, table and preintegrated at x1, x3 and x5, for each
# scan under three transfer functions over its data range: `ramp`;
# `translucent`, low opacity rising smoothly (rays go deep); and `shell`, a
# translucent band 10% of the window wide (a feature narrower than the values
# two samples apart can span, where pre-integration is meant to gain); at an
# oblique view (azimuth 35, elevation 25), 128x128 rays, the study's
# converged reference (CPU, f64, pow at N = 128). Writes one study folder per case under OUT (default
# target/preintegration-study) and prints a Markdown table: RMSE against the
# converged reference and median GPU frame time, preintegrated over table.
#   bash scripts/preintegration-study.sh [OUT] [extra study flags...]
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-target/preintegration-study}
shift || true
cargo build --release --quiet
data=${VOXCAST_DATA:-../shared/data}
translucent="0:0,0,0,0;0.2:0.2,0.4,0.9,0;0.5:0.9,0.6,0.3,0.03;1:1,1,0.9,0.12"
shell="0:0,0,0,0;0.45:0.2,0.5,1,0;0.5:1,0.8,0.4,0.3;0.55:1,0.3,0.2,0;1:1,0.3,0.2,0"
mkdir -p "$out"
for volume in engine hydrogen walnut nucleon mri_head; do
  for tf in ramp translucent shell; do
    points=$tf
    [ "$tf" = translucent ] && points=$translucent
    [ "$tf" = shell ] && points=$shell
    ./target/release/voxcast study --allow-cpu --volume "$data/$volume.nrrd" --tf "$points" \
      --azimuth 35 --elevation 25 --size 128x128 --methods none,table,preintegrated \
      --factors 1,3,5 --frames 9 --warmup 2 --out "$out/$volume-$tf" "$@" >/dev/null
  done
done
python3 - "$out" <<'EOF'
import json, os, sys
out = sys.argv[1]
print("| scan | transfer function | N | table RMSE | preintegrated RMSE | RMSE ratio | table ms | preintegrated ms | time ratio |")
print("|---|---|---|---|---|---|---|---|---|")
for case in sorted(os.listdir(out)):
    path = os.path.join(out, case, "study.json")
    if not os.path.exists(path):
        continue
    d = json.load(open(path))
    scan, tf = case.rsplit("-", 1)
    rmse = {(e["method"], e["oversample"]): e["vs_converged"]["rmse"] for e in d["errors"]}
    ms = {(t["method"], t["oversample"]): t["median_ms"] for t in d["timings"]}
    for n in d["factors"]:
        t, p = rmse[("table", n)], rmse[("preintegrated", n)]
        mt, mp = ms[("table", n)], ms[("preintegrated", n)]
        print(f"| {scan} | {tf} | x{n} | {t:.2e} | {p:.2e} | {p / t:.2f} | {mt:.2f} | {mp:.2f} | {mp / mt:.2f} |")
print()
print(f"Device: {d['device']} ({d['driver']}; Vulkan {d['api_version']}), {d['cpus']} CPUs.")
EOF
