"""Positions at a precision of their own per splat, coded as Morton-ordered cells plus raw offset bits.

Every splat's centre is quantised on a grid of step ``s0 * 2^p_i`` anchored at one origin, where the
precision level ``p_i`` (0 = finest) follows the splat's size and importance (known to the decoder before
the positions, from the scales and levels streams), so large or faint splats cost fewer bits. The stream:

* the splats' *cells* on a coarse grid of step ``s0 * 2^B`` (the same for all), sorted in Morton order: the
  differences of consecutive Morton codes, each as its bit length e (entropy coded) and its e - 1 bits
  below the leading one (raw);
* inside its cell, each splat's offset: ``B - p_i`` raw bits per axis (none where ``p_i >= B``).

The cell differences capture where the splats are (on surfaces, mostly empty space); the offsets below the
typical splat spacing are close to uniform, so raw bits cost what they hold. ``B`` is chosen per file for the
smallest estimated size (:func:`choose_cell_bits`).
"""

from __future__ import annotations

import numpy as np

from .. import morton
from .entropy import (
    EntropyError,
    Reader,
    decode_ints,
    empirical_entropy_bits,
    encode_ints,
    pack_bits,
    unpack_bits,
    write_varint,
)

MAX_TOTAL_BITS = 48  # per axis, grid positions below 2^48 (64-bit integers with room to spare)


def grid_coords(means: np.ndarray, origin: np.ndarray, s0: float, p: np.ndarray) -> np.ndarray:
    """(N, 3) int64 cell indices m with ``origin + (m + 0.5) s0 2^p`` the nearest cell centre below.

    ``floor`` plus a half-cell reconstruction keeps the error within half a cell, like rounding, and makes
    the index of the coarser grid a plain right shift of the finer one.
    """
    step = s0 * np.exp2(p.astype(np.float64))[:, None]
    return np.maximum(np.floor((means.astype(np.float64) - origin) / step), 0).astype(np.int64)


def grid_centres(m: np.ndarray, origin: np.ndarray, s0: float, p: np.ndarray) -> np.ndarray:
    """Inverse of :func:`grid_coords`: the (N, 3) float64 centres of cells ``m`` at levels ``p``."""
    step = s0 * np.exp2(p.astype(np.float64))[:, None]
    return origin + (m.astype(np.float64) + 0.5) * step


def _cells(m: np.ndarray, p: np.ndarray, cell_bits: int) -> tuple[np.ndarray, np.ndarray]:
    """Coarse cell (N, 3) and the number of offset bits per axis (N,) of cells ``m`` at levels ``p``."""
    offset_bits = np.maximum(cell_bits - p, 0)
    shift = np.maximum(p - cell_bits, 0)  # levels coarser than a cell: the cell index grows instead
    return (m >> offset_bits[:, None]) << shift[:, None], offset_bits


def morton_order(m: np.ndarray, p: np.ndarray, cell_bits: int) -> np.ndarray:
    """The storage order: splats sorted by the Morton code of their cell (ties keep their input order)."""
    cells, _ = _cells(m, p, cell_bits)
    return np.argsort(morton.encode(cells), kind="stable")


def bit_length(v: np.ndarray) -> np.ndarray:
    """Exact bit length of each uint64 (0 for 0), by binary search on shifts (float log2 rounds above 2^53)."""
    x = np.asarray(v, dtype=np.uint64).copy()
    e = np.zeros(x.shape, dtype=np.int64)
    for s in (32, 16, 8, 4, 2, 1):
        big = (x >> np.uint64(s)) > 0
        e[big] += s
        x[big] >>= np.uint64(s)
    return e + (x > 0)


def _split_deltas(codes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Differences of sorted codes as (bit length e, the e - 1 bits below the leading one, e - 1)."""
    deltas = np.diff(codes, prepend=np.uint64(0))
    exps = bit_length(deltas)
    mbits = np.maximum(exps - 1, 0)
    lead = np.where(exps > 0, np.left_shift(np.uint64(1), mbits.astype(np.uint64)), np.uint64(0))
    return exps, deltas - lead, mbits


def estimate_bits(m: np.ndarray, p: np.ndarray, cell_bits: int) -> float:
    """Bits the stream needs for cell size ``cell_bits`` (entropy of the bit lengths, no table)."""
    cells, offset_bits = _cells(m, p, cell_bits)
    codes = np.sort(morton.encode(cells))
    exps, _, mbits = _split_deltas(codes)
    return empirical_entropy_bits(exps) + float(mbits.sum()) + 3.0 * float(offset_bits.sum())


def choose_cell_bits(m: np.ndarray, p: np.ndarray) -> int:
    """The cell size (in bits above the finest grid) that minimises :func:`estimate_bits`.

    The cell grid must fit Morton codes (21 bits per axis), which sets the smallest candidate; the grid's extent
    is every cell's index on the finest grid (m << p), since a coarse level's index counts coarser steps.
    """
    top = int((m << p[:, None]).max(initial=0)).bit_length()
    lo = max(top - morton.MAX_BITS, 0)
    candidates = range(lo, max(top, lo) + 1)
    return min(candidates, key=lambda b: estimate_bits(m, p, b))


def encode(m: np.ndarray, p: np.ndarray, cell_bits: int) -> bytes:
    """The position stream of cells ``m`` at levels ``p``, already in :func:`morton_order`."""
    cells, offset_bits = _cells(m, p, cell_bits)
    codes = morton.encode(cells)
    if len(codes) > 1 and np.any(codes[1:] < codes[:-1]):
        raise ValueError("positions must be in Morton order of their cells (see morton_order)")
    exps, mant, mbits = _split_deltas(codes)
    offsets = m & ((np.int64(1) << offset_bits[:, None]) - 1)
    out = bytearray()
    write_varint(out, cell_bits)
    head = encode_ints(exps)
    write_varint(out, len(head))
    out += head
    mant_bytes = pack_bits(mant, mbits)
    write_varint(out, len(mant_bytes))
    out += mant_bytes
    out += pack_bits(offsets.reshape(-1), np.repeat(offset_bits, 3))
    return bytes(out)


def decode(data: bytes | memoryview, p: np.ndarray) -> tuple[np.ndarray, int]:
    """Inverse of :func:`encode` given the levels ``p`` (N,): the (N, 3) int64 cells ``m`` and the cell size."""
    r = Reader(data)
    cell_bits = r.varint()
    if cell_bits > MAX_TOTAL_BITS:
        raise EntropyError(f"cell size of {cell_bits} bits")
    n = len(p)
    exps = decode_ints(r.take(r.varint()), n)
    if n and (exps.min() < 0 or exps.max() > 64):
        raise EntropyError("Morton difference longer than 64 bits")
    mbits = np.maximum(exps - 1, 0)
    mant = unpack_bits(r.take(r.varint()), mbits)
    lead = np.where(exps > 0, np.left_shift(np.uint64(1), mbits.astype(np.uint64)), np.uint64(0))
    codes = np.cumsum(lead + mant, dtype=np.uint64)
    offset_bits = np.maximum(cell_bits - p, 0)
    shift = np.maximum(p - cell_bits, 0)
    offsets = unpack_bits(r.rest(), np.repeat(offset_bits, 3)).astype(np.int64).reshape(n, 3)
    cells = morton.decode(codes)
    if np.any(cells & ((np.int64(1) << shift[:, None]) - 1)):
        raise EntropyError("a cell index does not fit its splat's precision")
    return ((cells >> shift[:, None]) << offset_bits[:, None]) | offsets, cell_bits
