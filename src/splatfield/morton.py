"""Morton (Z-order) sorting of points, as splat-transform orders splats in compressed PLY and SOG: nearby
splats end up nearby in the file, so chunked ranges stay tight and deltas stay small."""

from __future__ import annotations

import numpy as np


def _spread_bits(v: np.ndarray) -> np.ndarray:
    """Insert two zero bits between each of the low 10 bits of v (for 3-d Morton codes)."""
    v = v.astype(np.uint32) & np.uint32(0x3FF)
    for shift, mask in ((16, 0xFF0000FF), (8, 0x0300F00F), (4, 0x030C30C3), (2, 0x09249249)):
        v = (v ^ (v << np.uint32(shift))) & np.uint32(mask)
    return v


def _morton_codes(xyz: np.ndarray) -> np.ndarray | None:
    """30-bit Morton codes of points quantised to 1024 cells per axis of their box; None if degenerate."""
    if len(xyz) == 0:
        return None
    lo, hi = xyz.min(0), xyz.max(0)
    extent = hi - lo
    if not np.isfinite(extent).all() or not extent.any():
        return None
    with np.errstate(divide="ignore"):
        mul = np.where(extent == 0, 0.0, 1024.0 / extent)
    cells = np.minimum(1023.0, (xyz - lo) * mul).astype(np.uint32)
    x, y, z = (_spread_bits(cells[:, i]) for i in range(3))
    return (z << np.uint32(2)) + (y << np.uint32(1)) + x


def morton_order(xyz: np.ndarray, max_run: int = 256) -> np.ndarray:
    """Permutation sorting points (N, 3) into Morton order, splat-transform's way.

    Codes use 10 bits per axis over the points' box; the sort is stable, and any run of more than ``max_run``
    points sharing one code is re-sorted by codes computed over that run's own box (256: the chunk size of
    compressed PLY, whose chunks then stay spatially compact).
    """
    order = np.arange(len(xyz))
    pending = [(0, len(xyz))]
    while pending:
        start, end = pending.pop()
        segment = order[start:end]
        codes = _morton_codes(xyz[segment])
        if codes is None:
            continue
        perm = np.argsort(codes, kind="stable")
        order[start:end] = segment[perm]
        codes = codes[perm]
        cuts = np.flatnonzero(np.diff(codes)) + 1
        run_starts, run_ends = np.r_[0, cuts], np.r_[cuts, len(codes)]
        big = run_ends - run_starts > max_run
        pending.extend(zip((start + run_starts[big]).tolist(), (start + run_ends[big]).tolist(), strict=True))
    return order
