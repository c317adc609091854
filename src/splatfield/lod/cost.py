"""The cost of merging two Gaussians into their moment-matched parent, and greedy disjoint matching by cost.

cost(i, j) = (m_i + m_j) (D_geo + colour_weight D_colour), where

- m is each Gaussian's mass: what it contributes to the views (its significance, summed over merged
  Gaussians) or, without views, its merge weight;
- D_geo = 1/2 (log det S_ij - p_i log det S_i - p_j log det S_j), Runnalls' (2007) bound on the KL divergence
  between the pair and its moment-matched parent S_ij, with p the pair's shares. Every covariance first gets
  (``regularisation`` x the pair's largest standard deviation)^2 added in all directions: trained splats are
  flat (one scale 1e-8 of the others), and without the floor two parallel discs a hair apart would cost as
  much as two distant blobs although they render alike;
- D_colour = p_i p_j |sh_i - sh_j|^2 C0^2, the pair's SH variance averaged over view directions (the real SH
  basis is orthonormal on the sphere, so that mean is the coefficients' squared distance times C0^2 = 1/4pi).

Both terms vanish for identical Gaussians and grow with how differently the pair renders from the parent.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

REGULARISATION = 0.1
COLOUR_WEIGHT = 10.0
_C0_SQUARED = 1.0 / (4.0 * math.pi)


@njit(cache=True, inline="always")
def _logdet(m: np.ndarray) -> float:
    det = (m[0, 0] * (m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1]) - m[0, 1] * (m[1, 0] * m[2, 2] - m[1, 2] * m[2, 0])
           + m[0, 2] * (m[1, 0] * m[2, 1] - m[1, 1] * m[2, 0]))
    return math.log(max(det, 1e-300))


@njit(cache=True, parallel=True)
def _costs(means, covs, sh, shares, mass, max_var, ei, ej, regularisation, colour_weight, out):  # pragma: no cover
    for e in prange(len(ei)):
        i = ei[e]
        j = ej[e]
        total = shares[i] + shares[j]
        pi = shares[i] / total if total > 0 else 0.5
        pj = 1.0 - pi
        reg = regularisation * regularisation * max(max_var[i], max_var[j])
        d = np.empty(3)
        for r in range(3):
            d[r] = means[i, r] - means[j, r]
        a = np.empty((3, 3))
        b = np.empty((3, 3))
        m = np.empty((3, 3))
        for r in range(3):
            for c in range(3):
                extra = reg if r == c else 0.0
                a[r, c] = covs[i, r, c] + extra
                b[r, c] = covs[j, r, c] + extra
                m[r, c] = pi * a[r, c] + pj * b[r, c] + pi * pj * d[r] * d[c]
        geo = 0.5 * (_logdet(m) - pi * _logdet(a) - pj * _logdet(b))
        colour = 0.0
        for k in range(sh.shape[1]):
            for ch in range(3):
                x = sh[i, k, ch] - sh[j, k, ch]
                colour += x * x
        out[e] = (mass[i] + mass[j]) * (max(geo, 0.0) + colour_weight * pi * pj * colour * _C0_SQUARED)


def merge_costs(means: np.ndarray, covs: np.ndarray, sh: np.ndarray, shares: np.ndarray, mass: np.ndarray,
                ei: np.ndarray, ej: np.ndarray, regularisation: float = REGULARISATION,
                colour_weight: float = COLOUR_WEIGHT) -> np.ndarray:
    """(E,) costs of merging Gaussians ``ei[e]`` and ``ej[e]`` (see the module docstring).

    Args:
        means: (N, 3); covs: (N, 3, 3); sh: (N, K, 3); shares: (N,) the moment-matching shares' weights;
        mass: (N,) the cost's mass; ei, ej: (E,) int64 rows.
    """
    max_var = np.linalg.eigvalsh(covs)[:, -1] if len(covs) else np.zeros(0)
    out = np.empty(len(ei))
    _costs(np.ascontiguousarray(means), np.ascontiguousarray(covs), np.ascontiguousarray(sh), shares, mass,
           max_var, ei.astype(np.int64), ej.astype(np.int64), float(regularisation), float(colour_weight), out)
    return out


@njit(cache=True)
def _greedy(order, ei, ej, n, max_pairs):  # pragma: no cover
    taken = np.zeros(n, np.bool_)
    a = np.empty(max_pairs, np.int64)
    b = np.empty(max_pairs, np.int64)
    k = 0
    for t in range(len(order)):
        if k >= max_pairs:
            break
        e = order[t]
        i, j = ei[e], ej[e]
        if i == j or taken[i] or taken[j]:
            continue
        taken[i] = True
        taken[j] = True
        a[k] = i
        b[k] = j
        k += 1
    return a[:k], b[:k]


def greedy_pairs(costs: np.ndarray, ei: np.ndarray, ej: np.ndarray, n: int,
                 max_pairs: int) -> tuple[np.ndarray, np.ndarray]:
    """Disjoint pairs taken cheapest edge first (ties by edge order), at most ``max_pairs``; (P,) and (P,) rows."""
    order = np.argsort(costs, kind="stable")
    return _greedy(order, ei.astype(np.int64), ej.astype(np.int64), n, max(int(max_pairs), 0))
