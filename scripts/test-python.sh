#!/usr/bin/env bash
# The Python package's tests (python/tests, pytest): installs the package
# from source into a venv of their own, target/python-venv, as
# `pip install ./python` installs it for a user (maturin builds the
# extension in release), then runs pytest against the command-line binary
# that `cargo test --features mpi` built. Arguments go to pytest.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
venv=$root/target/python-venv

[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
"$venv/bin/pip" install --quiet --disable-pip-version-check "$root/python[test]"
# The binary the tests compare against (already built by the Rust tests).
cargo build --quiet --manifest-path "$root/Cargo.toml" --features mpi --bin voxcast
export VOXCAST_CLI=$root/target/debug/voxcast
cd "$root"
"$venv/bin/python" -m pytest -q python/tests "$@"
