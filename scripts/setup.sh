#!/usr/bin/env bash
# Installs what a fresh Debian machine lacks to build and run voxcast: the
# Vulkan loader, Mesa's lavapipe (a CPU Vulkan driver) and the Khronos
# validation layer; for the `mpi` feature, OpenMPI and libclang (the `mpi`
# crate generates its bindings with it). Quiet, and only what is missing.
# Needs root (or sudo).
set -euo pipefail

# fonts-dejavu-core: the font of the study's trade plot.
packages=(libvulkan1 mesa-vulkan-drivers vulkan-validationlayers fonts-dejavu-core
  openmpi-bin libopenmpi-dev libclang-dev)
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
