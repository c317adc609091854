"""Predicting a splat's quantised attributes from the splats stored just before it (its Morton neighbours).

A stream of per-splat integer rows (N, C) in storage order, each row in units of its splat's own step, is
coded as the residuals of one of three predictors, whichever codes smallest:

* ``DIRECT`` (0): no prediction; the rows themselves.
* ``PREVIOUS`` (1): the previous row's decoded value, requantised to this row's step.
* ``MEDIAN3`` (2): per component, the median of the three previous rows' decoded values (the previous row for
  rows 1 and 2), requantised to this row's step.

Row 0 is predicted as 0. Requantising is ``rint(value / step_i)`` with ``value = row_j * step_j`` in float64,
the same operations in the vectorised encoder and the sequential decoder, so both get the same integers.

Which predictor wins depends on the scene: in scenes made of objects and surfaces (splatfield's example
scene) neighbours in Morton order share colours and opacities, and the previous-row residuals of colours take
a third of the bits; where neighbours' attributes are independent the residuals are wider than the values
and the direct coding stays (measured: ``python benchmarks/codec_design.py predict``). The choice costs one
byte per stream.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numba import njit

from .entropy import EntropyError

DIRECT, PREVIOUS, MEDIAN3 = 0, 1, 2
MODES = (DIRECT, PREVIOUS, MEDIAN3)


def _median3(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    return np.maximum(np.minimum(a, b), np.minimum(np.maximum(a, b), c))


def residuals(rows: np.ndarray, steps: np.ndarray, mode: int) -> np.ndarray:
    """(N, C) int64 residuals of ``rows`` (N, C) integers under predictor ``mode``; ``steps`` (N,) > 0."""
    rows = np.asarray(rows, dtype=np.int64)
    if mode == DIRECT or len(rows) == 0:
        return rows.copy()
    values = rows * steps[:, None]
    pred = np.zeros_like(values)
    pred[1:] = values[:-1]
    if mode == MEDIAN3 and len(rows) > 3:
        pred[3:] = _median3(values[2:-1], values[1:-2], values[:-3])
    elif mode not in MODES:
        raise ValueError(f"unknown predictor {mode}")
    return rows - np.rint(pred / steps[:, None]).astype(np.int64)


@njit(cache=True)
def _restore(res: np.ndarray, steps: np.ndarray, mode: int) -> np.ndarray:
    n, c = res.shape
    rows = np.empty((n, c), dtype=np.int64)
    for i in range(n):
        for k in range(c):
            if i == 0:
                pred = 0.0
            elif mode == MEDIAN3 and i >= 3:
                a = rows[i - 1, k] * steps[i - 1]
                b = rows[i - 2, k] * steps[i - 2]
                d = rows[i - 3, k] * steps[i - 3]
                pred = max(min(a, b), min(max(a, b), d))
            else:
                pred = rows[i - 1, k] * steps[i - 1]
            rows[i, k] = res[i, k] + np.int64(np.rint(pred / steps[i]))
    return rows


def restore(res: np.ndarray, steps: np.ndarray, mode: int) -> np.ndarray:
    """Inverse of :func:`residuals`: the (N, C) int64 rows."""
    res = np.ascontiguousarray(res, dtype=np.int64)
    if mode == DIRECT or len(res) == 0:
        return res
    if mode not in MODES:
        raise EntropyError(f"unknown predictor {mode}")
    return _restore(res, np.ascontiguousarray(steps, dtype=np.float64), mode)


def encode_rows(rows: np.ndarray, steps: np.ndarray, encode: Callable[[np.ndarray], bytes]) -> bytes:
    """A predicted stream: one byte naming the predictor, then ``encode`` (rows -> symbol block) of its
    residuals; of all predictors the one whose bytes are fewest. Empty rows give empty bytes."""
    if len(rows) == 0:
        return b""
    blocks = [bytes([mode]) + encode(residuals(rows, steps, mode)) for mode in MODES]
    return min(blocks, key=len)


def decode_rows(data: bytes | memoryview, steps: np.ndarray, columns: int,
                decode: Callable[[memoryview], np.ndarray]) -> np.ndarray:
    """Inverse of :func:`encode_rows`: (N, columns) int64; ``decode`` maps a symbol block to the residuals."""
    if len(steps) == 0:
        if len(data):
            raise EntropyError(f"{len(data)} bytes for zero splats")
        return np.zeros((0, columns), dtype=np.int64)
    if len(data) == 0:
        raise EntropyError("empty stream")
    view = memoryview(data)
    mode = int(view[0])
    if mode not in MODES:
        raise EntropyError(f"unknown predictor {mode}")
    return restore(decode(view[1:]).reshape(len(steps), columns), steps, mode)
