"""Fixtures of the voxcast package's tests: the command line to compare
against, one Renderer for the module, the scans in ../shared/data."""

import os
import pathlib
import subprocess

import pytest

import voxcast

ROOT = pathlib.Path(__file__).resolve().parents[2]
DATA = ROOT.parent / "shared" / "data"


@pytest.fixture(scope="session")
def cli_path():
    """The voxcast binary: VOXCAST_CLI (scripts/test-python.sh sets it), else target/debug."""
    path = os.environ.get("VOXCAST_CLI", str(ROOT / "target" / "debug" / "voxcast"))
    assert os.path.exists(path), f"no voxcast binary at {path}: cargo build, or set VOXCAST_CLI"
    return path


@pytest.fixture(scope="session")
def cli(cli_path):
    """Runs the voxcast binary and returns its stdout; fails on a non-zero exit."""

    def run(*args):
        done = subprocess.run([cli_path, *map(str, args)], capture_output=True, text=True)
        assert done.returncode == 0, done.stderr
        return done.stdout

    return run


@pytest.fixture(scope="session")
def renderer():
    r = voxcast.Renderer()
    print(f"{r} (validation {'on' if r.validation else 'off'})")
    return r


@pytest.fixture(scope="session")
def engine():
    """The engine CT: (voxels (Z, Y, X) uint8, spacing (x, y, z)), and its file."""
    path = DATA / "engine.nrrd"
    volume, spacing = voxcast.load_volume(path)
    return volume, spacing, path

