"""k-means (Lloyd's algorithm with k-means++ starts), chunked so memory stays (chunk, k) per step."""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor


@dataclass
class KMeansResult:
    """labels (N,) int64 in [0, k); centroids (k, F); inertia: sum of squared distances to the centroids."""

    labels: Tensor
    centroids: Tensor
    inertia: float


def _sq_dists(x: Tensor, c: Tensor, chunk: int) -> tuple[Tensor, Tensor]:
    """Nearest centroid and its squared distance per row, in chunks (bounded (chunk, k) memory)."""
    cn = (c * c).sum(1)
    best_d, best_i = [], []
    for s in range(0, len(x), chunk):
        xs = x[s:s + chunk]
        d = ((xs * xs).sum(1, keepdim=True) - 2 * xs @ c.T + cn[None, :]).clamp_min(0)
        v, i = d.min(1)
        best_d.append(v)
        best_i.append(i)
    return torch.cat(best_d), torch.cat(best_i)


def _kmeans_pp(x: Tensor, k: int, g: torch.Generator, chunk: int) -> Tensor:
    centroids = [x[torch.randint(len(x), (1,), generator=g)]]
    d, _ = _sq_dists(x, centroids[0], chunk)
    for _ in range(1, k):
        probs = d if d.sum() > 0 else torch.ones_like(d)  # all points on the centroids: any point will do
        centroids.append(x[torch.multinomial(probs, 1, generator=g)])
        d = torch.minimum(d, _sq_dists(x, centroids[-1], chunk)[0])
    return torch.cat(centroids)


def kmeans(x: Tensor, k: int, seed: int = 0, iters: int = 100, n_init: int = 3, tol: float = 1e-7,
           chunk: int = 32768) -> KMeansResult:
    """Lloyd's k-means with k-means++ initialisation, best of ``n_init`` starts by inertia.

    Args:
        x: (N, F) points (float32 or float64; computed in x's dtype).
        k: clusters, 1 <= k <= N.
        seed: all randomness comes from it (same seed, same labels).
        iters: Lloyd iterations per start (stops early when the inertia improves by less than ``tol``
            relative).

    Empty clusters are re-seeded at the point farthest from its centroid.
    """
    if x.ndim != 2 or len(x) == 0:
        raise ValueError(f"kmeans needs a non-empty (N, F) tensor, got shape {tuple(x.shape)}")
    if not 1 <= k <= len(x):
        raise ValueError(f"kmeans needs 1 <= k <= N = {len(x)}, got k = {k}")
    g = torch.Generator().manual_seed(seed)
    best: KMeansResult | None = None
    for _ in range(n_init):
        c = _kmeans_pp(x, k, g, chunk)
        prev = math.inf
        for _ in range(iters):
            d, labels = _sq_dists(x, c, chunk)
            counts = torch.bincount(labels, minlength=k)
            sums = torch.zeros_like(c).index_add_(0, labels, x)
            c = sums / counts.clamp_min(1)[:, None].to(x.dtype)
            for empty in (counts == 0).nonzero().flatten().tolist():
                far = int(d.argmax())
                c[empty] = x[far]
                d[far] = 0
            inertia = float(d.sum())
            if prev - inertia <= tol * max(prev, 1e-30):
                break
            prev = inertia
        d, labels = _sq_dists(x, c, chunk)
        result = KMeansResult(labels, c, float(d.sum()))
        if best is None or result.inertia < best.inertia:
            best = result
    assert best is not None
    return best
