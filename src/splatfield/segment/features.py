"""Features for clustering splats: standardised columns, optionally with positions at a chosen weight."""

from __future__ import annotations

import math

import torch
from torch import Tensor


def standardise(x: Tensor) -> Tensor:
    """(N, F) -> per-column zero mean, unit variance (constant columns are only centred)."""
    x = x.double()
    std = x.std(0, unbiased=False)
    return (x - x.mean(0)) / torch.where(std > 1e-12, std, torch.ones_like(std))


def cluster_features(features: Tensor, positions: Tensor | None = None, position_weight: float = 1.0) -> Tensor:
    """Standardised features, optionally with positions appended.

    Positions are centred and divided by one overall scale (keeping the scene's shape), then weighted so
    that at ``position_weight`` 1 the position block has the same total variance as the feature block
    (each standardised feature has variance 1).

    Args:
        features: (N, F); positions: (N, 3) or None.

    Returns:
        (N, F) or (N, F + 3) float64.
    """
    f = standardise(features)
    if positions is None or position_weight == 0:
        return f
    return torch.cat([f, normalise_positions(positions) * position_weight * math.sqrt(f.shape[1])], -1)


def normalise_positions(positions: Tensor) -> Tensor:
    """(N, 3) -> float64 centred and divided by one overall scale: total variance 1, the shape kept."""
    p = positions.double() - positions.double().mean(0)
    return p / p.pow(2).sum(1).mean().sqrt().clamp_min(1e-12)
