#!/usr/bin/env bash
# The Python binding's cost per frame (python/bench/overhead.py): builds the
# release binary and installs the package into target/python-venv, then
# times Renderer.render against `voxcast render --frames` on the built-in
# scene, in interleaved rounds (arguments: --rounds, --frames); then what an
# array costs in memory read in place and copied (python/bench/copies.py).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
venv=$root/target/python-venv
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
"$venv/bin/pip" install --quiet --disable-pip-version-check "$root/python"
cargo build --quiet --release --manifest-path "$root/Cargo.toml" --bin voxcast
"$venv/bin/python" "$root/python/bench/overhead.py" --cli "$root/target/release/voxcast" "$@"
"$venv/bin/python" "$root/python/bench/copies.py"
