"""3-D Morton (Z-order) codes: the bits of three integer coordinates interleaved, x lowest.

:func:`encode` / :func:`decode` are exact for coordinates of up to 21 bits per axis (the .sfz position stream
stores differences of these codes and must recover every cell). :func:`morton_order` sorts points the way
splat-transform orders splats in compressed PLY and SOG (10 bits per axis over the points' box, long runs
re-sorted): nearby splats end up nearby in the file, so chunked ranges stay tight and deltas stay small.
"""

from __future__ import annotations

import numpy as np

MAX_BITS = 21  # 3 x 21 bits fill a uint64 but for its top bit

_SPREAD = [  # (shift, mask) steps that move bit i of a 21-bit number to bit 3i
    (32, 0x1F00000000FFFF),
    (16, 0x1F0000FF0000FF),
    (8, 0x100F00F00F00F00F),
    (4, 0x10C30C30C30C30C3),
    (2, 0x1249249249249249),
]


def _spread(v: np.ndarray) -> np.ndarray:
    x = v.astype(np.uint64) & np.uint64((1 << MAX_BITS) - 1)
    for shift, mask in _SPREAD:
        x = (x | (x << np.uint64(shift))) & np.uint64(mask)
    return x


def _compact(x: np.ndarray) -> np.ndarray:
    x = x.astype(np.uint64) & np.uint64(_SPREAD[-1][1])
    masks = [m for _, m in _SPREAD[:-1]][::-1] + [(1 << MAX_BITS) - 1]
    shifts = [s for s, _ in _SPREAD][::-1]
    for shift, mask in zip(shifts, masks, strict=True):
        x = (x | (x >> np.uint64(shift))) & np.uint64(mask)
    return x


def encode(ijk: np.ndarray) -> np.ndarray:
    """(N, 3) non-negative integers below 2^21 -> (N,) uint64 Morton codes (bit 3b+a is bit b of axis a)."""
    ijk = np.asarray(ijk)
    if ijk.ndim != 2 or ijk.shape[1] != 3:
        raise ValueError(f"Morton encoding needs (N, 3) coordinates, got shape {ijk.shape}")
    if ijk.size and (ijk.min() < 0 or ijk.max() >= 1 << MAX_BITS):
        raise ValueError(f"Morton coordinates must lie in [0, 2^{MAX_BITS})")
    return _spread(ijk[:, 0]) | (_spread(ijk[:, 1]) << np.uint64(1)) | (_spread(ijk[:, 2]) << np.uint64(2))


def decode(codes: np.ndarray) -> np.ndarray:
    """Inverse of :func:`encode`: (N,) uint64 -> (N, 3) int64."""
    c = np.asarray(codes, dtype=np.uint64)
    return np.stack([_compact(c >> np.uint64(a)) for a in range(3)], -1).astype(np.int64)


def _morton_codes(xyz: np.ndarray) -> np.ndarray | None:
    """Morton codes of points quantised to 1024 cells per axis of their box; None if degenerate."""
    if len(xyz) == 0:
        return None
    lo, hi = xyz.min(0), xyz.max(0)
    extent = hi - lo
    if not np.isfinite(extent).all() or not extent.any():
        return None
    with np.errstate(divide="ignore"):
        mul = np.where(extent == 0, 0.0, 1024.0 / extent)
    return encode(np.minimum(1023.0, (xyz - lo) * mul).astype(np.int64))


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
