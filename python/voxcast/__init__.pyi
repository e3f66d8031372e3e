"""Types of the voxcast package (the extension module voxcast._voxcast)."""

import os
from typing import Any, Literal, Sequence, TypedDict, Union

import numpy as np
import numpy.typing as npt
from typing_extensions import NotRequired, Unpack, final

__all__ = [
    "Renderer",
    "compare",
    "devices",
    "fit_error",
    "load_volume",
    "marschner_lobb",
    "render",
    "render_scene",
]

__version__: str

#: A volume: shape (Z, Y, X), x fastest as in the files. C-contiguous,
#: aligned, native-order arrays are read in place (do not write them while a
#: render runs); any other array-like is copied once into one that is.
_Volume = npt.NDArray[Union[np.uint8, np.uint16, np.int8, np.int16, np.float32]]
#: An (H, W, 4) float32 image, RGBA, top row first: the colour composited
#: over the background (premultiplied by the opacity with the default black
#: one), and the ray's opacity.
_Image = npt.NDArray[np.float32]
_Path = Union[str, "os.PathLike[str]"]

class _Camera(TypedDict, total=False):
    """The scene file's [camera] keys (world space: the volume's centre at
    the origin, z up)."""

    projection: Literal["perspective", "orthographic"]
    azimuth: float
    elevation: float
    distance: float
    eye: Sequence[float]
    target: Sequence[float]
    up: Sequence[float]
    fov: float
    view_height: float
    size: Sequence[int]
    background: Sequence[float]

class _Lighting(TypedDict, total=False):
    """Blinn-Phong coefficients (unset ones keep their defaults)."""

    ambient: float
    diffuse: float
    specular: float
    shininess: float

class _Scene(TypedDict):
    """The keywords of every render, named as the scene file's keys; unset
    ones keep its defaults (in brackets)."""

    #: World distance between voxel centres along (x, y, z) [1, 1, 1]; arrays only.
    spacing: NotRequired[Sequence[float]]
    #: Raw values at the transfer function's ends [the data's range].
    window: NotRequired[Sequence[float]]
    #: A preset ("ramp" [arrays], "rings"), points "x:r,g,b,a;...", a
    #: ParaView preset file, or an (M, 5) array of x, r, g, b, a (x across the
    #: window in [0, 1], a the opacity per voxel length).
    tf: NotRequired[Union[str, _Path, npt.ArrayLike]]
    #: Opacity times a factor in [0, 1] of the gradient magnitude (raw values
    #: per world unit): (magnitude, factor) points, linear between them.
    gradient_opacity: NotRequired[Sequence[Sequence[float]]]
    #: _Image (width, height) [512, 512].
    size: NotRequired[Sequence[int]]
    camera: NotRequired[_Camera]
    #: N, samples per voxel length [5].
    oversample: NotRequired[Union[int, str]]
    #: none, pow, table, polyfit [polyfit], exact, polyfit-refined, pow-target,
    #: preintegrated.
    correction: NotRequired[str]
    #: Early-termination opacity [0.99]; above 1: never.
    termination: NotRequired[float]
    #: Shading [False]: True, False, or coefficients.
    lighting: NotRequired[Union[bool, _Lighting]]
    #: Jittered ray starts [None: off]: True (seed 0), False, or a seed.
    jitter: NotRequired[Union[bool, int, None]]
    #: Empty-space skipping [True].
    skip_empty: NotRequired[bool]
    #: "exact" [default] or "hardware" (the device's trilinear filter).
    interpolation: NotRequired[Literal["exact", "hardware"]]
    #: "composite" [default], "maximum", "minimum" or "average".
    blend: NotRequired[Literal["composite", "maximum", "minimum", "average"]]
    #: Voxels kept, (x0, x1, y0, y1, z0, z1), inclusive [all].
    crop: NotRequired[Sequence[float]]
    #: At most 6 planes (nx, ny, nz, d), each keeping n.x + d >= 0.
    clip: NotRequired[Sequence[Sequence[float]]]
    #: Device bytes, or "256MiB": the volume renders in bricks that fit.
    memory_budget: NotRequired[Union[int, str]]
    #: Where the frame is computed ["gpu"].
    backend: NotRequired[Literal["gpu", "cpu", "cpu-f64"]]

@final
class Renderer:
    """A Vulkan device that keeps its compiled modules and up to 8 prepared
    scenes (1 GiB of volumes): a render of kept voxels and pipeline only
    uploads a new transfer function and camera. Renders on one Renderer take
    turns; the GIL is released while they run."""

    def __new__(cls, device: Union[int, str, None] = None, validation: Union[bool, None] = None) -> "Renderer":
        """device: an index from devices() or part of a name [the automatic
        choice]; validation: require (True) or refuse (False) the Vulkan
        validation layer [VOXCAST_VALIDATION, else where installed].
        Raises RuntimeError without a Vulkan device."""
    @property
    def device(self) -> dict[str, Any]: ...
    @property
    def validation(self) -> bool: ...
    @property
    def scenes_prepared(self) -> int:
        """Scenes uploaded and compiled so far (a kept one reused adds none)."""
    def render(self, volume: npt.ArrayLike, **scene: Unpack[_Scene]) -> _Image: ...
    def render_scene(self, path: Union[_Path, None] = None, **scene: Unpack[_Scene]) -> _Image: ...
    def compare(
        self,
        volume: npt.ArrayLike,
        *,
        max_tolerance: Union[float, None] = None,
        mean_tolerance: Union[float, None] = None,
        **scene: Unpack[_Scene],
    ) -> dict[str, Any]: ...

def devices() -> list[dict[str, Any]]:
    """The Vulkan devices (name, device_type, driver, api_version, limits,
    chosen)."""

def render(volume: npt.ArrayLike, **scene: Unpack[_Scene]) -> _Image:
    """Renders a volume of shape (Z, Y, X) with a default Renderer (opened
    on first use; backend="cpu" needs no device). Raises ValueError for bad
    arguments and voxels, RuntimeError for the device."""

def render_scene(path: Union[_Path, None] = None, **scene: Unpack[_Scene]) -> _Image:
    """Renders a TOML scene file (None: the built-in scene), the keywords
    over its keys."""

def load_volume(
    path: _Path,
    *,
    dims: Union[Sequence[int], None] = None,
    type: Union[Literal["uint8", "uint16", "int8", "int16", "float32"], None] = None,
    spacing: Union[Sequence[float], None] = None,
    big_endian: bool = False,
) -> tuple[_Volume, tuple[float, float, float]]:
    """Reads a NRRD file, or a raw one with dims (x, y, z) and type: the
    voxels (Z, Y, X) in their own dtype and the spacing (x, y, z). Raises
    FileNotFoundError, OSError or ValueError."""

def marschner_lobb(side: Union[int, None] = None, dtype: str = "float32") -> _Volume:
    """The Marschner-Lobb signal on side^3 voxels [64]; with tf="rings" and
    window=(0, 1) (the dtype's maximum for integers) the built-in scene."""

def fit_error(volume: npt.ArrayLike, **scene: Unpack[_Scene]) -> dict[str, Any]:
    """The report of `voxcast fit-error --json`."""

def compare(
    volume: npt.ArrayLike,
    *,
    max_tolerance: Union[float, None] = None,
    mean_tolerance: Union[float, None] = None,
    **scene: Unpack[_Scene],
) -> dict[str, Any]:
    """The report of `voxcast compare --json`: GPU against the CPU reference."""
