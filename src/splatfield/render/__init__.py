"""Differentiable 3D Gaussian Splatting renderer (graphdeco-inria's rasteriser, gsplat's pixel convention).

``render(splats, camera)`` runs a multi-threaded numba tile rasteriser on the CPU, or gsplat on CUDA.
"""

from __future__ import annotations

from ._api import BACKENDS, RenderOutput, render
from .contributions import contributions
from .projection import Projected, project_gaussians
from .rasterize import RasterOutput, rasterize_gaussians
from .visibility import centre_transmittance, footprint_hits

__all__ = [
    "BACKENDS", "Projected", "RasterOutput", "RenderOutput", "centre_transmittance", "contributions",
    "footprint_hits", "project_gaussians", "rasterize_gaussians", "render",
]

