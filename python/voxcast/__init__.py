"""voxcast: a headless Vulkan volume ray caster, from NumPy.

    import numpy as np, voxcast
    image = voxcast.render(volume)          # volume: (Z, Y, X) uint8/uint16/int8/int16/float32
    image.shape                             # (512, 512, 4) float32, premultiplied RGBA, top row first

The functions and the Renderer are the Rust library's (the extension module
voxcast._voxcast); the keyword names are the scene file's keys.
"""

from ._voxcast import (
    Renderer,
    __version__,
    compare,
    devices,
    fit_error,
    load_volume,
    marschner_lobb,
    render,
    render_scene,
)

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
