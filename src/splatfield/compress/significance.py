"""Global significance of each Gaussian (LightGaussian, Fan et al. 2024): the sum over every pixel of a set
of views of alpha_i x T_i, times the Gaussian's normalised volume to the power 0.1.

The views are auto-framed orbits at three elevations (a scene file brings no training cameras), plus any
cameras the user gives; each view's sums come from one backward pass of the renderer
(:func:`splatfield.render.contributions`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import torch

from ..camera import Camera
from ..orbit import orbit_cameras
from ..render import contributions
from ..splats import Splats

ELEVATIONS = (-15.0, 20.0, 55.0)  # below, at and above the elevation of `compare`'s default orbit
VOLUME_POWER = 0.1  # LightGaussian's exponent: a mild preference for large Gaussians
VOLUME_QUANTILE = 0.1  # volumes are normalised by this quantile (LightGaussian: the 90%-largest)


def significance_cameras(splats: Splats, n_views: int = 24, width: int = 640, height: int = 480,
                         cameras: Sequence[Camera] = ()) -> list[Camera]:
    """``n_views`` orbit cameras spread over :data:`ELEVATIONS` (azimuths staggered between rings), then
    ``cameras``."""
    if n_views < 0:
        raise ValueError(f"n_views must be >= 0, got {n_views}")
    cams: list[Camera] = []
    rings = len(ELEVATIONS)
    for r, elevation in enumerate(ELEVATIONS):
        n = n_views // rings + (r < n_views % rings)
        if n:  # rings start at staggered azimuths, so that no two share a meridian
            cams += orbit_cameras(splats, n, width, height, elevation_degrees=elevation,
                                  azimuth_degrees=360.0 * r / (rings * n))
    return cams + list(cameras)


def global_significance(splats: Splats, cameras: Sequence[Camera],
                        on_view: Callable[[int], None] | None = None) -> np.ndarray:
    """(N,) float64: sum over ``cameras`` and their pixels of alpha_i T_i (0 for never-seen Gaussians)."""
    total = np.zeros(len(splats), dtype=np.float64)
    for i, cam in enumerate(cameras):
        total += contributions(splats, cam).numpy()
        if on_view is not None:
            on_view(i)
    return total


def volume_factor(log_scales: torch.Tensor | np.ndarray) -> np.ndarray:
    """(N,) (volume / its :data:`VOLUME_QUANTILE`-quantile) ** :data:`VOLUME_POWER`, from log-scales."""
    ls = log_scales.detach().cpu().numpy() if isinstance(log_scales, torch.Tensor) else np.asarray(log_scales)
    log_v = ls.astype(np.float64).sum(1)
    if len(log_v) == 0:
        return np.zeros(0)
    return np.exp(VOLUME_POWER * (log_v - np.quantile(log_v, VOLUME_QUANTILE)))


def significance_scores(splats: Splats, cameras: Sequence[Camera],
                        on_view: Callable[[int], None] | None = None) -> np.ndarray:
    """LightGaussian's score: :func:`global_significance` x :func:`volume_factor`."""
    return global_significance(splats, cameras, on_view) * volume_factor(splats.log_scales)
