"""Pruning: drop the Gaussians that matter least, by score (global significance, see significance.py).

:func:`keep_fraction` removes exactly the least significant fraction (ties broken by index, so the result is
deterministic); :func:`keep_above` keeps what scores at least a threshold (the codec's rule, with the
threshold set by its quality); :func:`prune` applies a mask.
"""

from __future__ import annotations

import numpy as np
import torch

from ..splats import Splats


def keep_fraction(scores: np.ndarray, fraction: float) -> np.ndarray:
    """(N,) bool mask keeping all but the ``round(fraction * N)`` lowest-scoring Gaussians.

    Among equal scores the later index goes first, so the same scores always give the same mask.
    """
    if not 0 <= fraction <= 1:
        raise ValueError(f"the pruned fraction must be in [0, 1], got {fraction}")
    n = len(scores)
    drop = int(round(fraction * n))
    order = np.lexsort((-np.arange(n), np.asarray(scores, dtype=np.float64)))  # by score, then later index first
    keep = np.ones(n, dtype=bool)
    keep[order[:drop]] = False
    return keep


def keep_above(scores: np.ndarray, threshold: float) -> np.ndarray:
    """(N,) bool mask of the Gaussians whose score is at least ``threshold``."""
    return np.asarray(scores) >= threshold


def prune(splats: Splats, keep: np.ndarray) -> Splats:
    """The Gaussians where ``keep`` (N,) is true, in their order."""
    return splats[torch.from_numpy(np.asarray(keep, dtype=bool))]
