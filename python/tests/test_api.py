"""The package's API on its own: shapes, dtypes, layouts, volumes, errors."""

import os
import subprocess
import sys

import numpy as np
import pytest

import voxcast

DTYPES = ["uint8", "uint16", "int8", "int16", "float32"]


def test_the_five_line_example_renders_512_by_512():
    image = voxcast.render(np.zeros((8, 8, 8), np.uint8))
    assert image.shape == (512, 512, 4)
    assert image.dtype == np.float32
    assert image.flags.c_contiguous


def test_devices_lists_one_chosen_device():
    devices = voxcast.devices()
    assert devices, "no Vulkan device"
    assert sum(d["chosen"] for d in devices) == 1
    assert {"name", "device_type", "driver_name", "api_version"} <= devices[0].keys()


@pytest.mark.parametrize("dtype", DTYPES)
def test_every_dtype_renders_alike_on_the_gpu_and_the_cpu(renderer, dtype):
    signal = voxcast.marschner_lobb(24, dtype)
    assert signal.dtype == np.dtype(dtype) and signal.shape == (24, 24, 24)
    window = (0, np.iinfo(dtype).max if dtype != "float32" else 1)
    report = renderer.compare(signal, tf="rings", window=window, size=(64, 48))
    assert report["pass"], report["difference"]
    assert report["sample_count_mismatches"] == 0
    assert report["settings"]["voxel_type"] == dtype
    gpu = renderer.render(signal, tf="rings", window=window, size=(64, 48))
    cpu = voxcast.render(signal, tf="rings", window=window, size=(64, 48), backend="cpu")
    assert gpu.shape == cpu.shape == (48, 64, 4)
    assert np.abs(gpu - cpu).max() <= report["max_tolerance"]


def test_other_layouts_render_as_their_c_ordered_copy(renderer):
    volume = voxcast.marschner_lobb(20, "uint16")
    keys = dict(tf="rings", window=(0, 65535), size=(40, 40))
    expected = renderer.render(volume, **keys)
    fortran = np.asfortranarray(volume)
    big_endian = volume.astype(">u2")
    strided = np.repeat(volume, 2, axis=2)[:, :, ::2]
    for layout in (fortran, big_endian, strided):
        assert np.array_equal(renderer.render(layout, **keys), expected)


def test_load_volume_reads_nrrd_and_raw_files(tmp_path, engine):
    volume, spacing, _ = engine
    assert volume.shape == (256, 256, 256) and volume.dtype == np.uint8
    assert spacing == (1.0, 1.0, 1.0)
    raw = tmp_path / "box.raw"
    box = np.arange(4 * 3 * 2, dtype="<u2").reshape(2, 3, 4)
    box.tofile(raw)
    read, read_spacing = voxcast.load_volume(raw, dims=(4, 3, 2), type="uint16", spacing=(1, 2, 3))
    assert np.array_equal(read, box) and read_spacing == (1.0, 2.0, 3.0)


def test_spacing_and_keywords_reach_the_scene(renderer):
    volume = voxcast.marschner_lobb(16)
    report = voxcast.fit_error(volume, spacing=(1, 1, 2.5), oversample=3, size=(16, 16), tf="rings", window=(0, 1))
    settings = report["settings"]
    assert settings["spacing"] == [1.0, 1.0, 2.5]
    assert settings["oversample"] == 3 and settings["size"] == [16, 16]


BAD = [
    (lambda: voxcast.render(np.full((4, 4, 4), np.nan, np.float32)), ValueError, "(x 0, y 0, z 0)"),
    (lambda: voxcast.render(np.zeros((4, 4, 4))), ValueError, "float64"),
    (lambda: voxcast.render(np.zeros((4, 4), np.uint8)), ValueError, "3-D"),
    (lambda: voxcast.render(np.zeros((1, 4, 4), np.uint8)), ValueError, "at least 2 voxels"),
    (lambda: voxcast.render(np.zeros((4, 4, 4), np.uint8), colour="red"), ValueError, "unknown field `colour`"),
    (lambda: voxcast.render(np.zeros((4, 4, 4), np.uint8), oversample="auto:2"), ValueError, "outside (0, 1)"),
    (lambda: voxcast.render(np.zeros((4, 4, 4), np.uint8), camera={"azimut": 3}), ValueError, "camera.azimut"),
    (lambda: voxcast.render(np.zeros((4, 4, 4), np.uint8), size=(0, 5)), ValueError, "width 0"),
    (lambda: voxcast.render(np.zeros((4, 4, 4), np.uint8), oversample=1000), ValueError, "oversampling"),
    (lambda: voxcast.render(np.zeros((4, 4, 4), np.uint8), tf="nope"), ValueError, "preset 'nope'"),
    (lambda: voxcast.render(np.zeros((4, 4, 4), np.uint8), tf=np.zeros((3, 4))), ValueError, "bad keyword tf"),
    (lambda: voxcast.render(np.zeros((4, 4, 4), np.uint8), backend="tpu"), ValueError, "tpu"),
    (lambda: voxcast.render(np.zeros((4, 4, 4), np.uint8), memory_budget="lots"), ValueError, "memory budget"),
    (lambda: voxcast.render_scene(spacing=(1, 1, 1)), ValueError, "spacing is for arrays"),
    (lambda: voxcast.render_scene("/no/such/scene.toml"), FileNotFoundError, "/no/such/scene.toml"),
    (lambda: voxcast.load_volume("/no/such/volume.nrrd"), FileNotFoundError, "volume.nrrd"),
    (lambda: voxcast.load_volume("/"), OSError, "/"),
    (lambda: voxcast.load_volume("/dev/null", dims=(2, 2, 2)), ValueError, "type="),
    (lambda: voxcast.Renderer(device="no such device"), RuntimeError, "no device matches"),
]


@pytest.mark.parametrize("call, error, words", BAD, ids=[b[2] for b in BAD])
def test_bad_input_raises_with_a_message(call, error, words):
    with pytest.raises(error) as raised:
        call()
    assert words in str(raised.value)


def test_no_vulkan_driver_is_a_runtime_error_with_the_command_lines_message(cli_path, tmp_path):
    # With no driver manifest the loader finds no device; the interpreter lives on.
    env = {**os.environ, "VK_ICD_FILENAMES": str(tmp_path / "none.json"), "VK_DRIVER_FILES": str(tmp_path / "none.json")}
    script = "import voxcast\ntry:\n    voxcast.Renderer()\nexcept RuntimeError as e:\n    print(e)\n"
    python = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env)
    assert python.returncode == 0, python.stderr
    message = python.stdout.strip()
    assert message, "Renderer() opened a device without a driver"
    command_line = subprocess.run([cli_path, "render", "--out", tmp_path / "x.png"], capture_output=True, text=True, env=env)
    assert command_line.returncode == 1
    assert message in command_line.stderr, (message, command_line.stderr)
    assert not (tmp_path / "x.png").exists()
