#!/usr/bin/env bash
# Where lavapipe spends a frame: profiles the x86 code that llvmpipe compiled
# from voxcast's shader (not part of CI). Renders many frames of a scene,
# samples the process with `perf record` while they run, copies the JIT code
# out of the process with gdb (it lives in an anonymous executable mapping
# that perf cannot read), disassembles it with objdump and prints:
#   - the JIT code's share of the samples;
#   - instruction counts that tell how lavapipe loads data: hardware gathers
#     (vpgatherdd), and per-lane inserts and extracts (vpinsrd, vpextrd),
#     which is how it loads what it cannot gather;
#   - the samples by the instruction before each sampled address (a sample
#     lands just after the instruction that stalled), top 12.
# Files: target/profile/{perf.data,jit-*.bin,jit.s,annotated.txt}.
#
#   bash scripts/profile-lavapipe.sh                       # 128^3 Marschner-Lobb, rings, polyfit, x5, 512x512
#   bash scripts/profile-lavapipe.sh --correction none     # more `voxcast render` flags (they override)
#   bash scripts/profile-lavapipe.sh --volume ../shared/data/engine.nrrd --tf ramp --window 0,255
#   VOXCAST_BIN=/path/to/voxcast bash scripts/profile-lavapipe.sh   # another build
#
# Needs perf, gdb, objdump and python3, and permission to attach to a process
# (ptrace) and to sample it (perf_event_paranoid). Linux x86-64 only.
set -euo pipefail
cd "$(dirname "$0")/.."
for tool in perf gdb objdump python3; do
  command -v "$tool" >/dev/null || { echo "profile-lavapipe: $tool is missing (Debian: linux-perf, gdb, binutils, python3)" >&2; exit 1; }
done
[ -n "${VOXCAST_BIN:-}" ] || cargo build --release --quiet
bin=${VOXCAST_BIN:-target/release/voxcast}
out=target/profile
mkdir -p "$out"

# Validation off: the layers would be profiled too. Frames enough to outlast
# the sampling (2 s after 3 s of start-up).
export VOXCAST_VALIDATION=0
scene=(--ml-size 128 --tf rings --window 0,1) # the built-in volume unless one is given
case " $* " in *" --volume "*|*" --scene "*) scene=() ;; esac
# The defaults below, each unless the flags give it (clap takes a flag once).
defaults=()
for d in "--size 512x512" "--oversample 5" "--correction polyfit"; do
  case " $* " in *" ${d%% *} "*) ;; *) defaults+=($d) ;; esac
done
"$bin" render "${defaults[@]}" "${scene[@]}" "$@" \
  --frames 100000 --out "$out/frame.png" >/dev/null 2>"$out/render.err" &
pid=$!
trap 'kill $pid 2>/dev/null || true' EXIT
sleep 3
kill -0 $pid 2>/dev/null || { echo "profile-lavapipe: voxcast exited early:" >&2; cat "$out/render.err" >&2; exit 1; }
perf record -q -p $pid -o "$out/perf.data" -- sleep 2 >/dev/null 2>&1
# The JIT code: llvmpipe's executable mappings without a file behind them
# (its code spreads over several), each copied out and disassembled.
ranges=$(awk '$2 ~ /x/ && $6 == "" { print $1 }' /proc/$pid/maps)
[ -n "$ranges" ] || { echo "profile-lavapipe: no anonymous executable mapping in process $pid" >&2; exit 1; }
dumps=()
for range in $ranges; do
  dumps+=(-ex "dump binary memory $out/jit-${range%-*}.bin 0x${range%-*} 0x${range#*-}")
done
gdb -p $pid -batch "${dumps[@]}" >/dev/null 2>&1
kill $pid 2>/dev/null || true
: > "$out/jit.s"
for range in $ranges; do
  objdump -D -b binary -m i386:x86-64 --adjust-vma="0x${range%-*}" "$out/jit-${range%-*}.bin" >> "$out/jit.s"
done
perf report -i "$out/perf.data" --sort sym --no-children 2>/dev/null | grep "%" > "$out/symbols.txt" || true

python3 - "$out" "$*" <<'EOF'
import collections, re, sys
out, flags = sys.argv[1], sys.argv[2]
hot = {}
for line in open(f"{out}/symbols.txt"):
    m = re.search(r"([\d.]+)%.*0x([0-9a-f]+)\s*$", line)
    if m:
        hot[int(m.group(2), 16)] = float(m.group(1))
code = []
for line in open(f"{out}/jit.s"):
    # "address:<tab>bytes<tab>instruction"; a long instruction's remaining
    # bytes continue on a line without the instruction column.
    parts = line.rstrip("\n").split("\t")
    m = re.match(r"^\s*([0-9a-f]+):$", parts[0])
    if m and len(parts) >= 3 and parts[2].strip():
        code.append((int(m.group(1), 16), parts[2].strip()))
share = sum(hot.get(a, 0.0) for a, _ in code)
by = collections.Counter()
for i, (a, _) in enumerate(code):
    by[code[i - 1][1].split()[0] if i else "?"] += hot.get(a, 0.0)
count = lambda op: sum(1 for _, t in code if t.startswith(op))
print(f"voxcast render {flags or '(defaults)'}: JIT code {share:.1f}% of the samples, {len(code)} instructions")
print(f"  vpgatherdd {count('vpgather')}, vpinsrd {count('vpinsrd')}, vpextrd {count('vpextrd')}, vdivps {count('vdivps')}, vsqrtps {count('vsqrtps')}")
print("  samples by the preceding instruction: " + ", ".join(f"{k} {v:.1f}%" for k, v in by.most_common(12)))
with open(f"{out}/annotated.txt", "w") as f:
    for a, t in code:
        f.write(f"{hot.get(a, 0.0):5.2f} {a:x} {t}\n")
print(f"  per-instruction shares: {out}/annotated.txt")
EOF
