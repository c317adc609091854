"""Automatic framing: robust bounds of a scene and orbit cameras around it."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch

from .camera import Camera


def robust_bounds(means: torch.Tensor | np.ndarray, quantile: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) per-axis quantile bounds of splat centres, ignoring far-away floaters."""
    pts = means.detach().cpu().numpy() if isinstance(means, torch.Tensor) else np.asarray(means)
    if len(pts) == 0:
        raise ValueError("cannot frame an empty scene")
    if len(pts) > 200_000:  # quantiles of a strided subsample are as robust and far cheaper
        pts = pts[:: len(pts) // 200_000]
    pts = pts.astype(np.float64)
    return np.quantile(pts, quantile, axis=0), np.quantile(pts, 1 - quantile, axis=0)


def orbit_cameras(
    splats: object,
    n: int,
    width: int = 640,
    height: int = 480,
    fov_y_degrees: float = 50.0,
    elevation_degrees: float = 20.0,
    up: Sequence[float] = (0.0, -1.0, 0.0),
    distance_factor: float = 1.0,
    azimuth_degrees: float = 0.0,
) -> list[Camera]:
    """``n`` cameras on a circle around the scene, each looking at its robust centre.

    The scene's extent is taken from 2%-98% quantiles of the splat centres so that floaters far
    from the content do not shrink it to a dot; the distance is chosen so the bounding sphere of
    that box fills the narrower field of view. Works for scenes of any scale; an empty scene gets
    cameras around the unit sphere at the origin.

    Args:
        splats: a :class:`~splatfield.Splats` (or an (N, 3) array of centres).
        n: number of views (>= 1), evenly spaced in azimuth.
        azimuth_degrees: azimuth of the first view (rings at several elevations can interleave).
    """
    if n < 1:
        raise ValueError(f"need at least one view, got {n}")
    if width < 1 or height < 1:
        raise ValueError(f"image size must be at least 1x1 pixels, got {width}x{height}")
    means = splats.means if hasattr(splats, "means") else splats
    if len(means) == 0:  # an empty scene is valid: frame the unit sphere about the origin
        center, radius = np.zeros(3), 1.0
    else:
        lo, hi = robust_bounds(means)
        center = (lo + hi) / 2
        radius = max(float(np.linalg.norm(hi - lo)) / 2, 1e-6)
    up_v = np.array(up, dtype=np.float64)
    if up_v.shape != (3,) or not np.isfinite(up_v).all() or np.linalg.norm(up_v) == 0:
        raise ValueError(f"up must be a finite non-zero 3-vector, got {up!r}")
    up_v /= np.linalg.norm(up_v)
    # two unit vectors spanning the horizontal plane
    helper = np.array([1.0, 0, 0]) if abs(up_v[0]) < 0.9 else np.array([0, 0, 1.0])
    e1 = np.cross(up_v, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(up_v, e1)
    fy = 0.5 * height / math.tan(math.radians(fov_y_degrees) / 2)
    fov_min = 2 * math.atan(min(width, height) / (2 * fy))
    dist = distance_factor * radius / math.sin(fov_min / 2)
    el = math.radians(elevation_degrees)
    cams = []
    for i in range(n):
        az = 2 * math.pi * i / n + math.radians(azimuth_degrees)
        direction = math.cos(el) * (math.cos(az) * e1 + math.sin(az) * e2) + math.sin(el) * up_v
        eye = center + dist * direction
        cams.append(Camera.look_at(eye, center, up_v, width, height, fov_y_degrees, name=f"orbit_{i:03d}"))
    return cams
