#!/usr/bin/env python3
"""voxcast against VTK's volume mappers on the same machine, in the same run.

Run through scripts/bench-vtk.sh, which makes the venv (vtk, numpy) and builds
voxcast. For each scene (the 128^3 Marschner-Lobb signal with `rings`, the
engine CT with `ramp`, and two where rays go deep: the engine CT and the MRI
head with a translucent transfer function) it renders the same volume, transfer function, camera,
image size and sample distance with voxcast (`render --frames K+1 --json`, one
process per method per round, the first frame dropped) and with VTK's
vtkFixedPointVolumeRayCastMapper (CPU) and vtkGPUVolumeRayCastMapper (OpenGL,
here Mesa llvmpipe through headless EGL), interleaved over R rounds, and
reports per-frame medians, VTK / voxcast ratios and the images' differences.
voxcast's probe (`render --probe`) runs in the same rounds: its samples per
second are the limit voxcast's are given as a share of.

Only rendering is timed on both sides: voxcast's `frame_ms` is the wall clock
of PreparedScene::frame (dispatch, wait, readback of the float image and the
sample counts), after the volume upload and pipeline creation; VTK's is the
wall clock of RenderWindow.Render() + WaitForCompletion() (glFinish) after a
warm-up render in every round, with the volume, tables and shaders prepared.
"""

import argparse
import gzip
import json
import math
import os
import platform
import shlex
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
import vtk  # noqa: E402
from vtkmodules.util import numpy_support  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
VOXCAST = Path(os.environ.get("VOXCAST_BIN", ROOT / "target" / "release" / "voxcast"))

# voxcast's presets (src/transfer.rs): x across the window, rgba, opacity per voxel length.
PRESETS = {
    "rings": [
        (0.0, (0.0, 0.0, 0.0, 0.0)),
        (0.38, (0.1, 0.3, 1.0, 0.0)),
        (0.5, (1.0, 0.85, 0.3, 0.7)),
        (0.62, (1.0, 0.2, 0.1, 0.0)),
        (1.0, (1.0, 0.2, 0.1, 0.0)),
    ],
    "ramp": [
        (0.0, (0.0, 0.0, 0.0, 0.0)),
        (0.15, (0.6, 0.3, 0.2, 0.0)),
        (0.5, (0.9, 0.7, 0.5, 0.2)),
        (1.0, (1.0, 1.0, 0.95, 0.8)),
    ],
}
# Not a voxcast preset: passed to voxcast as points. Translucent, so rays go
# deep: opacity 0 up to value 60 of 255, 0.05 at 110, 0.4 at 255; grey ramp.
PRESETS["translucent"] = [
    (0.0, (0.0, 0.0, 0.0, 0.0)),
    (60 / 255, (60 / 255, 60 / 255, 60 / 255, 0.0)),
    (110 / 255, (110 / 255, 110 / 255, 110 / 255, 0.05)),
    (1.0, (1.0, 1.0, 1.0, 0.4)),
]
VOXCAST_PRESETS = {"rings", "ramp"}


def voxcast_tf(name):
    """voxcast's --tf for a transfer function of PRESETS: its name or its points."""
    if name in VOXCAST_PRESETS:
        return name
    return ";".join(f"{x:.6g}:{r:.6g},{g:.6g},{b:.6g},{a:.6g}" for x, (r, g, b, a) in PRESETS[name])

# voxcast's probes (`render --probe`): name -> flags, and how the report names them.
PROBES = {"probe": [], "probe over quads": ["--quads", "on"]}
PROBE_TEXTS = {
    "probe": "probe (`render --probe`: the same rays, every sample's 8 volume loads and a max; no skipping or "
             "termination)",
    "probe over quads": "probe over quad texels (`render --probe --quads on`: a fresh cell is 2 loads, as "
                        "voxcast's cells on lavapipe)",
}

MAPPERS = {
    "vtk-fixed-point": "vtkFixedPointVolumeRayCastMapper (CPU)",
    "vtk-gpu": "vtkGPUVolumeRayCastMapper (OpenGL)",
}


def log(*args):
    print("bench-vtk:", *args, file=sys.stderr, flush=True)


# ---------------------------------------------------------------- volumes


def marschner_lobb(n):
    """src/volume/synthetic.rs: f64 on [-1, 1]^3 (x fastest), stored as f32."""
    c = -1.0 + 2.0 * np.arange(n, dtype=np.float64) / (n - 1)
    z, y, x = np.meshgrid(c, c, c, indexing="ij")  # array [k, j, i]
    f_m, alpha = 6.0, 0.25
    r = np.sqrt(x * x + y * y)
    rho_r = np.cos(2.0 * math.pi * f_m * np.cos(math.pi * r / 2.0))
    v = ((1.0 - np.sin(math.pi * z / 2.0)) + alpha * (1.0 + rho_r)) / (2.0 * (1.0 + alpha))
    return v.astype(np.float32)


def read_nrrd(path):
    """The NRRD subset of ../shared/data: raw or gzip, uint8/uint16/float."""
    data = Path(path).read_bytes()
    end = data.index(b"\n\n")
    header = {}
    for line in data[:end].decode("ascii").splitlines()[1:]:
        if line.startswith("#") or ":" not in line:
            continue
        key, value = line.split(":", 1)
        header[key.strip().lower()] = value.strip("= ").strip()
    if "data file" in header:
        raise SystemExit(f"{path}: detached NRRD data is not supported here")
    payload = data[end + 2 :]
    if header.get("encoding", "raw") in ("gzip", "gz"):
        payload = gzip.decompress(payload)
    elif header.get("encoding", "raw") != "raw":
        raise SystemExit(f"{path}: NRRD encoding {header['encoding']} is not supported here")
    types = {
        "uint8": "u1", "uchar": "u1", "unsigned char": "u1",
        "uint16": "u2", "ushort": "u2", "unsigned short": "u2",
        "float": "f4", "float32": "f4",
    }
    kind = types[header["type"]]
    endian = ">" if header.get("endian") == "big" else "<"
    sizes = [int(s) for s in header["sizes"].split()]
    spacing = [float(s) for s in header.get("spacings", "1 1 1").split()]
    voxels = np.frombuffer(payload, dtype=endian + kind, count=int(np.prod(sizes)))
    return voxels.reshape(sizes[::-1]).astype("=" + kind), spacing


# ---------------------------------------------------------------- scene


class Scene:
    def __init__(self, name, volume, spacing, tf, window, voxcast_volume_args, description):
        self.name = name
        self.volume = volume  # array [z, y, x]
        self.spacing = spacing
        self.tf = tf
        self.window = window
        self.voxcast_volume_args = voxcast_volume_args
        self.description = description

    @property
    def dims(self):
        return list(self.volume.shape[::-1])

    def extent(self):
        return [(d - 1) * s for d, s in zip(self.dims, self.spacing)]

    def camera(self, azimuth=30.0, elevation=45.0, fov=30.0):
        """Camera::orbit (src/camera.rs): perspective, z up, framing the box of voxel centres."""
        radius = 0.5 * math.sqrt(sum(e * e for e in self.extent()))
        az, el = math.radians(azimuth), math.radians(elevation)
        direction = (math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el))
        distance = 1.05 * radius / math.sin(0.5 * math.radians(fov))
        return {"eye": [d * distance for d in direction], "target": [0.0, 0.0, 0.0], "up": [0.0, 0.0, 1.0], "fov": fov}


# ---------------------------------------------------------------- VTK


class VtkRenderer:
    """One mapper, one offscreen render window, the scene prepared once."""

    def __init__(self, kind, scene, size, oversample):
        self.kind = kind
        self.scene = scene
        image = vtk.vtkImageData()
        image.SetDimensions(*scene.dims)
        image.SetSpacing(*scene.spacing)
        image.SetOrigin(*[-0.5 * e for e in scene.extent()])  # voxcast centres the box of voxel centres
        self._flat = np.ascontiguousarray(scene.volume).ravel()  # x fastest, as VTK's
        scalars = numpy_support.numpy_to_vtk(self._flat, deep=0)
        scalars.SetName("scalars")
        image.GetPointData().SetScalars(scalars)
        self.image = image

        lo, hi = scene.window
        color = vtk.vtkColorTransferFunction()
        opacity = vtk.vtkPiecewiseFunction()
        for x, (r, g, b, a) in PRESETS[scene.tf]:
            color.AddRGBPoint(lo + x * (hi - lo), r, g, b)
            opacity.AddPoint(lo + x * (hi - lo), a)
        prop = vtk.vtkVolumeProperty()
        prop.SetColor(color)
        prop.SetScalarOpacity(opacity)
        prop.SetInterpolationTypeToLinear()
        prop.ShadeOff()
        # Opacity is given per voxel length; VTK corrects it to its sample
        # distance with 1 - (1 - a)^(d / unit), baked into its tables.
        unit = min(scene.spacing)
        prop.SetScalarOpacityUnitDistance(unit)

        if kind == "vtk-fixed-point":
            mapper = vtk.vtkFixedPointVolumeRayCastMapper()
            mapper.SetInteractiveSampleDistance(unit / oversample)
        else:
            mapper = vtk.vtkGPUVolumeRayCastMapper()
            mapper.SetUseJittering(0)
            mapper.SetLockSampleDistanceToInputSpacing(0)
        mapper.SetInputData(image)
        mapper.SetBlendModeToComposite()
        mapper.SetAutoAdjustSampleDistances(0)
        mapper.SetSampleDistance(unit / oversample)
        mapper.SetImageSampleDistance(1.0)
        self.mapper = mapper

        volume = vtk.vtkVolume()
        volume.SetMapper(mapper)
        volume.SetProperty(prop)
        ren = vtk.vtkRenderer()
        ren.SetBackground(0.0, 0.0, 0.0)
        ren.AddVolume(volume)
        cam_spec = scene.camera()
        cam = ren.GetActiveCamera()
        cam.SetPosition(*cam_spec["eye"])
        cam.SetFocalPoint(*cam_spec["target"])
        cam.SetViewUp(*cam_spec["up"])
        cam.SetViewAngle(cam_spec["fov"])  # vertical, as voxcast's
        ren.ResetCameraClippingRange()
        win = vtk.vtkRenderWindow()
        win.SetOffScreenRendering(1)
        win.SetMultiSamples(0)
        win.SetSize(size, size)
        win.AddRenderer(ren)
        self.ren, self.win, self.volume_actor = ren, win, volume

    def render(self):
        """One frame, timed: Render() and glFinish."""
        started = time.perf_counter()
        self.win.Render()
        self.win.WaitForCompletion()
        return (time.perf_counter() - started) * 1e3

    def capabilities(self):
        text = self.win.ReportCapabilities()
        keep = [line.strip() for line in text.splitlines() if line.startswith(("OpenGL renderer", "OpenGL version", "OpenGL vendor"))]
        return {"window_class": self.win.GetClassName(), "lines": keep}

    def snapshot(self, path):
        """The frame as 8-bit RGB, rows bottom-up (VTK's order), also written as a PNG."""
        grab = vtk.vtkWindowToImageFilter()
        grab.SetInput(self.win)
        grab.SetInputBufferTypeToRGB()
        grab.ReadFrontBufferOff()
        grab.Update()
        writer = vtk.vtkPNGWriter()
        writer.SetFileName(str(path))
        writer.SetInputConnection(grab.GetOutputPort())
        writer.Write()
        return image_to_array(grab.GetOutput())


def image_to_array(image):
    w, h, _ = image.GetDimensions()
    scalars = image.GetPointData().GetScalars()
    a = numpy_support.vtk_to_numpy(scalars).reshape(h, w, -1)
    return a[:, :, :3].astype(np.float64) / 255.0


def read_png(path):
    reader = vtk.vtkPNGReader()
    reader.SetFileName(str(path))
    reader.Update()
    return image_to_array(reader.GetOutput())


def write_png(array, path):
    """An [h, w, 3] array in [0, 1], rows bottom-up, as an 8-bit PNG."""
    h, w, _ = array.shape
    data = np.ascontiguousarray((np.clip(array, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8).reshape(-1, 3))
    image = vtk.vtkImageData()
    image.SetDimensions(w, h, 1)
    scalars = numpy_support.numpy_to_vtk(data, deep=1)
    image.GetPointData().SetScalars(scalars)
    writer = vtk.vtkPNGWriter()
    writer.SetFileName(str(path))
    writer.SetInputData(image)
    writer.Write()


def difference(a, b):
    d = np.abs(a - b)
    return {
        "rmse": [float(x) for x in np.sqrt((d**2).mean(axis=(0, 1)))],
        "mean_abs": float(d.mean()),
        "max_abs": float(d.max()),
        "p99_abs": float(np.percentile(d.max(axis=2), 99.0)),
        "pixels_above_4_255": float((d.max(axis=2) > 4.0 / 255.0 + 1e-9).mean()),
    }


# ---------------------------------------------------------------- voxcast


def voxcast(args, env_extra=None, check=True):
    env = dict(os.environ)
    env.update(env_extra or {})
    run = subprocess.run([str(VOXCAST), *args], capture_output=True, text=True, env=env, check=False)
    if check and run.returncode != 0:
        raise SystemExit(f"voxcast {' '.join(args)} failed ({run.returncode}):\n{run.stderr}")
    return run


def voxcast_json(args, env_extra=None):
    run = voxcast([*args, "--json"], env_extra)
    return json.loads(run.stdout.strip().splitlines()[-1]), run.stderr


def check_frames_flag(work):
    """`render --frames K`: K frames timed, medians over frames 2..K."""
    png = str(work / "frames-check.png")
    for backend, k in (("gpu", 3), ("cpu", 2)):
        d, _ = voxcast_json(["render", "--backend", backend, "--ml-size", "16", "--size", "24x16", "--frames", str(k), "--out", png])
        assert d["frames"] == k and len(d["frame_ms"]) == k, d
        assert all(ms > 0 for ms in d["frame_ms"]), d
        assert abs(d["first_frame_ms"] - d["frame_ms"][0]) < 1e-9, d
        assert abs(d["median_frame_ms"] - statistics.median(d["frame_ms"][1:])) < 1e-9, d
        if backend == "gpu":
            assert d["prepare_ms"] is not None and d["prepare_ms"] > 0, d
            if d["frame_gpu_ms"] is not None:
                assert len(d["frame_gpu_ms"]) == k and d["median_gpu_ms"] > 0, d
        else:
            assert d["prepare_ms"] is None and d["frame_gpu_ms"] is None and d["median_gpu_ms"] is None, d
    bad = voxcast(["render", "--frames", "0", "--out", png], check=False)
    assert bad.returncode == 2, bad
    log("check: render --frames reports K frames and the medians of frames 2..K (gpu and cpu); --frames 0 is refused")


def check_same_volume(scene, work, voxcast_native_args):
    """voxcast renders the numpy volume (as a raw file) and its own volume to the same PNG."""
    raw = work / f"{scene.name}-numpy.raw"
    scene.volume.astype("<" + scene.volume.dtype.str[1:]).tofile(raw)
    kind = {"float32": "float32", "uint8": "uint8", "uint16": "uint16"}[str(scene.volume.dtype)]
    common = ["render", "--size", "128x128", "--oversample", "5", "--correction", "pow", "--tf", voxcast_tf(scene.tf),
              "--window", f"{scene.window[0]},{scene.window[1]}"]
    a, b = work / f"{scene.name}-native.png", work / f"{scene.name}-numpy.png"
    voxcast([*common, *voxcast_native_args, "--out", str(a)], {"VOXCAST_VALIDATION": "0"})
    voxcast([*common, "--volume", str(raw), "--dims", "x".join(map(str, scene.dims)), "--type", kind,
             "--spacing", ",".join(map(str, scene.spacing)), "--out", str(b)], {"VOXCAST_VALIDATION": "0"})
    same = a.read_bytes() == b.read_bytes()
    diff = float(np.abs(read_png(a) - read_png(b)).max())
    raw.unlink()
    return {"identical_png": same, "max_abs": diff}


# ---------------------------------------------------------------- report


def spread(values):
    return f"{min(values):.0f}-{max(values):.0f}" if values else "-"


def fmt_ratio(rounds):
    if not rounds:
        return "-"
    return f"{statistics.median(rounds):.2f} ({min(rounds):.2f}-{max(rounds):.2f})"


def machine_info():
    cpu = "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem = "?"
    try:
        kb = int(Path("/proc/meminfo").read_text().split()[1])
        mem = f"{kb / 2**20:.0f} GiB"
    except (OSError, ValueError, IndexError):
        pass
    os_name = "?"
    try:
        for line in Path("/etc/os-release").read_text().splitlines():
            if line.startswith("PRETTY_NAME="):
                os_name = line.split("=", 1)[1].strip('"')
    except OSError:
        pass
    return f"{os_name}; {platform.machine()}; {os.cpu_count()} cores ({cpu}); {mem} RAM"


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rounds", type=int, default=5, help="interleaved rounds (default 5)")
    parser.add_argument("--frames", type=int, default=10, help="timed frames per renderer per round, after the first (default 10)")
    parser.add_argument("--size", type=int, default=512, help="image side in pixels (default 512)")
    parser.add_argument("--oversample", type=int, default=5, help="samples per voxel length (default 5)")
    parser.add_argument("--methods", default="none,pow,table,polyfit", help="voxcast corrections to time")
    parser.add_argument("--scenes", default="ml,engine,translucent,mri",
                        help="ml (128^3 Marschner-Lobb, rings), engine (CT, ramp), translucent (the engine CT, translucent), "
                             "mri (the MRI head, translucent)")
    parser.add_argument("--ml-size", type=int, default=128)
    parser.add_argument("--engine", default=str(ROOT.parent / "shared" / "data" / "engine.nrrd"))
    parser.add_argument("--mri", default=str(ROOT.parent / "shared" / "data" / "mri_head.nrrd"))
    parser.add_argument("--out", default=str(ROOT / "target" / "bench-vtk"), help="report folder")
    parser.add_argument("--quick", action="store_true", help="one small round (1 round, 2 frames, 128x128): a smoke test")
    parser.add_argument("--command-line", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.quick:
        args.rounds, args.frames, args.size = 1, 2, 128
    if args.rounds < 1 or args.frames < 1 or args.size < 1:
        parser.error("--rounds, --frames and --size must be positive")
    methods = [m for m in args.methods.split(",") if m]
    out = Path(args.out)
    images = out / "images"
    work = out / "work"
    images.mkdir(parents=True, exist_ok=True)
    work.mkdir(parents=True, exist_ok=True)
    command_line = args.command_line or " ".join(shlex.quote(a) for a in sys.argv)

    check_frames_flag(work)

    scenes = []
    for name in args.scenes.split(","):
        if name == "ml":
            n = args.ml_size
            scene = Scene("ml", marschner_lobb(n), [1.0, 1.0, 1.0], "rings", [0.0, 1.0], ["--ml-size", str(n)],
                          f"{n}^3 Marschner-Lobb (float32), `rings` over [0, 1]")
        elif name == "engine":
            volume, spacing = read_nrrd(args.engine)
            lo, hi = float(volume.min()), float(volume.max())
            scene = Scene("engine", volume, spacing, "ramp", [lo, hi], ["--volume", args.engine],
                          f"engine CT {'x'.join(map(str, volume.shape[::-1]))} ({volume.dtype}), `ramp` over the data range [{lo:g}, {hi:g}]")
        elif name in ("translucent", "mri"):
            path = args.engine if name == "translucent" else args.mri
            volume, spacing = read_nrrd(path)
            what = "engine CT" if name == "translucent" else "MRI head"
            scene = Scene(name, volume, spacing, "translucent", [0.0, 255.0], ["--volume", path],
                          f"{what} {'x'.join(map(str, volume.shape[::-1]))} ({volume.dtype}), translucent over [0, 255] "
                          "(opacity 0 up to 60, 0.05 at 110, 0.4 at 255; grey ramp): rays go deep")
        else:
            parser.error(f"unknown scene {name}")
        scene.same_volume = check_same_volume(scene, work, scene.voxcast_volume_args)
        same = scene.same_volume
        verdict = "the same PNG" if same["identical_png"] else f"PNGs differing by up to {same['max_abs']:.4f}"
        log(f"check: {scene.name}: voxcast's own volume and the numpy volume give {verdict}")
        scenes.append(scene)

    devices = voxcast(["devices"]).stdout.strip().splitlines()
    voxcast_device = devices[0] if devices else "?"
    voxcast_version = voxcast(["--version"]).stdout.strip()
    try:
        git = subprocess.run(["git", "-C", str(ROOT), "describe", "--always", "--dirty"], capture_output=True, text=True, check=False).stdout.strip()
    except OSError:
        git = "?"

    # VTK renderers, prepared once (volume upload, tables, shaders: the warm-up render).
    renderers, vtk_notes = {}, []
    for scene in scenes:
        for kind in MAPPERS:
            try:
                r = VtkRenderer(kind, scene, args.size, args.oversample)
                first = r.render()
                if kind == "vtk-gpu" and not r.mapper.IsRenderSupported(r.win, r.volume_actor.GetProperty()):
                    raise RuntimeError("vtkGPUVolumeRayCastMapper.IsRenderSupported() is false on this context")
                if r.snapshot(work / f"{scene.name}-{kind}-first.png").max() == 0.0:
                    raise RuntimeError("the first frame is all black")
                log(f"vtk: {scene.name} {kind}: first render {first:.0f} ms")
                renderers[(scene.name, kind)] = r
            except Exception as e:  # noqa: BLE001 - report and go on with the other mapper
                vtk_notes.append(f"{kind} on {scene.name} could not run: {e}")
                log(f"vtk: {scene.name} {kind} FAILED: {e}")
    gl = next(iter(renderers.values())).capabilities() if renderers else {"window_class": "-", "lines": []}

    # times[(scene, renderer)] = list per round of lists of frame ms
    times, gpu_times, samples, voxcast_first = {}, {}, {}, {}
    probes, probe_samples = {}, {}  # per (scene, probe): per round the probe's frame ms; per scene its samples
    base_args = ["render", "--size", f"{args.size}x{args.size}", "--oversample", str(args.oversample)]
    loads = [os.getloadavg()[0]]

    def run_voxcast(rnd, scene):
        tf_args = ["--tf", voxcast_tf(scene.tf), "--window", f"{scene.window[0]},{scene.window[1]}"]
        for method in methods:
            png = images / f"{scene.name}-voxcast-{method}.png"
            d, _ = voxcast_json([*base_args, *scene.voxcast_volume_args, *tf_args, "--correction", method,
                                 "--frames", str(args.frames + 1), "--out", str(png)], {"VOXCAST_VALIDATION": "0"})
            key = (scene.name, f"voxcast {method}")
            times.setdefault(key, []).append(d["frame_ms"][1:])
            gpu_times.setdefault(key, []).extend(d["frame_gpu_ms"][1:] if d["frame_gpu_ms"] else [])
            voxcast_first.setdefault(key, []).append(d["frame_ms"][0])
            samples[key] = d["samples"]
            log(f"round {rnd + 1}/{args.rounds} {scene.name} voxcast {method}: median {statistics.median(d['frame_ms'][1:]):.0f} ms (first {d['frame_ms'][0]:.0f})")
        # The probe: the same rays, every sample's 8 loads and a max (`render --probe`),
        # and the same over quad texels, a cell in 2 loads (`--quads on`).
        for probe, flags in PROBES.items():
            d, _ = voxcast_json([*base_args, *scene.voxcast_volume_args, *tf_args, "--probe", *flags,
                                 "--frames", str(args.frames + 1), "--out", str(work / f"{scene.name}-probe.png")],
                                {"VOXCAST_VALIDATION": "0"})
            probes.setdefault((scene.name, probe), []).append(d["frame_ms"][1:])
            probe_samples[scene.name] = d["samples"]
            log(f"round {rnd + 1}/{args.rounds} {scene.name} voxcast {probe}: median {statistics.median(d['frame_ms'][1:]):.0f} ms")

    def run_vtk(rnd, scene):
        for kind in MAPPERS:
            r = renderers.get((scene.name, kind))
            if r is None:
                continue
            r.render()  # warm-up, not timed
            frame_ms = [r.render() for _ in range(args.frames)]
            times.setdefault((scene.name, kind), []).append(frame_ms)
            log(f"round {rnd + 1}/{args.rounds} {scene.name} {kind}: median {statistics.median(frame_ms):.0f} ms")

    for rnd in range(args.rounds):
        for scene in scenes:
            # Odd rounds run VTK first, so that a drift in the machine's load
            # does not always favour the same side.
            if rnd % 2 == 0:
                run_voxcast(rnd, scene)
                run_vtk(rnd, scene)
            else:
                run_vtk(rnd, scene)
                run_voxcast(rnd, scene)
        loads.append(os.getloadavg()[0])

    # Images: voxcast's last round's PNGs, VTK's last frame.
    diffs = {}
    for scene in scenes:
        vtk_images = {}
        for kind in MAPPERS:
            r = renderers.get((scene.name, kind))
            if r is not None:
                vtk_images[kind] = r.snapshot(images / f"{scene.name}-{kind}.png")
        vox_images = {m: read_png(images / f"{scene.name}-voxcast-{m}.png") for m in methods}
        for m, vimg in vox_images.items():
            for kind, kimg in vtk_images.items():
                diffs[(scene.name, f"voxcast {m}", kind)] = difference(vimg, kimg)
                if m == "pow":
                    write_png(np.clip(4.0 * np.abs(vimg - kimg), 0, 1), images / f"{scene.name}-diff-x4-voxcast-pow-vs-{kind}.png")
        if len(vtk_images) == 2:
            diffs[(scene.name, "vtk-fixed-point", "vtk-gpu")] = difference(vtk_images["vtk-fixed-point"], vtk_images["vtk-gpu"])

    # ---- the report
    lines = []
    say = lines.append
    say("# voxcast vs VTK, same machine, same run")
    say("")
    say(f"- command: `{command_line}`")
    say(f"- date: {time.strftime('%Y-%m-%d %H:%M:%S %Z')}")
    say(f"- machine: {machine_info()}")
    origin = "built from this tree" if "VOXCAST_BIN" not in os.environ else "given by VOXCAST_BIN; this tree"
    say(f"- voxcast: {VOXCAST} ({voxcast_version}; {origin}: {git})")
    say(f"- voxcast device: {voxcast_device}")
    say(f"- VTK {vtk.vtkVersion.GetVTKVersion()} (PyPI wheel), numpy {np.__version__}, Python {platform.python_version()}; "
        f"render window {gl['window_class']}; " + "; ".join(gl["lines"]))
    say(f"- settings: {args.size}x{args.size}, perspective, orbit camera (azimuth 30, elevation 45, fov 30), "
        f"x{args.oversample} oversampling (sample distance = voxel spacing / {args.oversample}; VTK SampleDistance "
        f"{1.0 / args.oversample:g}, AutoAdjustSampleDistances off, ScalarOpacityUnitDistance 1 voxel, ImageSampleDistance 1), "
        "trilinear, no shading, black background")
    say(f"- {args.rounds} interleaved round(s); in each, per scene: voxcast (one process per method, `render --frames {args.frames + 1}`, "
        f"first frame dropped) and each VTK mapper (one warm-up render, then {args.frames} timed frames); voxcast first in "
        "odd-numbered rounds, VTK first in even-numbered ones. Ratios: per round, the VTK median over the voxcast median of that round; "
        "the table gives their median and range over rounds")
    say(f"- 1-minute load average before the first round and after each: {', '.join(f'{x:.2f}' for x in loads)} "
        "(the machine is shared; other work on its cores slows both sides)")
    say("- timed on both sides: rendering only. voxcast: wall clock of one `PreparedScene::frame` (dispatch, wait, readback "
        "of the float image and sample counts; validation off), after the volume upload and pipeline build; "
        "VTK: `Render()` + `WaitForCompletion()` (glFinish), with the volume, tables and shaders already prepared")
    for note in vtk_notes:
        say(f"- **did not run:** {note}")
    say("")
    for scene in scenes:
        say(f"## {scene.name}: {scene.description}")
        say("")
        sv = scene.same_volume
        say("Volume check: voxcast rendering its own volume and the numpy volume VTK gets (as a raw file): "
            + ("identical PNGs." if sv["identical_png"] else f"PNGs differ by up to {sv['max_abs']:.4f}."))
        say("")
        vtk_kinds = [k for k in MAPPERS if (scene.name, k) in times]
        head = "| renderer | median ms/frame | per-round medians | GPU timestamp ms |" + "".join(
            f" {k} / this (median of rounds, range) |" for k in vtk_kinds)
        say(head)
        say("|---" * (4 + len(vtk_kinds)) + "|")
        keys = [(scene.name, f"voxcast {m}") for m in methods] + [(scene.name, k) for k in vtk_kinds]
        for key in keys:
            rounds = times.get(key, [])
            flat = [ms for r in rounds for ms in r]
            medians = [statistics.median(r) for r in rounds]
            gpu = gpu_times.get(key, [])
            row = f"| {key[1]} | {statistics.median(flat):.1f} | {spread(medians)} | {statistics.median(gpu):.1f} |" if gpu else \
                f"| {key[1]} | {statistics.median(flat):.1f} | {spread(medians)} | - |"
            for k in vtk_kinds:
                if key[1].startswith("voxcast"):
                    ratios = [statistics.median(a) / statistics.median(b) for a, b in zip(times[(scene.name, k)], rounds)]
                    row += f" {fmt_ratio(ratios)} |"
                else:
                    row += " - |"
            say(row)
        firsts = [f"{key[1].split()[1]} {statistics.median(voxcast_first[key]):.0f}" for key in keys if key in voxcast_first]
        say("")
        say(f"voxcast's first frame (dropped; median over rounds, ms): {', '.join(firsts)}. "
            f"Samples per frame (voxcast): " + ", ".join(f"{k[1].split()[1]} {samples[k]}" for k in keys if k in samples) + ".")
        if vtk_kinds:
            fastest = min(vtk_kinds, key=lambda k: statistics.median([ms for r in times[(scene.name, k)] for ms in r]))
            say(f"Fastest VTK mapper here: {fastest}. A ratio above 1 means voxcast is faster.")
            bar = []
            for m in methods:
                ratios = [statistics.median(a) / statistics.median(b)
                          for a, b in zip(times[(scene.name, fastest)], times[(scene.name, f"voxcast {m}")])]
                bar.append(f"{m} {statistics.median(ratios):.2f}x ({'met' if statistics.median(ratios) >= 3.0 else 'not met'})")
            say(f"Against the bar (voxcast at least 3x faster per frame than VTK's fastest mapper): {'; '.join(bar)}.")
        for probe, what in PROBE_TEXTS.items():
            if (scene.name, probe) not in probes:
                continue
            shares = []
            for m in methods:
                # Per round: voxcast's samples/s over the probe's, both from that round's medians.
                per_round = [(samples[(scene.name, f"voxcast {m}")] / statistics.median(v)) /
                             (probe_samples[scene.name] / statistics.median(p))
                             for v, p in zip(times[(scene.name, f"voxcast {m}")], probes[(scene.name, probe)])]
                shares.append(f"{m} {100 * statistics.median(per_round):.0f}%")
            flat = [ms for r in probes[(scene.name, probe)] for ms in r]
            say(f"The {what}: {statistics.median(flat):.1f} ms per frame, {probe_samples[scene.name]} samples, "
                f"{probe_samples[scene.name] / statistics.median(flat) / 1e3:.0f} M samples/s. voxcast's samples/s as a share "
                f"of the probe's (median of rounds): {'; '.join(shares)}.")
        say("")
        say("Image differences (8-bit RGB in [0, 1] units; per-channel RMSE; max and 99th percentile of the per-pixel max |difference|; share of pixels differing by more than 4/255):")
        say("")
        say("| image A | image B | RMSE R | RMSE G | RMSE B | mean abs | max abs | p99 abs | pixels > 4/255 |")
        say("|---|---|---|---|---|---|---|---|---|")
        for (sname, a, b), d in diffs.items():
            if sname != scene.name:
                continue
            r, g, bb = d["rmse"]
            say(f"| {a} | {b} | {r:.4f} | {g:.4f} | {bb:.4f} | {d['mean_abs']:.4f} | {d['max_abs']:.3f} | {d['p99_abs']:.3f} | {100 * d['pixels_above_4_255']:.2f}% |")
        say("")
    say("## What differs between the renderers")
    say("")
    say("- Opacity correction: VTK bakes `1 - (1 - a)^(d/unit)` into its opacity table (voxcast's `table`; `pow` is the same formula per sample); "
        "`none` composites the per-voxel opacity uncorrected (too opaque at x5), `polyfit` is Lee & Newman's per-segment factor.")
    say("- Early termination: voxcast stops a ray once its opacity reaches 0.99, tested after whole voxel segments (every N samples). "
        "VTK fixed-point: after every sample, once the remaining transparency (15-bit fixed point) falls below 255/32768, i.e. opacity above 0.9922. "
        "VTK GPU: after every sample, once opacity exceeds 1 - 1/255 = 0.9961.")
    say("- Sampling: voxcast samples from each ray's box entry at multiples of d0/N; VTK's fixed-point mapper casts in voxel space with "
        "15-bit fixed-point colour and opacity and skips empty space with a min-max volume; VTK's GPU mapper samples a 3D texture with the "
        "driver's trilinear filtering from the box's front faces (jittering off). Sample positions differ, so the images cannot be identical.")
    say("- Output: both composite front to back over black, no gamma; VTK's frame is read from its 8-bit framebuffer, voxcast's PNG is its float image rounded to 8 bits.")
    say("")
    report = "\n".join(lines)
    (out / "report.md").write_text(report + "\n")
    raw = {
        "command": command_line,
        "times_ms": {f"{s}/{r}": v for (s, r), v in times.items()},
        "voxcast_gpu_ms": {f"{s}/{r}": v for (s, r), v in gpu_times.items()},
        "voxcast_first_frame_ms": {f"{s}/{r}": v for (s, r), v in voxcast_first.items()},
        "voxcast_samples": {f"{s}/{r}": v for (s, r), v in samples.items()},
        "probe_ms": {f"{scene} {probe}": ms for (scene, probe), ms in probes.items()},
        "probe_samples": probe_samples,
        "differences": {f"{s}/{a}/{b}": d for (s, a, b), d in diffs.items()},
        "vtk_notes": vtk_notes,
        "load_average_1min": loads,
    }
    (out / "results.json").write_text(json.dumps(raw, indent=1) + "\n")
    print(report)
    log(f"wrote {out / 'report.md'}, {out / 'results.json'} and the images in {images}")


if __name__ == "__main__":
    main()
