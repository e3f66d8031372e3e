"""What the binding adds to a frame: Renderer.render on the built-in scene
against the command line's frame time, in interleaved rounds on one device.

    bash scripts/python-overhead.sh            # builds both, then runs this

The command line's `render --frames K --json` reports each frame's wall
time (dispatch, wait, read-back); Renderer.render is timed whole (keywords,
the voxels' hash, the prepared scene's reuse, the array handed back). Both
take the median of frames 2..K; the first frame prepares the scene. The
rounds alternate which goes first. An 8x8 image, where the frame itself
takes almost nothing, gives the binding's own cost per call in ms.
"""

import argparse
import json
import os
import statistics
import subprocess
import tempfile
import time

import voxcast


def command_line_ms(binary, frames, size):
    with tempfile.TemporaryDirectory() as folder:
        png = os.path.join(folder, "frame.png")
        # Validation off, as for the Renderer: it would be timed too.
        env = {**os.environ, "VOXCAST_VALIDATION": "0"}
        command = [binary, "render", "--size", f"{size}x{size}", "--frames", str(frames), "--json", "--out", png]
        out = subprocess.run(command,
                             capture_output=True, text=True, check=True, env=env).stdout
    return json.loads(out)["median_frame_ms"]


def python_ms(renderer, volume, frames, size):
    times = []
    for _ in range(frames):
        started = time.perf_counter()
        renderer.render(volume, tf="rings", window=(0, 1), size=(size, size))
        times.append((time.perf_counter() - started) * 1e3)
    return statistics.median(times[1:]), times[0]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cli", required=True, help="the voxcast binary (release)")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--frames", type=int, default=20)
    args = parser.parse_args()
    renderer = voxcast.Renderer(validation=False)
    volume = voxcast.marschner_lobb()
    as_array = renderer.render(volume, tf="rings", window=(0, 1))
    built_in = voxcast.render_scene()
    assert (as_array == built_in).all(), "the array scene is the built-in scene"
    info = renderer.device
    print(f"device: {info['name']} ({info['driver_name']} {info['driver_info']}); built-in scene, 512x512")
    for size in (512, 8):
        ratios, extra = [], []
        for r in range(args.rounds):
            renderer = voxcast.Renderer(validation=False)
            if r % 2 == 0:
                cli = command_line_ms(args.cli, args.frames, size)
                py, first = python_ms(renderer, volume, args.frames, size)
            else:
                py, first = python_ms(renderer, volume, args.frames, size)
                cli = command_line_ms(args.cli, args.frames, size)
            ratios.append(py / cli)
            extra.append(py - cli)
            print(f"{size}x{size} round {r + 1}: command line {cli:.3f} ms, Renderer.render {py:.3f} ms "
                  f"(first {first:.1f} ms), ratio {py / cli:.3f}")
        print(f"{size}x{size}: median ratio Renderer.render / command line {statistics.median(ratios):.3f}, "
              f"median difference {statistics.median(extra):+.3f} ms")

if __name__ == "__main__":
    main()
