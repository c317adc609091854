"""Composing scenes: several scenes laid side by side, with the index of the scene each splat came from."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import Tensor

from ..orbit import robust_bounds
from ..splats import Splats
from .transform import scale, translate


def side_by_side(scenes: Sequence[Splats], normalise: bool = True, gap: float = 0.25) -> tuple[Splats, Tensor]:
    """Scenes in a row along +x, each centred on the x axis, with labels 0, 1, ... (the scene's index).

    ``normalise`` scales each scene about its centre (means and sizes together: the same scene, smaller or
    larger) so its robust extent (2-98% centre quantiles, largest axis) is 1, so absolute splat size is no
    trivial cue between scenes. Consecutive scenes are ``1 + gap`` extents apart (the largest extent without
    ``normalise``), so with ``gap >= 0`` their robust boxes do not overlap.

    Returns:
        the merged splats (sum of N_i; SH zero-padded to the highest degree; no extras: scenes from different
        sources rarely share columns, and the labels say where each splat came from) and labels (sum of N_i,)
        int64.
    """
    if len(scenes) == 0:
        raise ValueError("side_by_side needs at least one scene")
    if any(len(s) == 0 for s in scenes):
        raise ValueError("side_by_side needs non-empty scenes (an empty one has no extent to place)")
    placed = []
    for s in scenes:
        lo, hi = robust_bounds(s.means)
        centre = torch.as_tensor((lo + hi) / 2, dtype=s.dtype)
        s = translate(s.without_extras(), -centre)
        if normalise:
            s = scale(s, 1.0 / max(float(np.max(hi - lo)), 1e-12))
        placed.append(s)
    extent = 1.0 if normalise else max(float(np.max(hi - lo)) for lo, hi in (robust_bounds(p.means) for p in placed))
    step = (1.0 + gap) * extent
    placed = [translate(p, (i * step, 0.0, 0.0)) for i, p in enumerate(placed)]
    labels = torch.cat([torch.full((len(p),), i, dtype=torch.int64) for i, p in enumerate(placed)])
    return Splats.concat(placed), labels
