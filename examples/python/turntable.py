"""A turntable from Python: one Renderer, one volume, K frames around it.

    python examples/python/turntable.py [VOLUME.nrrd] [--frames K] [--out DIR]

Every frame after the first reuses the prepared scene (only the camera
changes). With Pillow installed the frames are written as PNGs (and an
animated GIF); without it the script reports the frame times only.
"""

import argparse
import pathlib
import time

import numpy as np

import voxcast

parser = argparse.ArgumentParser(description="Render frames around a volume.")
parser.add_argument("volume", nargs="?", help="a NRRD file (default: the built-in Marschner-Lobb signal)")
parser.add_argument("--frames", type=int, default=24)
parser.add_argument("--size", type=int, default=256)
parser.add_argument("--out", default="turntable")
args = parser.parse_args()

if args.volume:
    volume, spacing = voxcast.load_volume(args.volume)
    scene = dict(spacing=spacing, tf="ramp")
else:
    volume, scene = voxcast.marschner_lobb(), dict(tf="rings", window=(0, 1))

renderer = voxcast.Renderer()
frames, times = [], []
for k in range(args.frames):
    started = time.perf_counter()
    image = renderer.render(volume, size=(args.size, args.size),
                            camera={"azimuth": 360 * k / args.frames, "elevation": 25}, **scene)
    times.append(time.perf_counter() - started)
    frames.append((np.clip(image[..., :3], 0, 1) * 255 + 0.5).astype(np.uint8))

steady = sorted(times[1:])[len(times[1:]) // 2] if len(times) > 1 else times[0]
print(f"{renderer.device['name']}: first frame {1e3 * times[0]:.0f} ms, then {1e3 * steady:.1f} ms "
      f"a frame; {renderer.scenes_prepared} scene prepared")

try:
    from PIL import Image
except ImportError:
    print("Pillow is not installed: no images written (pip install pillow)")
else:
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    pictures = [Image.fromarray(f) for f in frames]
    for k, picture in enumerate(pictures):
        picture.save(out / f"frame-{k:04d}.png")
    pictures[0].save(out / "turntable.gif", save_all=True, append_images=pictures[1:], duration=40, loop=0)
    print(f"wrote {len(pictures)} frames and turntable.gif to {out}/")
