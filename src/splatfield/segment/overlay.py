"""Colour-coded label images, alone or laid over a render, to look at a segmentation."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import Tensor

from ..imageio import to_uint8
from ..palette import PALETTE

BACKGROUND_RGB = (0.0, 0.0, 0.0)


def label_colours(label_image: Tensor | np.ndarray, palette: Sequence[Sequence[float]] = PALETTE) -> np.ndarray:
    """(H, W) integer labels -> (H, W, 3) uint8: label l >= 0 gets ``palette[l % len(palette)]``, negative labels
    (background, unknown) black."""
    lab = np.asarray(label_image.cpu().numpy() if isinstance(label_image, Tensor) else label_image).astype(np.int64)
    colours = np.asarray(palette, dtype=np.float64)
    rgb = colours[np.mod(lab, len(colours))]
    rgb[lab < 0] = BACKGROUND_RGB
    return to_uint8(rgb)


def overlay(rgb: Tensor | np.ndarray, label_image: Tensor | np.ndarray, opacity: float = 0.5,
            palette: Sequence[Sequence[float]] = PALETTE) -> np.ndarray:
    """(H, W, 3) uint8: the render ``rgb`` (float in [0, 1] or uint8) tinted with each pixel's label colour at
    ``opacity``; pixels of negative label are left as rendered. Label boundaries are drawn in white."""
    if not 0 <= opacity <= 1:
        raise ValueError(f"opacity must be in [0, 1], got {opacity}")
    base = rgb.detach().cpu().numpy() if isinstance(rgb, torch.Tensor) else np.asarray(rgb)
    base = base.astype(np.float64) / 255.0 if base.dtype == np.uint8 else np.clip(base.astype(np.float64), 0, 1)
    lab = np.asarray(label_image.cpu().numpy() if isinstance(label_image, Tensor) else label_image).astype(np.int64)
    if lab.shape != base.shape[:2]:
        raise ValueError(f"label image {lab.shape} and render {base.shape[:2]} differ in size")
    tint = label_colours(lab, palette).astype(np.float64) / 255.0
    labelled = (lab >= 0)[..., None]
    out = np.where(labelled, (1 - opacity) * base + opacity * tint, base)
    edge = np.zeros(lab.shape, bool)
    edge[:, 1:] |= lab[:, 1:] != lab[:, :-1]
    edge[1:, :] |= lab[1:, :] != lab[:-1, :]
    out[edge] = 1.0
    return to_uint8(out)
