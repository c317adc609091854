"""Quantisers: uniform scalar quantisation with a step per element, a lossless integer colour transform
(YCoCg-R) that decorrelates quantised RGB triples, and significance-weighted k-means codebooks (vector
quantisation).

Uniform scalar quantisation with an entropy coder behind it is within 0.25 bit per value of the best
possible rate at the fidelities this codec aims for (high-rate theory), and its error is bounded by half a
step; codebooks pay off only where values are high-dimensional and the rate is low (SH bands at small sizes).
"""

from __future__ import annotations

import numpy as np
import torch


def quantize(x: np.ndarray, step: np.ndarray | float) -> np.ndarray:
    """Nearest multiple of ``step`` (broadcast against ``x``), as int64 multiples: |x - k step| <= step / 2."""
    return np.rint(np.asarray(x, dtype=np.float64) / step).astype(np.int64)


def dequantize(k: np.ndarray, step: np.ndarray | float) -> np.ndarray:
    """``k * step`` in float64."""
    return np.asarray(k, dtype=np.float64) * step


def ycocg_forward(rgb: np.ndarray) -> np.ndarray:
    """Lossless integer RGB -> YCoCg-R along the last axis (Malvar & Sullivan): (..., 3) int64 -> (..., 3).

    Colour channels of a splat move together (brightness varies more than hue), so Y carries most of the
    spread and Co, Cg are narrow: their entropy sum is below that of R, G, B.
    """
    r, g, b = (np.asarray(rgb, dtype=np.int64)[..., i] for i in range(3))
    co = r - b
    t = b + (co >> 1)
    cg = g - t
    return np.stack([t + (cg >> 1), co, cg], -1)


def ycocg_inverse(ycc: np.ndarray) -> np.ndarray:
    """Inverse of :func:`ycocg_forward` (exact)."""
    y, co, cg = (np.asarray(ycc, dtype=np.int64)[..., i] for i in range(3))
    t = y - (cg >> 1)
    g = cg + t
    b = t - (co >> 1)
    return np.stack([b + co, g, b], -1)


def weighted_kmeans(x: torch.Tensor, weights: torch.Tensor, k: int, iters: int = 10, seed: int = 0,
                    chunk: int = 16384) -> tuple[torch.Tensor, torch.Tensor]:
    """Lloyd's k-means minimising sum_i w_i |x_i - c(i)|^2, started from ``k`` rows drawn with probability
    proportional to weight (distinct rows).

    Args:
        x: (N, F) float points. weights: (N,) non-negative. k: 1 <= k <= N.

    Returns:
        centroids (k, F) in x's dtype and labels (N,) int64. A centroid that loses all its weight is moved to
        the point with the largest weighted error.
    """
    n = len(x)
    if not 1 <= k <= n:
        raise ValueError(f"k-means needs 1 <= k <= N = {n}, got k = {k}")
    w = weights.to(x.dtype).clamp_min(0)
    g = torch.Generator().manual_seed(seed)
    p = w + w.sum() * 1e-9 / n + 1e-30  # every row reachable, so k distinct rows always exist
    c = x[torch.multinomial(p, k, replacement=False, generator=g)].clone()
    labels = torch.zeros(n, dtype=torch.int64)
    for it in range(iters + 1):
        best = torch.empty(n, dtype=x.dtype)
        cn = (c * c).sum(1)
        for s in range(0, n, chunk):
            xs = x[s:s + chunk]
            d = (xs * xs).sum(1, keepdim=True) - 2 * xs @ c.T + cn[None]
            best[s:s + chunk], labels[s:s + chunk] = d.min(1)
        if it == iters:
            break
        mass = torch.zeros(k, dtype=x.dtype).index_add_(0, labels, w)
        sums = torch.zeros_like(c).index_add_(0, labels, x * w[:, None])
        live = mass > 0
        c[live] = sums[live] / mass[live, None]
        dead = (~live).nonzero().flatten()
        if len(dead):
            worst = (best.clamp_min(0) * w).argsort(descending=True)[: len(dead)]
            c[dead] = x[worst]
    return c, labels


def vector_quantize(x: torch.Tensor, weights: torch.Tensor, k: int, iters: int = 8, train_rows: int = 32768,
                    seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """A k-entry codebook for the rows of ``x`` and each row's nearest entry.

    The codebook is learnt by :func:`weighted_kmeans` on at most ``train_rows`` rows drawn at random (Lloyd on
    every row costs N k F per iteration: the slowness splat-transform's SOG palette is known for), then every
    row is assigned to its nearest entry.

    Returns:
        centroids (k, F) and labels (N,) int64.
    """
    n = len(x)
    k = min(k, n)
    g = torch.Generator().manual_seed(seed)
    rows = torch.randperm(n, generator=g)[:train_rows] if n > train_rows else torch.arange(n)
    c, _ = weighted_kmeans(x[rows], weights[rows], k, iters=iters, seed=seed)
    labels = torch.empty(n, dtype=torch.int64)
    cn = (c * c).sum(1)
    for start in range(0, n, 16384):
        xs = x[start:start + 16384]
        labels[start:start + 16384] = ((xs * xs).sum(1, keepdim=True) - 2 * xs @ c.T + cn[None]).argmin(1)
    return c, labels
