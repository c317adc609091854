"""Codebooks for SOG: a 256-entry 1-D quantiser and the k-means palette of SH coefficient vectors.

Both follow @playcanvas/splat-transform 3.7 (``spatial/quantize-1d-core.ts``, ``spatial/k-means.ts``) so that
files written "at equal settings" are comparable:

* :func:`quantize_1d` is not Lloyd's k-means but splat-transform's optimal 1-D quantiser: the sorted values
  are binned into ``min(1024, N)`` bins whose positions blend rank (quantile) and value (uniform) spacing,
  ``beta = clip(1 - IQR / range, 0.5, 0.999)`` of the quantile; each bin weighs ``count ** 0.5``; a dynamic
  programme then splits the bins into ``k`` contiguous groups minimising the weighted squared error, and each
  group's weighted mean is a codebook entry. Unused entries repeat the last one. Each value gets the nearest
  entry (ties up). Computed in the same order and precision as splat-transform, so the codebooks agree.
* :func:`kmeans` is Lloyd's algorithm seeded with ``k`` distinct random points, run for a fixed number of
  iterations, an empty cluster re-seeded at a random point; splat-transform's defaults are 10 iterations and
  :func:`palette_size` centroids. Nearest centroids are searched exactly (chunked matrix products, on the
  points' device) on a GPU or when ``N * k`` is small; otherwise on the CPU by an inverted-file search
  (:class:`_InvertedFile`) in a numba kernel.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numba
import numpy as np
import torch
from torch import Tensor

CODEBOOK_SIZE = 256
_HISTOGRAM_BINS = 1024

# Exact search while N * k stays below this many point-centroid pairs on a CPU (a fraction of a second per
# pass here); beyond it the inverted-file search.
EXACT_PAIRS = 1 << 24
# Elements of one (points, centroids) distance block of the exact search: 64 MB of float32 on a CPU, 256 MB
# on a GPU.
_BLOCK_CPU = 1 << 24
_BLOCK_GPU = 1 << 26
# Inverted-file search: the centroids grouped by a small k-means into GROUPS_PER_ROOT * sqrt(k) groups (1024
# of 64 centroids for k = 65536), each point searching the PROBES groups nearest its own group's centre.
# Chosen on samples of real SH-3 coefficients (the shared scenes' vectors plus noise), where the error after
# 10 iterations matched exact Lloyd's and doubling the probes did not lower it; about 900 candidates per point
# for 65536 centroids. tests/io/test_sog.py holds the error to within 2% of exact Lloyd's on clustered data.
GROUPS_PER_ROOT = 4
PROBES = 8
_GROUP_ITERATIONS = 5  # Lloyd iterations grouping the first centroids...
_REGROUP_ITERATIONS = 2  # ...and regrouping them, from the previous groups, in each later pass
_ROWS_PER_ITEM = 256  # points per work item of the search kernel (items are spread over the threads)
_ROW_BLOCK = 8  # points whose distances the kernel accumulates together (8 x 64k-float rows fit L1 at 1024)


# ---------------------------------------------------------------------------------------------- 1-D codebook
@numba.njit(cache=True)
def _histogram_dp(sorted_values: np.ndarray, k: int) -> np.ndarray:  # pragma: no cover - numba
    """Up to ``k`` ascending float32 centroids of sorted finite values (not all equal), splat-transform's way.

    ``sorted_values`` is float64 holding float32 values: all arithmetic is in float64, as in JavaScript (numba
    keeps float32 scalars float32, which moved bin edges).
    """
    n = len(sorted_values)
    v_min = sorted_values[0]
    v_max = sorted_values[n - 1]
    h = min(_HISTOGRAM_BINS, n)
    v_range = v_max - v_min
    iqr = sorted_values[int(math.floor(n * 0.75))] - sorted_values[int(math.floor(n * 0.25))]
    beta = max(0.5, min(0.999, 1.0 - iqr / v_range))

    counts = np.zeros(h)
    sums = np.zeros(h)
    for i in range(n):
        v = sorted_values[i]
        uniform_pos = (v - v_min) / v_range
        quantile_pos = i / n
        b = min(h - 1, int(math.floor(h * (beta * quantile_pos + (1.0 - beta) * uniform_pos))))
        counts[b] += 1.0
        sums[b] += v

    centers = np.empty(h)
    pref_w = np.zeros(h + 1)
    pref_wx = np.zeros(h + 1)
    pref_wxx = np.zeros(h + 1)
    non_empty = 0
    for i in range(h):
        if counts[i] > 0:
            centers[i] = sums[i] / counts[i]
            # the weight count ** 0.5 as V8 computes splat-transform's Math.pow(count, 0.5): the correctly
            # rounded square root (glibc's pow differs in the last bit for some counts, moving DP splits)
            w = math.sqrt(counts[i])
            non_empty += 1
        else:
            centers[i] = v_min + (i + 0.5) / h * v_range
            w = 0.0
        pref_w[i + 1] = pref_w[i] + w
        pref_wx[i + 1] = pref_wx[i] + w * centers[i]
        pref_wxx[i + 1] = pref_wxx[i] + w * centers[i] * centers[i]

    m_max = min(k, non_empty)
    inf = 1e30
    prev = np.empty(h)
    cur = np.empty(h)
    split = np.full((m_max + 1, h), -1, dtype=np.int64)
    for j in range(h):
        w = pref_w[j + 1]
        wx = pref_wx[j + 1]
        prev[j] = 0.0 if w <= 0 else pref_wxx[j + 1] - wx * wx / w
    for m in range(2, m_max + 1):
        cur[:] = inf
        for j in range(m - 1, h):
            best = inf
            best_s = m - 2
            for s in range(m - 2, j):
                w = pref_w[j + 1] - pref_w[s + 1]
                if w <= 0:
                    cost = prev[s]
                else:
                    wx = pref_wx[j + 1] - pref_wx[s + 1]
                    cost = prev[s] + ((pref_wxx[j + 1] - pref_wxx[s + 1]) - wx * wx / w)
                if cost < best:
                    best = cost
                    best_s = s
            cur[j] = best
            split[m, j] = best_s
        prev, cur = cur, prev

    out = np.empty(m_max, dtype=np.float32)
    j = h - 1
    for m in range(m_max, 0, -1):
        s = split[m, j] if m > 1 else -1
        a = s + 1
        w = pref_w[j + 1] - pref_w[a]
        out[m - 1] = (centers[a] + centers[j]) * 0.5 if w <= 0 else (pref_wx[j + 1] - pref_wx[a]) / w
        j = s
    out.sort()
    return out


def quantize_1d(values: np.ndarray, k: int = CODEBOOK_SIZE) -> tuple[np.ndarray, np.ndarray]:
    """A ``k``-entry codebook for all of ``values`` and each value's entry.

    Args:
        values: any shape, finite; taken as float32 (splat-transform's precision).
        k: codebook size (at most 256, so that labels fit a byte).

    Returns:
        ``(codebook, labels)``: (k,) float32 ascending, and uint8 labels of ``values``' shape.
    """
    if not 1 <= k <= CODEBOOK_SIZE:
        raise ValueError(f"codebook size must be in 1..{CODEBOOK_SIZE}, got {k}")
    flat = np.asarray(values, dtype=np.float32).reshape(-1)
    if len(flat) == 0:
        return np.zeros(k, np.float32), np.zeros(np.shape(values), np.uint8)
    if not np.isfinite(flat).all():
        raise ValueError("quantize_1d needs finite values")
    ordered = np.sort(flat)
    if float(ordered[-1]) - float(ordered[0]) < 1e-20:
        return np.full(k, ordered[0], np.float32), np.zeros(np.shape(values), np.uint8)
    found = _histogram_dp(ordered.astype(np.float64), k)
    codebook = np.concatenate([found, np.full(k - len(found), found[-1], np.float32)])
    # the midpoints in float64, as splat-transform's binary search computes them
    mids = (codebook[:-1].astype(np.float64) + codebook[1:]) * 0.5
    labels = np.searchsorted(mids, flat.astype(np.float64), side="right").astype(np.uint8)
    return codebook, labels.reshape(np.shape(values))


# ---------------------------------------------------------------------------------------------- palette
def palette_size(n: int) -> int:
    """splat-transform's SH palette size for ``n`` splats: ``min(64, 2^floor(log2(n / 1024))) * 1024``.

    That is the largest power of two not above ``n``, capped at 65536 (16-bit labels).
    """
    if n < 1:
        raise ValueError(f"palette_size needs n >= 1, got {n}")
    return min(1 << 16, 1 << (n.bit_length() - 1))


def _nearest_exact(x: Tensor, c: Tensor) -> Tensor:
    """(N,) index of each row of x (N, D)'s nearest row of c (k, D), by chunked matrix products."""
    c_sq = (c * c).sum(1)
    rows = max(1, (_BLOCK_GPU if x.device.type == "cuda" else _BLOCK_CPU) // len(c))
    labels = torch.empty(len(x), dtype=torch.int64, device=x.device)
    for s in range(0, len(x), rows):
        # |x - c|^2 - |x|^2: the |x|^2 term does not change which centroid is nearest
        labels[s : s + rows] = torch.addmm(c_sq, x[s : s + rows], c.T, alpha=-2.0).argmin(1)
    return labels


@numba.njit(parallel=True, fastmath=True, cache=True)
def _search_kernel(
    x: np.ndarray,
    c: np.ndarray,
    rows: np.ndarray,
    row_start: np.ndarray,
    candidates: np.ndarray,
    candidate_start: np.ndarray,
    candidate_end: np.ndarray,
    out: np.ndarray,
) -> None:  # pragma: no cover - numba
    """For each work item w, the nearest of centroids ``candidates[candidate_start[w]:candidate_end[w]]``
    (rows of c (k, D)) to each point ``rows[row_start[w]:row_start[w + 1]]`` (rows of x (N, D)), into out."""
    d = x.shape[1]
    for w in numba.prange(len(candidate_start)):
        m = candidate_end[w] - candidate_start[w]
        # the item's candidates transposed (D, m), so that the distance updates run along contiguous rows
        ct = np.empty((d, m), np.float32)
        c_sq = np.zeros(m, np.float32)
        for j in range(m):
            cj = candidates[candidate_start[w] + j]
            for t in range(d):
                v = c[cj, t]
                ct[t, j] = v
                c_sq[j] += v * v
        acc = np.empty((_ROW_BLOCK, m), np.float32)
        xb = np.zeros((_ROW_BLOCK, d), np.float32)
        r = row_start[w]
        while r < row_start[w + 1]:
            b = min(_ROW_BLOCK, row_start[w + 1] - r)
            for i in range(b):
                for t in range(d):
                    xb[i, t] = -2.0 * x[rows[r + i], t]
            # |x - c|^2 - |x|^2 = |c|^2 - 2 x.c for a block of points against all candidates
            for i in range(_ROW_BLOCK):
                for j in range(m):
                    acc[i, j] = c_sq[j]
            for t in range(d):
                for i in range(_ROW_BLOCK):
                    xv = xb[i, t]
                    for j in range(m):
                        acc[i, j] += xv * ct[t, j]
            for i in range(b):
                best = acc[i, 0]
                best_j = 0
                for j in range(1, m):
                    if acc[i, j] < best:
                        best = acc[i, j]
                        best_j = j
                out[rows[r + i]] = candidates[candidate_start[w] + best_j]
            r += b


def _items(runs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split runs of points (start of each group's run, G + 1) into work items of at most _ROWS_PER_ITEM.

    Returns the start of each item's rows (W + 1) and each item's group (W,).
    """
    lengths = np.diff(runs)
    pieces = -(-lengths // _ROWS_PER_ITEM)
    group = np.repeat(np.arange(len(lengths)), pieces)
    first = np.repeat(np.cumsum(pieces) - pieces, pieces)
    starts = runs[group] + (np.arange(len(group)) - first) * _ROWS_PER_ITEM
    return np.append(starts, runs[-1]).astype(np.int64), group


def _search(x: np.ndarray, c: np.ndarray, order: np.ndarray, runs: np.ndarray,
            candidates: np.ndarray, candidate_runs: np.ndarray) -> np.ndarray:
    """Nearest candidate (N,) for each point: points ``order[runs[g]:runs[g + 1]]`` (of x) search centroids
    ``candidates[candidate_runs[g]:candidate_runs[g + 1]]`` (of c)."""
    row_start, group = _items(runs)
    out = np.empty(len(x), np.int64)
    _search_kernel(x, c, order, row_start, candidates, candidate_runs[group], candidate_runs[group + 1], out)
    return out


def _nearest_all(x: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Exact nearest row of c (k, D) for each row of x (N, D), by the search kernel."""
    everything = np.arange(len(x))
    return _search(x, c, everything, np.array([0, len(x)]), np.arange(len(c)), np.array([0, len(c)]))


def _runs(keys: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Stable sort order of ``keys`` (values in [0, count)) and the start of each key's run (count + 1)."""
    order = np.argsort(keys, kind="stable")
    return order, np.searchsorted(keys[order], np.arange(count + 1))


def _group_means(x: np.ndarray, labels: np.ndarray, previous: np.ndarray) -> np.ndarray:
    means, filled = _means(torch.from_numpy(x), torch.from_numpy(labels), len(previous))
    return np.where(filled.numpy()[:, None], means.numpy(), previous)


class _InvertedFile:
    """Approximate nearest-centroid search for Lloyd's iterations over many points and centroids (CPU).

    The centroids are grouped by a small k-means into ``GROUPS_PER_ROOT * sqrt(k)`` groups, carried from pass
    to pass (the centroids move little). Each point belongs to the group of its nearest group centre, is
    compared with every centroid of the ``PROBES`` groups nearest that centre and with its previous centroid,
    and takes the nearest of those. A point thus never moves to a farther centroid, so the iterations still
    never increase the error, and one whose nearest centroid lies outside the probed groups keeps a near one.
    """

    def __init__(self, k: int, generator: torch.Generator) -> None:
        self.groups = max(1, min(k, round(GROUPS_PER_ROOT * math.sqrt(k))))
        self.generator = generator
        self.centers: np.ndarray | None = None

    def nearest(self, x: np.ndarray, c: np.ndarray, previous: np.ndarray | None) -> np.ndarray:
        """(N,) labels for x (N, D) among c (k, D), both float32; ``previous`` (N,) labels or None (first pass)."""
        if self.centers is None:
            centers = c[torch.randperm(len(c), generator=self.generator)[: self.groups].numpy()]
            iterations = _GROUP_ITERATIONS
        else:
            centers, iterations = self.centers, _REGROUP_ITERATIONS
        for _ in range(iterations):
            centers = _group_means(c, _nearest_all(c, centers), centers)
        self.centers = centers
        c_order, c_runs = _runs(_nearest_all(c, centers), self.groups)
        x_order, x_runs = _runs(_nearest_all(x, centers), self.groups)
        # each group's candidates: the centroids of the PROBES non-empty groups nearest its centre, back to back
        sizes = np.diff(c_runs)
        sq = (centers * centers).sum(1)
        between = sq[:, None] + sq[None, :] - 2.0 * centers @ centers.T
        between[:, sizes == 0] = np.inf
        probes = min(PROBES, int((sizes > 0).sum()))
        near = np.argpartition(between, probes - 1, axis=1)[:, :probes]
        candidates = np.concatenate([c_order[c_runs[h] : c_runs[h + 1]] for probed in near for h in probed])
        candidate_runs = np.concatenate([[0], np.cumsum(sizes[near].sum(1))])
        labels = _search(x, c, x_order, x_runs, candidates, candidate_runs)
        if previous is None:
            return labels

        def partial_distance(index: np.ndarray) -> np.ndarray:
            # |x - c|^2 - |x|^2, as the kernel compares them
            ci = c[index]
            return (ci * ci).sum(1) - 2.0 * (x * ci).sum(1)

        return np.where(partial_distance(previous) < partial_distance(labels), previous, labels)


def _means(x: Tensor, labels: Tensor, k: int, weights: Tensor | None = None) -> tuple[Tensor, Tensor]:
    """Per-label (weighted) means (k, D) of x's rows, accumulated in float64, and which labels have rows (k,)."""
    x64 = x.to(torch.float64)
    if weights is not None:
        x64 = x64 * weights[:, None]
    sums = torch.zeros(k, x.shape[1], dtype=torch.float64, device=x.device)
    sums.index_add_(0, labels, x64)
    counts = torch.bincount(labels, weights=weights, minlength=k).to(torch.float64)
    return (sums / counts.clamp_min(1)[:, None]).to(x.dtype), counts > 0


def kmeans(
    points: Tensor,
    k: int,
    iterations: int = 10,
    seed: int = 0,
    exact: bool | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[Tensor, Tensor]:
    """Lloyd's k-means of the rows of ``points``, splat-transform's variant (see the module docstring).

    Equal rows are merged first (a weighted k-means of the distinct rows has the same objective): scenes often
    hold many equal SH vectors (all zero, when the higher bands are unused), and when there are no more
    distinct rows than ``k`` each is its own centroid, with no error. Otherwise ``k`` distinct rows seed the
    centroids, and each of the ``iterations`` assigns every row its nearest centroid and moves each centroid to
    its rows' mean (an empty one to a random row); a last assignment then pairs every row with its nearest
    final centroid (splat-transform keeps the labels of the assignment before the last move, which fit the
    stored palette less well).

    Args:
        points: (N, D) float32 tensor on any device; the exact search runs there (a GPU, when there is one).
        k: number of centroids.
        iterations: Lloyd iterations.
        seed: seeds the initial centroids and re-seeding, so results are reproducible.
        exact: search nearest centroids exactly (True) or by the CPU inverted-file search of
            :class:`_InvertedFile` (False); None chooses exact on a GPU or when (distinct rows) x k is at most
            ``EXACT_PAIRS``.
        progress: called as ``progress(done, total)`` after each of the ``iterations + 1`` assignments (none
            run when there are at most ``k`` distinct rows).

    Returns:
        ``(centroids, labels)``: (min(k, distinct rows), D) float32, and (N,) int64, on ``points``' device.
    """
    device = points.device
    distinct, inverse, counts = torch.unique(points, dim=0, return_inverse=True, return_counts=True)
    n = len(distinct)
    if n <= k:
        return distinct, inverse
    if exact is None:
        exact = device.type == "cuda" or n * k <= EXACT_PAIRS
    if not exact:
        distinct, counts = distinct.cpu(), counts.cpu()
    weights = counts.to(torch.float64)
    generator = torch.Generator().manual_seed(seed)
    centroids = distinct[torch.randperm(n, generator=generator)[:k].to(distinct.device)]
    search = None if exact else _InvertedFile(k, generator)
    labels: Tensor | None = None
    total = iterations + 1
    for step in range(total):
        if search is None:
            labels = _nearest_exact(distinct, centroids)
        else:
            previous = None if labels is None else labels.numpy()
            labels = torch.from_numpy(search.nearest(distinct.numpy(), centroids.numpy(), previous))
        if step < iterations:
            centroids, filled = _means(distinct, labels, k, weights)
            empty = (~filled).nonzero()[:, 0]
            if len(empty):
                reseed = torch.randint(n, (len(empty),), generator=generator).to(distinct.device)
                centroids[empty] = distinct[reseed]
        if progress is not None:
            progress(step + 1, total)
    return centroids.to(device), labels.to(device)[inverse]
