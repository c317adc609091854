"""splatfield: 3D Gaussian Splatting scenes as tensors: formats, rendering, metrics, and embeddings."""

from __future__ import annotations

from . import (
    _threads,  # noqa: F401  (applies OMP_NUM_THREADS to torch and numba on import)
    sh,
)
from .camera import Camera
from .errors import CameraFormatError, SplatfieldError, SplatFormatError, SplatValidationError
from .io import load, save
from .io.cameras import load_cameras, save_cameras
from .orbit import orbit_cameras
from .render import RenderOutput, render  # eager: binds `sf.render` to the function, not the subpackage
from .splats import Splats

__version__ = "0.1.0"


def __getattr__(name: str):  # heavy submodules load on first use
    import importlib

    if name in ("metrics", "example", "field", "vae", "compare", "views"):
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'splatfield' has no attribute {name!r}")


__all__ = [
    "Camera", "CameraFormatError", "RenderOutput", "Splats", "SplatFormatError", "SplatValidationError",
    "SplatfieldError", "load", "load_cameras", "orbit_cameras", "render", "save", "save_cameras", "sh",
    "__version__",
]
