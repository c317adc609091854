"""Reordering splats in a file: Morton (Z-order) order of their centres, as splat-transform's ``-m``.

Nearby splats end up nearby in the file, which compressed formats and streaming viewers exploit; what the
scene looks like does not change (up to exact depth ties, which renderers break by file order).
"""

from __future__ import annotations

import torch

from ..morton import morton_order
from ..splats import Splats


def morton_reorder(splats: Splats) -> Splats:
    """The splats (with their extras) in Morton order of their centres (:func:`splatfield.morton.morton_order`)."""
    if len(splats) == 0:
        return splats
    order = morton_order(splats.means.detach().cpu().to(torch.float64).numpy())
    return splats[torch.from_numpy(order)]
