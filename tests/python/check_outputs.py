"""Checks of voxcast's outputs in NumPy, as a user's script would read them
(run by tests/integration/python.rs with the venv scripts/setup.sh makes):

- `--out-float` round-trips: NumPy reads a float32 height x width x 4 image
  whose bits are the image `--json` digests, and the PNG is it rounded to 8
  bits (within 1/255);
- `--blend maximum` along an axis-aligned orthographic view equals a
  maximum projection of the engine's voxel columns through the transfer
  function, to 1/255.

Usage: python check_outputs.py VOXCAST ENGINE.nrrd SCRATCH_DIR
"""
import gzip
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
from PIL import Image

voxcast, engine, scratch = sys.argv[1], Path(sys.argv[2]), Path(sys.argv[3])
scratch.mkdir(parents=True, exist_ok=True)


def render(*args):
    """Runs `voxcast render ARGS --json` and returns its JSON line."""
    out = subprocess.run([voxcast, "render", *args, "--json"], capture_output=True, text=True)
    if out.returncode != 0:
        sys.exit(f"voxcast render {' '.join(args)} failed: {out.stderr}")
    return json.loads(out.stdout)


def digest(image):
    """voxcast's image digest: 64-bit FNV-1a over the floats' little-endian bytes."""
    h = 0xCBF29CE484222325
    for byte in image.astype("<f4").tobytes():
        h = ((h ^ byte) * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return f"{h:016x}"


def out_float_round_trips():
    npy, png = scratch / "float.npy", scratch / "float.png"
    line = render("--size", "40x24", "--out", str(png), "--out-float", str(npy))
    image = np.load(npy)
    assert image.dtype == np.float32 and image.shape == (24, 40, 4), (image.dtype, image.shape)
    assert digest(image) == line["image_digest"], "the .npy holds other bits than the render's image"
    rgb = np.asarray(Image.open(png).convert("RGB")).astype(np.float64) / 255
    worst = np.abs(np.clip(image[..., :3], 0, 1) - rgb).max()
    assert worst <= 1 / 255, f"the PNG is {worst} from the float image"
    print(f"--out-float: {image.shape} float32, digest {line['image_digest']}, PNG within {worst * 255:.2f}/255")


def read_nrrd(path):
    """A gzip-encoded uint8 NRRD as a z, y, x array (the engine's header)."""
    data = path.read_bytes()
    header, body = data.split(b"\n\n", 1)
    fields = dict(line.split(": ", 1) for line in header.decode().splitlines()[1:] if ": " in line)
    assert fields["type"] == "uint8" and fields["encoding"] == "gzip", fields
    x, y, z = (int(s) for s in fields["sizes"].split())
    return np.frombuffer(gzip.decompress(body), np.uint8).reshape(z, y, x)


def maximum_is_a_max_projection():
    # Looking down z at the volume, one pixel a voxel: 256 pixels over a view
    # 256 world units high put pixel centres on voxel centres (the volume
    # spans its voxel centres, -127.5..127.5), so every ray runs down one
    # voxel column, and at x2 its samples land on every voxel of it: their
    # maximum is the column's. The transfer function is grey with opacity
    # its value, so a pixel is u * u over black.
    scene = scratch / "mip.toml"
    scene.write_text(
        f'[volume]\npath = "{engine}"\nwindow = [0, 255]\n'
        '[transfer]\npoints = "0:0,0,0,0;1:1,1,1,1"\n'
        '[camera]\neye = [0, 0, 400]\ntarget = [0, 0, 0]\nup = [0, 1, 0]\n'
        'projection = "orthographic"\nview_height = 256\nsize = [256, 256]\n'
        '[sampling]\nblend = "maximum"\noversample = 2\n'
    )
    npy = scratch / "mip.npy"
    render("--scene", str(scene), "--out", str(scratch / "mip.png"), "--out-float", str(npy))
    image = np.load(npy)
    volume = read_nrrd(engine)
    u = volume.max(axis=0).astype(np.float64) / 255  # y, x
    # Image rows run top down, world y up; columns run along x.
    expected = (u * u)[::-1, :]
    worst = np.abs(image[..., 0] - expected).max()
    assert worst <= 1 / 255, f"maximum is {worst} from NumPy's max projection"
    print(f"--blend maximum: within {worst:.2e} of NumPy's max projection of the voxel columns")


out_float_round_trips()
maximum_is_a_max_projection()
