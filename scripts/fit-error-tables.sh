#!/usr/bin/env bash
# The fit-error tables of the README: `voxcast fit-error` on engine, hydrogen
# and walnut from ../shared/data at x2, x5 and x8, with the `ramp` transfer
# function over each volume's data range, the default camera and 512x512 rays.
# Prints a Markdown table; each row is one `voxcast fit-error` command.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
data=${VOXCAST_DATA:-../shared/data}
echo "| volume | N | non-empty segments | a_u = 0 (of non-empty) | method | mean dp | std dp | max dp | dp > 0.1 | dp > 0.01 | mean dA |"
echo "|---|---|---|---|---|---|---|---|---|---|---|"
for volume in engine hydrogen walnut; do
  for n in 2 5 8; do
    ./target/release/voxcast fit-error --volume "$data/$volume.nrrd" --oversample "$n" --json |
      python3 -c '
import json, sys
d = json.load(sys.stdin)["fit_error"]
volume, n = sys.argv[1], sys.argv[2]
share = 100.0 * d["unit_transparent"] / max(d["non_empty"], 1)
for m in d["methods"]:
    f, a = m["factor"], m["opacity"]
    row = [volume, n, str(d["non_empty"]), "%.1f%%" % share, m["method"], "%.2e" % f["mean"], "%.2e" % f["std"],
           "%.2e" % f["max"], "%.3f%%" % (100 * f["above_0_1"]), "%.2f%%" % (100 * f["above_0_01"]), "%.2e" % a["mean"]]
    print("| " + " | ".join(row) + " |")
' "$volume" "$n"
  done
done
