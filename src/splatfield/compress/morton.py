"""3-D Morton (Z-order) codes: the bits of three integer coordinates interleaved, x lowest, 21 bits per axis,
exactly invertible (the position stream stores these codes' differences and must recover every cell).

Sorting points by their Morton code puts points that are close in space mostly close in the sequence, so
the differences of consecutive codes are small numbers. ``splatfield.morton`` is a different tool: the
10-bit-per-axis ordering splat-transform uses for SOG and compressed PLY, which sorts but cannot decode.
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
