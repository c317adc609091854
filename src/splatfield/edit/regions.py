"""Selections by region of space: boxes (axis-aligned or oriented), spheres and half-spaces.

Convention:
    - Every selection is a (N,) bool tensor on the splats' device; combine them with ``&``, ``|`` and ``~``.
    - A splat is in a region when its centre (mean) is: sizes do not count. Coordinates are in the scene's
      frame and units (:mod:`splatfield.edit.frames` converts from PlayCanvas's).
    - Boxes are closed (a centre on a face is inside), spheres open (a centre on the surface is outside),
      as splat-transform 3.7's ``-B`` / ``-S``, so that counts agree exactly. Half-spaces are closed.
    - Tests run in float64 (the splats' float32 centres convert exactly).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import Tensor

from ..splats import Splats
from .transform import RotationLike, as_rotation_matrix


def _vec(value: Sequence[float] | Tensor, what: str, device: torch.device) -> Tensor:
    v = torch.as_tensor(value, dtype=torch.float64)
    if v.shape != (3,) or not torch.isfinite(v).all():
        raise ValueError(f"{what} must be a finite 3-vector, got {value!r}")
    return v.to(device)


def _centres(splats: Splats) -> Tensor:
    return splats.means.detach().to(torch.float64)


def in_box(splats: Splats, lo: Sequence[float] | Tensor, hi: Sequence[float] | Tensor) -> Tensor:
    """Splats whose centre lies in the closed axis-aligned box ``lo <= x <= hi`` (per axis)."""
    lo_v, hi_v = _vec(lo, "box minimum", splats.device), _vec(hi, "box maximum", splats.device)
    if bool((lo_v > hi_v).any()):
        raise ValueError(f"box minimum {lo_v.tolist()} exceeds its maximum {hi_v.tolist()} on some axis")
    x = _centres(splats)
    return ((x >= lo_v) & (x <= hi_v)).all(dim=1)


def in_oriented_box(splats: Splats, centre: Sequence[float] | Tensor, half_extents: Sequence[float] | Tensor,
                    rotation: RotationLike) -> Tensor:
    """Splats whose centre lies in the closed box ``|R^T (x - centre)| <= half_extents``.

    ``rotation`` (matrix or quaternion) turns the box's axes into the scene: column j of R is the box's
    axis j in world coordinates (as for a Gaussian's own rotation).
    """
    c = _vec(centre, "box centre", splats.device)
    h = _vec(half_extents, "box half-extents", splats.device)
    if bool((h < 0).any()):
        raise ValueError(f"box half-extents must be >= 0, got {h.tolist()}")
    r = torch.from_numpy(as_rotation_matrix(rotation)).to(splats.device)
    local = (_centres(splats) - c) @ r
    return (local.abs() <= h).all(dim=1)


def in_sphere(splats: Splats, centre: Sequence[float] | Tensor, radius: float) -> Tensor:
    """Splats whose centre lies strictly inside the sphere: ``|x - centre| < radius``."""
    c = _vec(centre, "sphere centre", splats.device)
    if not (np.isfinite(radius) and radius >= 0):
        raise ValueError(f"sphere radius must be finite and >= 0, got {radius!r}")
    return ((_centres(splats) - c) ** 2).sum(dim=1) < float(radius) ** 2


def in_half_space(splats: Splats, point: Sequence[float] | Tensor, normal: Sequence[float] | Tensor) -> Tensor:
    """Splats on the side ``normal`` points to of the plane through ``point``: ``(x - point) . normal >= 0``."""
    p = _vec(point, "plane point", splats.device)
    n = _vec(normal, "plane normal", splats.device)
    if not bool(n.any()):
        raise ValueError("plane normal must be non-zero")
    return (_centres(splats) - p) @ n >= 0
