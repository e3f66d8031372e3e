"""voxcast: a headless Vulkan volume ray caster, from NumPy.

    import numpy as np, voxcast
    image = voxcast.render(volume)          # volume: (Z, Y, X) uint8/uint16/int8/int16/float32
    image.shape                             # (512, 512, 4) float32, premultiplied RGBA, top row first

The functions and the Renderer are the Rust library's (the extension module
voxcast._voxcast; __init__.pyi types them); the keyword names are the scene
file's keys.
"""

from . import _voxcast
from ._voxcast import *  # noqa: F403 (the module's names, listed in its __all__)

__all__ = _voxcast.__all__
__version__ = _voxcast.__version__
