"""Recolouring: paint each splat with its label's colour, to show a segmentation or clustering."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor

from ..palette import PALETTE
from ..sh import rgb_to_sh
from ..splats import Splats


def colour_by_label(splats: Splats, labels: Tensor, palette: Sequence[Sequence[float]] = PALETTE) -> Splats:
    """The splats (extras kept) with SH degree 0 and the colour ``palette[label % len(palette)]`` (RGB in [0, 1]) each.

    Args:
        labels: (N,) non-negative integers.
    """
    labels = torch.as_tensor(labels)
    if labels.shape != (len(splats),):
        raise ValueError(f"labels must have shape ({len(splats)},), got {tuple(labels.shape)}")
    if len(labels) and int(labels.min()) < 0:
        raise ValueError("labels must be non-negative")
    colours = torch.tensor(palette, dtype=splats.dtype)[labels.cpu().long() % len(palette)].to(splats.device)
    return splats.replace(sh=rgb_to_sh(colours)[:, None, :])
