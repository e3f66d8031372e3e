"""The package around the module: its type stub matches the module, and
the example runs."""

import subprocess
import sys

from conftest import ROOT


def test_the_type_stub_matches_the_module():
    # mypy's stubtest: every name, signature and default in __init__.pyi
    # against the compiled module.
    done = subprocess.run([sys.executable, "-m", "mypy.stubtest", "voxcast"], capture_output=True, text=True, cwd="/")
    assert done.returncode == 0, done.stdout + done.stderr


def test_the_turntable_example_writes_its_frames(tmp_path):
    script = ROOT / "examples" / "python" / "turntable.py"
    done = subprocess.run([sys.executable, script, "--frames", "3", "--size", "48", "--out", tmp_path],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "1 scene prepared" in done.stdout
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "frame-0000.png", "frame-0001.png", "frame-0002.png", "turntable.gif"]
