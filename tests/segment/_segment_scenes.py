"""Small labelled scenes for the segmentation tests."""

from __future__ import annotations

import math

import numpy as np
import torch

import splatfield as sf
from splatfield.example import random_quats


def blobs(n_per: int = 300, centres=((-0.6, 0.0, 0.0), (0.6, 0.0, 0.0)), radius: float = 0.25, seed: int = 0,
          log_scale: float = -3.2) -> tuple[sf.Splats, torch.Tensor]:
    """Balls of opaque little splats (one per centre, filled uniformly), and labels 1, 2, ... per ball."""
    g = torch.Generator().manual_seed(seed)
    parts, labels = [], []
    for i, c in enumerate(centres):
        d = torch.randn(n_per, 3, generator=g)
        d = d / d.norm(dim=1, keepdim=True) * radius * torch.rand(n_per, 1, generator=g) ** (1 / 3)
        parts.append(torch.tensor(c) + d)
        labels.append(torch.full((n_per,), i + 1, dtype=torch.int64))
    n = n_per * len(centres)
    splats = sf.Splats(
        means=torch.cat(parts).float(),
        quats=random_quats(n, g),
        log_scales=torch.full((n, 3), log_scale) + 0.3 * torch.rand(n, 3, generator=g),
        opacity_logits=torch.full((n,), 4.0),
        sh=torch.rand(n, 1, 3, generator=g) * 2 - 1,
    )
    return splats, torch.cat(labels)


def cameras(scene: sf.Splats, n: int = 6, width: int = 64, height: int = 48) -> list[sf.Camera]:
    return sf.orbit_cameras(scene, n, width, height, elevation_degrees=25.0)


def one_gaussian(x: float = 0.0, sigma: float = 0.15) -> sf.Splats:
    """One opaque round Gaussian at (x, 0, 0)."""
    return sf.Splats(means=torch.tensor([[x, 0.0, 0.0]]), quats=torch.tensor([[1.0, 0.0, 0.0, 0.0]]),
                     log_scales=torch.full((1, 3), math.log(sigma)), opacity_logits=torch.tensor([3.0]),
                     sh=torch.zeros(1, 1, 3))


def front_camera(width: int = 64, height: int = 48, distance: float = 3.0) -> sf.Camera:
    """Looking down +z at the origin from z = -distance, image x along world x."""
    return sf.Camera.look_at(np.array([0.0, 0.0, -distance]), np.zeros(3), (0.0, -1.0, 0.0), width, height, 40.0)
