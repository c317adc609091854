"""Similarity transforms of a whole scene: translation and uniform scaling about a pivot.

Convention:
    - Points and offsets are in the scene's world frame and units; ``scale(s, f)`` multiplies every
      distance by ``f`` (> 0): means move away from the pivot and every standard deviation grows by ``f``
      (log-scales + log f), so the scene looks the same, only larger.
    - Rotations, opacities and SH are unchanged by both (a uniform scale and a translation do not turn any
      direction), so view-dependent colour stays right; so are the extras (labels stay with their splats).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch

from ..splats import Splats


def translate(splats: Splats, offset: Sequence[float] | torch.Tensor) -> Splats:
    """``splats`` moved by ``offset`` (3,)."""
    t = torch.as_tensor(offset, dtype=splats.dtype, device=splats.device)
    if t.shape != (3,) or not torch.isfinite(t).all():
        raise ValueError(f"offset must be a finite 3-vector, got {offset!r}")
    return splats.replace(means=splats.means + t)


def scale(splats: Splats, factor: float, pivot: Sequence[float] | torch.Tensor = (0.0, 0.0, 0.0)) -> Splats:
    """``splats`` scaled uniformly by ``factor`` (> 0) about ``pivot`` (3,): means and sizes together."""
    if not (math.isfinite(factor) and factor > 0):
        raise ValueError(f"scale factor must be finite and > 0, got {factor!r}")
    p = torch.as_tensor(pivot, dtype=splats.dtype, device=splats.device)
    if p.shape != (3,) or not torch.isfinite(p).all():
        raise ValueError(f"pivot must be a finite 3-vector, got {pivot!r}")
    return splats.replace(means=(splats.means - p) * factor + p, log_scales=splats.log_scales + math.log(factor))
