"""Pruning: drop the Gaussians that matter least, by score (global significance, see significance.py).

:func:`keep_fraction` removes exactly the least significant fraction (ties broken by index, so the result is
deterministic); :func:`keep_above` keeps what scores at least a threshold (the codec's rule, with the
threshold set by its quality); :func:`prune` applies a mask; :func:`learn_mask` learns one through the
renderer (optional in the codec: ``Settings.mask_steps``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import Tensor

from ..camera import Camera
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


def learn_mask(splats: Splats, cameras: Sequence[Camera], targets: Sequence[Tensor], steps: int = 200,
               weight: float = 0.002, lr: float = 0.1, seed: int = 0) -> np.ndarray:
    """A learnt keep-mask (after Compact3DGS, Lee et al. 2024): each Gaussian's opacity is multiplied by a mask
    computed from a logit m, trained by self-distillation (L1 to ``targets``, the original's renders of
    ``cameras``) plus ``weight`` times the mean sigmoid(m), which pays for every Gaussian kept; the Gaussians
    stay as they are. Compact3DGS multiplies by the binary ``1[sigmoid(m) > 0.5]`` with a straight-through
    gradient; here the renders start equal to their targets, where L1 has no gradient, so a binary mask would
    feel only the penalty until whole groups flip at once. The first half of the steps therefore multiplies by
    sigmoid(m) itself (a mask that fades a Gaussian costs image error at once), the second half by the binary
    mask with the straight-through gradient; the result is where the mask ends at 1.

    Returns:
        (N,) bool, True where the mask ends at 1.
    """
    from ..render import render

    if steps < 0 or len(cameras) != len(targets) or not cameras:
        raise ValueError("learn_mask needs steps >= 0 and one target render per camera")
    s = splats.detach().to("cpu", torch.float32)
    logits = torch.full((len(s),), 3.0, requires_grad=True)  # sigmoid 0.95: every Gaussian starts kept
    opt = torch.optim.Adam([logits], lr=lr)
    g = torch.Generator().manual_seed(seed)
    opacity = s.opacities
    for step in range(steps):
        soft = torch.sigmoid(logits)
        mask = soft if step < steps // 2 else soft + ((soft > 0.5).float() - soft).detach()
        masked_logit = torch.logit((opacity * mask).clamp(1e-7, 1 - 1e-7))
        v = int(torch.randint(len(cameras), (1,), generator=g))
        img = render(Splats(means=s.means, quats=s.quats, log_scales=s.log_scales, opacity_logits=masked_logit,
                            sh=s.sh), cameras[v]).rgb
        loss = (img - targets[v]).abs().mean() + weight * soft.mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    return (torch.sigmoid(logits) > 0.5).numpy()
