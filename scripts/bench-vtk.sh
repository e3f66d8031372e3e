#!/usr/bin/env bash
# voxcast against VTK's volume mappers on the same machine, in the same run
# (not part of CI). Installs VTK from PyPI into a venv under target/ and the
# Debian packages for headless OpenGL (EGL on Mesa llvmpipe, OSMesa as VTK's
# fallback), builds voxcast in release, then runs scripts/bench_vtk.py:
# the 128^3 Marschner-Lobb scene (`rings`), the engine CT (`ramp`), and the
# engine CT and the MRI head with a translucent transfer function (deep rays),
# 512x512, x5 oversampling, voxcast's `none`, `pow`, `table` and `polyfit`
# (and its probe, the limit of its samples per second) against
# vtkFixedPointVolumeRayCastMapper and vtkGPUVolumeRayCastMapper,
# interleaved over rounds. Prints a Markdown report and writes it to
# target/bench-vtk/report.md (raw times in results.json, images in images/).
#
#   bash scripts/bench-vtk.sh                      # 5 rounds x 10 frames, 512x512
#   bash scripts/bench-vtk.sh --quick              # one small round: a smoke test
#   bash scripts/bench-vtk.sh --rounds 3 --frames 5 --size 256 --methods pow,polyfit --scenes ml
#   VOXCAST_BIN=/path/to/voxcast bash scripts/bench-vtk.sh   # another build, not cargo's
set -euo pipefail
cd "$(dirname "$0")/.."
command_line="bash scripts/bench-vtk.sh${*:+ $*}"

# The versions this script was written and measured with.
VTK_VERSION=9.7.2
NUMPY_VERSION=2.4.6

# Headless OpenGL for the PyPI vtk wheel: it dlopens libEGL.so.1 (glvnd +
# Mesa's EGL vendor library) and the Mesa DRI drivers (llvmpipe), and falls
# back to libOSMesa; python3-venv makes the venv. The Vulkan side is
# scripts/setup.sh's.
bash scripts/setup.sh
packages=(libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri libosmesa6 python3-venv)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  echo "bench-vtk: installing ${missing[*]}" >&2
  export DEBIAN_FRONTEND=noninteractive
  $sudo apt-get update -qq >/dev/null
  $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

venv=target/bench-vtk/venv
if ! "$venv/bin/python" -c "import vtk, numpy; assert vtk.vtkVersion.GetVTKVersion() == '$VTK_VERSION' and numpy.__version__ == '$NUMPY_VERSION'" 2>/dev/null; then
  echo "bench-vtk: installing vtk==$VTK_VERSION numpy==$NUMPY_VERSION into $venv" >&2
  python3 -m venv "$venv"
  "$venv/bin/pip" install -q --disable-pip-version-check "vtk==$VTK_VERSION" "numpy==$NUMPY_VERSION"
fi

# VOXCAST_BIN=path measures another voxcast build (e.g. one of a clean checkout).
[ -n "${VOXCAST_BIN:-}" ] || cargo build --release --quiet

# No X server: VTK's EGL window, without first trying X.
export VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow
exec "$venv/bin/python" scripts/bench_vtk.py --command-line "$command_line" "$@"
