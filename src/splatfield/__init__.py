"""splatfield: 3D Gaussian Splatting scenes as tensors: formats, rendering, metrics, and embeddings."""

from __future__ import annotations

from . import sh
from ._threads import share_thread_budget
from .camera import Camera, load_cameras, orbit_cameras, save_cameras
from .errors import CameraFormatError, SplatfieldError, SplatFormatError, SplatValidationError
from .io import load, save
from .render import RenderOutput, render  # eager: binds `sf.render` to the function, not the subpackage
from .splats import Splats

share_thread_budget()

__version__ = "0.1.0"


def __getattr__(name: str):  # heavy submodules load on first use
    import importlib

    if name in ("metrics", "example", "field", "vae", "compare"):
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'splatfield' has no attribute {name!r}")


__all__ = [
    "Camera", "CameraFormatError", "RenderOutput", "Splats", "SplatFormatError", "SplatValidationError",
    "SplatfieldError", "load", "load_cameras", "orbit_cameras", "render", "save", "save_cameras", "sh",
    "__version__",
]
