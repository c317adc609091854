"""Agreement of two labelings of the same items (adjusted Rand index)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from torch import Tensor


def adjusted_rand_index(a: Sequence[int] | Tensor | np.ndarray, b: Sequence[int] | Tensor | np.ndarray) -> float:
    """Adjusted Rand index of two labelings of the same N items (1: identical partitions, ~0: independent).

    ARI = (sum_ij C(n_ij, 2) - E) / ((sum_i C(a_i, 2) + sum_j C(b_j, 2)) / 2 - E), E = sum_i C(a_i, 2)
    sum_j C(b_j, 2) / C(N, 2), with n_ij the contingency table and a_i, b_j its row and column sums.
    Two trivial partitions (both one cluster, or both all singletons) give 1.
    """
    a = np.asarray(a.cpu() if isinstance(a, Tensor) else a).ravel()
    b = np.asarray(b.cpu() if isinstance(b, Tensor) else b).ravel()
    if a.shape != b.shape:
        raise ValueError(f"labelings have different lengths: {a.size} and {b.size}")
    n = a.size
    if n < 2:
        return 1.0
    _, ai = np.unique(a, return_inverse=True)
    _, bi = np.unique(b, return_inverse=True)
    table = np.zeros((ai.max() + 1, bi.max() + 1), dtype=np.float64)
    np.add.at(table, (ai, bi), 1.0)

    def comb2(v: np.ndarray) -> float:
        return float((v * (v - 1) / 2).sum())

    index = comb2(table)
    sa, sb = comb2(table.sum(1)), comb2(table.sum(0))
    expected = sa * sb / (n * (n - 1) / 2)
    maximum = (sa + sb) / 2
    if maximum == expected:
        return 1.0
    return (index - expected) / (maximum - expected)
