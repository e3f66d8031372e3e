#!/usr/bin/env bash
# Installs what a fresh Debian machine lacks to build and run voxcast: the
# Vulkan loader, Mesa's lavapipe (a CPU Vulkan driver) and the Khronos
# validation layer; for the `mpi` feature, OpenMPI and libclang (the `mpi`
# crate generates its bindings with it); and a Python venv at .venv with
# the packages of the NumPy checks (tests/python/requirements.txt). Quiet,
# and only what is missing.
# Needs root (or sudo).
set -euo pipefail

# fonts-dejavu-core: the font of the study's trade plot.
# python3-venv: the venv of the NumPy checks.
packages=(libvulkan1 mesa-vulkan-drivers vulkan-validationlayers fonts-dejavu-core
  openmpi-bin libopenmpi-dev libclang-dev python3-venv)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done

if [ ${#missing[@]} -gt 0 ]; then
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  echo "setup: installing ${missing[*]}" >&2
  export DEBIAN_FRONTEND=noninteractive
  $sudo apt-get update -qq >/dev/null
  $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

command -v cargo >/dev/null || { echo "setup: cargo not found; install Rust (rustup)" >&2; exit 1; }
command -v c++ >/dev/null || { echo "setup: a C++ compiler is needed to build glslang (apt-get install g++)" >&2; exit 1; }

# The NumPy checks' venv (tests/integration/python.rs runs them with it).
root=$(cd "$(dirname "$0")/.." && pwd)
if ! "$root/.venv/bin/python" -c "import numpy, PIL" 2>/dev/null; then
  echo "setup: making $root/.venv (tests/python/requirements.txt)" >&2
  python3 -m venv "$root/.venv"
  "$root/.venv/bin/pip" install --quiet --disable-pip-version-check -r "$root/tests/python/requirements.txt"
fi
