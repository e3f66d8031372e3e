"""The package against the command line: the same scenes give the same
images and reports."""

import json

import numpy as np
import pytest
from PIL import Image

import voxcast

from conftest import ROOT

ENGINE_SCENE = ROOT / "examples" / "scenes" / "engine.toml"


def test_a_scene_file_renders_as_the_command_line_renders_it(cli, renderer, tmp_path):
    out = tmp_path / "engine"
    cli("render", "--scene", ENGINE_SCENE, "--size", "160x120", "--out", out.with_suffix(".png"),
        "--out-float", out.with_suffix(".npy"))
    from_cli = np.load(out.with_suffix(".npy"))
    from_python = renderer.render_scene(ENGINE_SCENE, size=(160, 120))
    assert from_python.shape == from_cli.shape == (120, 160, 4)
    difference = np.abs(from_python - from_cli).max()
    print(f"engine scene, Python against the command line: max |difference| {difference:.3g}")
    assert difference <= 1e-6


def test_an_array_renders_as_the_command_line_renders_its_file(cli, renderer, engine, tmp_path):
    volume, spacing, path = engine
    keys = ["--tf", "ramp", "--oversample", "3", "--correction", "table", "--projection", "orthographic",
            "--azimuth", "70", "--elevation", "-10", "--size", "96x80", "--lighting", "--crop", "10,200,0,255,20,230"]
    out = tmp_path / "array.npy"
    cli("render", "--volume", path, *keys, "--out", tmp_path / "array.png", "--out-float", out)
    image = renderer.render(volume, spacing=spacing, tf="ramp", oversample=3, correction="table",
                            camera={"projection": "orthographic", "azimuth": 70, "elevation": -10},
                            size=(96, 80), lighting=True, crop=(10, 200, 0, 255, 20, 230))
    assert np.abs(image - np.load(out)).max() <= 1e-6


def test_paraview_presets_projections_and_cuts_render_as_on_the_command_line(cli, renderer, engine, tmp_path):
    volume, _, path = engine
    preset = ROOT / "examples" / "scenes" / "presets" / "cool-to-warm.json"
    cases = [
        (["--paraview", preset], dict(tf=preset)),
        (["--blend", "maximum", "--clip", "1,0,0,20"], dict(blend="maximum", clip=[(1, 0, 0, 20)])),
        (["--gradient-opacity", "0:0;40:1", "--lighting"], dict(gradient_opacity=[(0, 0), (40, 1)], lighting=True)),
        (["--oversample", "auto:0.05", "--correction", "table"], dict(oversample="auto:0.05", correction="table")),
        (["--crop", "30,220,40,200,0,255", "--clip", "0,0.6,0.8,-10", "--termination", "2"],
         dict(crop=(30, 220, 40, 200, 0, 255), clip=[(0, 0.6, 0.8, -10)], termination=2)),
    ]
    for k, (flags, keywords) in enumerate(cases):
        out = tmp_path / f"case{k}.npy"
        cli("render", "--volume", path, "--size", "64x48", *flags, "--out", tmp_path / f"case{k}.png", "--out-float", out)
        image = renderer.render(volume, size=(64, 48), **keywords)
        assert np.abs(image - np.load(out)).max() <= 1e-6, flags


def test_a_memory_budget_renders_in_bricks_the_whole_image(renderer, engine):
    volume = engine[0]
    whole = renderer.render(volume, size=(64, 64))
    bricked = renderer.render(volume, size=(64, 64), memory_budget="4MiB")
    assert np.array_equal(bricked, whole)
    # The budget reaches the bricks: one too small for any brick is refused.
    with pytest.raises(ValueError, match="budget"):
        renderer.render(volume, size=(64, 64), memory_budget=1000)


def test_a_lobster_sized_array_renders_as_its_raw_file(cli, renderer, engine, tmp_path):
    # (34, 120, 120) uint8, cut from a real scan (a strided view: copied once).
    volume = engine[0][40:74, 60:180, 60:180]
    assert volume.shape == (34, 120, 120) and not volume.flags.c_contiguous
    raw = tmp_path / "lobster.raw"
    volume.tofile(raw)
    png = tmp_path / "lobster.png"
    cli("render", "--volume", raw, "--dims", "120x120x34", "--type", "uint8", "--out", png)
    from_cli = np.asarray(Image.open(png).convert("RGB"), dtype=np.int64)
    image = renderer.render(volume)
    # The PNG's rounding (voxcast's Image::to_rgb8): clamp, x 255, round
    # half away from zero (np.round rounds half to even).
    from_python = np.floor(np.clip(image[..., :3], 0, 1) * 255 + 0.5).astype(np.int64)
    difference = np.abs(from_python - from_cli).max()
    print(f"lobster-sized array against its raw file: max |difference| {difference}/255")
    assert difference <= 1


def test_fit_error_is_the_command_lines_report(cli):
    volume = voxcast.marschner_lobb(20)
    keys = dict(oversample=4, size=(24, 24), tf="rings", window=(0, 1))
    report = voxcast.fit_error(volume, **keys)
    printed = cli("fit-error", "--ml-size", "20", "--oversample", "4", "--size", "24x24", "--json")
    assert report == json.loads(printed)


def test_compare_is_the_command_lines_report(cli):
    report = voxcast.compare(voxcast.marschner_lobb(20), size=(24, 24), tf="rings", window=(0, 1))
    printed = json.loads(cli("compare", "--ml-size", "20", "--size", "24x24", "--json"))
    assert report == printed
    assert report["pass"]
