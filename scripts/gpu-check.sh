#!/usr/bin/env bash
# The first run on a machine voxcast has never seen, in one command: installs
# the Vulkan loader (and the validation layer where the distribution has one),
# builds voxcast, lists the devices, then runs `voxcast check` on the chosen
# device: the GPU = CPU matrix (every method x N in {1, 2, 3, 5, 8, 16, 32} x
# both projections x every voxel type), the golden examples, the extreme
# scenes, the study on the built-in scene and on the engine, the scaling
# sweep, and the VTK comparison where python3 imports vtk and numpy. Writes
# DIR/report.md and DIR/results.json: device, driver, commit, every figure,
# what passed and what failed (each failure names its case, pixel and
# difference).
#
#   bash scripts/gpu-check.sh                       # on a machine with a GPU
#   bash scripts/gpu-check.sh --quick               # under two minutes
#   bash scripts/gpu-check.sh --quick --allow-cpu   # also on lavapipe (CI)
#   bash scripts/gpu-check.sh --device 1 --out DIR  # another device or folder
#
# Needs the GPU's driver, Rust and a C++ compiler; Debian 12 or Ubuntu
# 22.04/24.04 for the packages. Exit codes: 0 passed, 1 failed, 2 the only
# (or chosen) device is a CPU one and --allow-cpu was not given, or a bad flag.
# VOXCAST_BIN=path uses that binary instead of building target/release/voxcast.
set -euo pipefail
cd "$(dirname "$0")/.."

quick=()
allow_cpu=()
device=()
out=target/gpu-check
while [[ $# -gt 0 ]]; do
    case "$1" in
        --quick) quick=(--quick) ;;
        --allow-cpu) allow_cpu=(--allow-cpu) ;;
        --device) [[ $# -ge 2 ]] || { echo "gpu-check: --device needs a value" >&2; exit 2; }
                  device=(--device "$2"); shift ;;
        --out) [[ $# -ge 2 ]] || { echo "gpu-check: --out needs a folder" >&2; exit 2; }
               out="$2"; shift ;;
        -h|--help) sed -n '2,22p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
        *) echo "gpu-check: unknown option $1 (--quick, --allow-cpu, --device D, --out DIR)" >&2; exit 2 ;;
    esac
    shift
done

# What the machine lacks: only missing packages, and only with apt and root
# (or sudo); elsewhere the loader must be there already.
install_missing() {
    command -v dpkg-query >/dev/null && command -v apt-get >/dev/null || return 0
    local wanted=(libvulkan1) missing=() p
    # The validation layer where the distribution packages it (Debian 12,
    # Ubuntu 22.04 and 24.04 do); without it the check runs and says so.
    apt-cache show vulkan-validationlayers >/dev/null 2>&1 && wanted+=(vulkan-validationlayers)
    for p in "${wanted[@]}"; do
        dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
    done
    [[ ${#missing[@]} -gt 0 ]] || return 0
    local sudo=""
    if [[ $(id -u) -ne 0 ]]; then
        command -v sudo >/dev/null || { echo "gpu-check: missing ${missing[*]}, and no sudo to install them" >&2; return 0; }
        sudo=sudo
    fi
    echo "gpu-check: installing ${missing[*]}" >&2
    export DEBIAN_FRONTEND=noninteractive
    $sudo apt-get update -qq >/dev/null || true
    $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null ||
        echo "gpu-check: could not install ${missing[*]}; going on without" >&2
}
install_missing

bin="${VOXCAST_BIN:-}"
if [[ -z "$bin" ]]; then
    command -v cargo >/dev/null || { echo "gpu-check: cargo not found; install Rust (rustup)" >&2; exit 1; }
    command -v c++ >/dev/null || { echo "gpu-check: a C++ compiler is needed to build glslang" >&2; exit 1; }
    echo "gpu-check: building voxcast (release)" >&2
    cargo build --release --locked --quiet
    bin=target/release/voxcast
fi

mkdir -p "$out"
rm -rf "$out/vtk"
"$bin" devices "${device[@]}" | tee "$out/devices.txt"
"$bin" devices "${device[@]}" --json > "$out/devices.json"
# Exit code 2, naming the device, where it is a CPU one (lavapipe).
[[ ${#allow_cpu[@]} -gt 0 ]] || "$bin" devices "${device[@]}" --require-gpu >/dev/null

# The VTK comparison first, so that `voxcast check` finds its results.
if command -v python3 >/dev/null && python3 -c "import vtk, numpy" 2>/dev/null; then
    echo "gpu-check: VTK comparison" >&2
    vtk_flags=()
    [[ ${#quick[@]} -gt 0 ]] && vtk_flags=(--quick)
    VOXCAST_BIN="$bin" python3 scripts/bench_vtk.py "${vtk_flags[@]}" --out "$out/vtk" >/dev/null ||
        echo "gpu-check: the VTK comparison failed; going on without it" >&2
else
    echo "gpu-check: no python3 with vtk and numpy: the VTK comparison is left out" >&2
fi

"$bin" check "${device[@]}" "${quick[@]}" "${allow_cpu[@]}" --out "$out" >/dev/null
