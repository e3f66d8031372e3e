#!/usr/bin/env bash
# The figures of a GPU, in one run: the device and driver, the speed/accuracy
# study, the scaling sweeps, and interleaved benchmark frames of the issue's
# scenes (512x512, x5: a 128^3 Marschner-Lobb volume and the engine CT) for
# none / pow / polyfit, with samples per second and ratios. Writes
# $OUT/report.md (default target/gpu-bench) and the raw JSON beside it.
#
#   bash scripts/gpu-bench.sh                 # on a machine with a real GPU
#   bash scripts/gpu-bench.sh --device 0      # pick the device (see voxcast devices)
#   bash scripts/gpu-bench.sh --quick --allow-cpu  # small and fast: tests it on lavapipe
#
# VOXCAST_BIN=path uses that binary instead of building target/release/voxcast.
set -euo pipefail
cd "$(dirname "$0")/.."

args_text="$*"
quick=0
device=()
allow_cpu=()
rounds=5
frames=20
while [[ $# -gt 0 ]]; do
    case "$1" in
        --quick) quick=1; rounds=2; frames=2 ;;
        --allow-cpu) allow_cpu=(--allow-cpu) ;;
        --device) device=(--device "$2"); shift ;;
        --rounds) rounds="$2"; shift ;;
        --frames) frames="$2"; shift ;;
        *) echo "gpu-bench: unknown option $1 (--quick, --allow-cpu, --device D, --rounds R, --frames K)" >&2; exit 2 ;;
    esac
    shift
done
out="${OUT:-target/gpu-bench}"
mkdir -p "$out/frames"

bin="${VOXCAST_BIN:-}"
if [[ -z "$bin" ]]; then
    cargo build --release --locked
    bin=target/release/voxcast
fi
data=../shared/data

"$bin" devices > "$out/devices.txt"

if [[ $quick == 1 ]]; then
    study=(--ml-size 32 --size 64x64 --factors 1,5 --frames 3 --warmup 1 --reference-n 32 --image-n 5)
    scaling=(--quick)
    scenes=("ml|--ml-size 32 --ml-type uint8")
    size=64x64
else
    study=()
    scaling=()
    scenes=("ml128|--ml-size 128 --ml-type uint8")
    [[ -f $data/engine.nrrd ]] && scenes+=("engine|--scene examples/scenes/engine.toml --no-lighting")
    size=512x512
fi
# The methods, and polyfit again over quad texels (`--quads on`: off by
# default on GPUs, where it is not measured yet).
methods=(none pow polyfit polyfit+quads)

echo "gpu-bench: study" >&2
"$bin" study "${device[@]}" "${allow_cpu[@]}" "${study[@]}" --out "$out/study" > /dev/null
echo "gpu-bench: scaling" >&2
"$bin" scaling "${device[@]}" "${allow_cpu[@]}" "${scaling[@]}" --out "$out/scaling" > /dev/null

# Interleaved: every round renders every scene with every method, so drift in
# a shared machine hits them alike; each run times only its frames (after
# one untimed frame that compiles the pipeline).
for ((round = 1; round <= rounds; round++)); do
    echo "gpu-bench: frames, round $round of $rounds" >&2
    for entry in "${scenes[@]}"; do
        name="${entry%%|*}"
        read -r -a flags <<< "${entry#*|}"
        for method in "${methods[@]}"; do
            texels=()
            [[ $method == *+quads ]] && texels=(--quads on)
            "$bin" render "${device[@]}" "${flags[@]}" "${texels[@]}" --size "$size" --oversample 5 \
                --correction "${method%+quads}" --frames "$((frames + 1))" --json \
                --out "$out/frames/$name-$method.png" \
                > "$out/frames/$name-$method-$round.json" 2> /dev/null
        done
    done
done

python3 - "$out" "$rounds" "$args_text" "${methods[@]}" <<'EOF'
import json, pathlib, statistics, sys
out = pathlib.Path(sys.argv[1]); rounds = int(sys.argv[2]); args = sys.argv[3]; methods = sys.argv[4:]
runs = {}
for path in sorted((out / "frames").glob("*.json")):
    name, method, _ = path.stem.rsplit("-", 2)
    run = json.loads(path.read_text())
    gpu = run.get("frame_gpu_ms") or run["frame_ms"]
    runs.setdefault((name, method), []).append((gpu[1:] or gpu, run))
first = next(iter(runs.values()))[0][1]
lines = [
    "# voxcast on " + first["device"], "",
    f"Device: {first['device']} ({first['device_type']}); driver: {first['driver']}; Vulkan {first['api_version']}.",
    "`" + ("bash scripts/gpu-bench.sh " + args).strip() + f"`: {rounds} interleaved rounds; per run one untimed frame, then the timed ones (GPU timestamps).",
    "", "## Benchmark frames (x5)", "",
    "| scene | method | median ms | samples | samples/s | vs none | pow / polyfit, polyfit+quads / polyfit |",
    "|---|---|---|---|---|---|---|",
]
for name in sorted({n for n, _ in runs}):
    medians = {}
    for method in methods:
        times = [t for ts, _ in runs.get((name, method), []) for t in ts]
        if times:
            medians[method] = statistics.median(times)
    for method, ms in medians.items():
        run = runs[(name, method)][0][1]
        samples = run["samples"]
        size = "x".join(map(str, run["settings"]["size"]))
        ratio = ms / medians["none"] if "none" in medians else float("nan")
        # pow / polyfit on polyfit's row, polyfit+quads / polyfit on its own.
        over = {"polyfit": medians.get("pow"), "polyfit+quads": ms}.get(method)
        pow_poly = over / medians["polyfit"] if over and "polyfit" in medians else None
        lines.append(f"| {name} {size} | {method} | {ms:.3f} | {samples} | {samples / ms * 1e3:.3e} | {ratio:.2f} | "
                     + (f"{pow_poly:.2f}" if pow_poly else "") + " |")
lines += ["", "## Study", "", (out / "study" / "study.md").read_text(), "", (out / "scaling" / "scaling.md").read_text(),
          "", "Plots: study/trade.png, scaling/scaling.png. Devices:", "", "```", (out / "devices.txt").read_text().strip(), "```", ""]
(out / "report.md").write_text("\n".join(lines))
print(f"gpu-bench: wrote {out / 'report.md'}", file=sys.stderr)
EOF
