"""The merge cost and the greedy matching."""

from __future__ import annotations

import numpy as np
from _lod_scenes import small_scene

from splatfield.lod.cost import greedy_pairs, merge_costs
from splatfield.lod.moments import splats_arrays


def _arrays(n=6, seed=0):
    a = splats_arrays(small_scene(n, sh_degree=1, seed=seed))
    return a["means"], a["covs"], a["sh"], a["weights"]


def test_identical_gaussians_cost_nothing():
    means, covs, sh, w = _arrays()
    two = [np.concatenate([x[:1], x[:1]]) for x in (means, covs, sh, w)]
    cost = merge_costs(*two, two[3], np.array([0]), np.array([1]))
    assert abs(cost[0]) < 1e-9


def test_cost_grows_with_separation_and_colour_difference():
    means, covs, sh, w = _arrays()
    m = np.repeat(means[:1], 4, 0)
    m[1] += [0.01, 0, 0]
    m[2] += [0.1, 0, 0]
    m[3] += [1.0, 0, 0]
    c = np.repeat(covs[:1], 4, 0)
    s = np.repeat(sh[:1], 4, 0)
    ww = np.repeat(w[:1], 4)
    far = merge_costs(m, c, s, ww, ww, np.zeros(3, dtype=int), np.arange(1, 4))
    assert 0 < far[0] < far[1] < far[2]
    s2 = s.copy()
    s2[1] += 0.5
    tinted = merge_costs(m, c, s2, ww, ww, np.array([0]), np.array([1]))
    assert tinted[0] > far[0]


def test_cost_scales_with_the_mass():
    means, covs, sh, w = _arrays()
    ei, ej = np.array([0, 1]), np.array([2, 3])
    base = merge_costs(means, covs, sh, w, w, ei, ej)
    np.testing.assert_allclose(merge_costs(means, covs, sh, w, 3 * w, ei, ej), 3 * base, rtol=1e-12)


def test_greedy_pairs_are_disjoint_and_cheapest_first():
    costs = np.array([5.0, 1.0, 2.0, 0.5, 9.0])
    ei = np.array([0, 1, 2, 3, 4])
    ej = np.array([1, 2, 3, 0, 5])
    a, b = greedy_pairs(costs, ei, ej, 6, 10)
    # 0.5 takes (3, 0); 1.0 takes (1, 2); 2.0 and 5.0 meet taken nodes; 9.0 takes (4, 5)
    assert list(zip(a.tolist(), b.tolist(), strict=True)) == [(3, 0), (1, 2), (4, 5)]
    a, b = greedy_pairs(costs, ei, ej, 6, 1)
    assert (a.tolist(), b.tolist()) == ([3], [0])
