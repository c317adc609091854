"""Tiny scenes and settings for the codec tests (seconds, not minutes, on two cores)."""

from __future__ import annotations

import torch

from splatfield import Splats
from splatfield.example import random_splats

TINY_SETTINGS = dict(views=6, view_width=96, view_height=72)


def surface_scene(n: int = 1500, sh_degree: int = 0, seed: int = 0) -> Splats:
    """Flat splats on a wavy sheet with a colour gradient: something a codec can tell apart from noise."""
    g = torch.Generator().manual_seed(seed)
    base = random_splats(n, sh_degree, seed=seed, log_scale_range=(-3.5, -2.5), opacity_logit_range=(-1.0, 4.0))
    uv = torch.rand(n, 2, generator=g) * 2 - 1
    means = torch.stack([uv[:, 0], 0.1 * torch.sin(3 * uv[:, 0]) * torch.cos(2 * uv[:, 1]), uv[:, 1]], 1)
    log_scales = base.log_scales.clone()
    log_scales[:, 1] = log_scales[:, 0] - 2.5  # flat along y
    sh = base.sh.clone()
    sh[:, 0] = torch.stack([uv[:, 0], uv[:, 1], -uv[:, 0]], 1) * 1.2
    return Splats(means=means, quats=base.quats, log_scales=log_scales, opacity_logits=base.opacity_logits, sh=sh)
