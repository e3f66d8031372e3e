#!/usr/bin/env bash
# The figures of docs/bricks.md in one command: frame time against brick
# count (scripts/bricks-scaling.sh), against MPI ranks
# (scripts/ranks-scaling.sh), and the model of 16-256 nodes
# (scripts/ranks-model.py, from a 768^3 uint16 frame under a 256 MiB budget;
# the volume is made once into target/big/ by scripts/big-volume.sh), then
# the plots (scripts/plot-scaling.py, with matplotlib in a venv under
# target/) into docs/figures/. Prints the tables. Needs OpenMPI
# (scripts/setup.sh). Usage: bash scripts/scaling-plots.sh
set -euo pipefail
cd "$(dirname "$0")/.."
export VOXCAST_VALIDATION=${VOXCAST_VALIDATION:-0}
data=target/scaling
mkdir -p "$data"
git rev-parse --short HEAD >"$data/commit"
cargo build --release --quiet --features mpi --bin voxcast
target/release/voxcast devices --json >"$data/devices.json"
python3 - "$data/devices.json" >"$data/device" <<'EOF'
import json, sys
d = json.load(open(sys.argv[1]))
d = d["devices"][d["chosen"]]
print(f"{d['name']}, {d['driver_name']} {d['driver_info']}, Vulkan {d['api_version']}")
EOF
bash scripts/bricks-scaling.sh
echo
bash scripts/ranks-scaling.sh
echo
side=768
volume=target/big/ml-$side-uint16.raw
if [ ! -f "$volume" ]; then
  cargo build --release --quiet --example make_volume
  mkdir -p target/big
  target/release/examples/make_volume "$volume" "$side"
fi
target/release/voxcast render --volume "$volume" --dims "${side}x${side}x${side}" --type uint16 \
  --size 256x256 --memory-budget 256MiB --json --out "$data/frame-$side.png" 2>/dev/null >"$data/frame-$side.json"
for speedup in 1 100; do
  python3 scripts/ranks-model.py "$data/frame-$side.json" --speedup "$speedup" --json-out "$data/model-$speedup.json"
  echo
done
venv=target/plot-venv
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet matplotlib
fi
"$venv/bin/python" scripts/plot-scaling.py "$data" docs/figures
