"""Hierarchical 3DGS's median-split tree."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from _lod_scenes import leaves_under, small_scene

from splatfield.lod import build_kd_tree, moment_match


@pytest.fixture(scope="module")
def tree():
    return build_kd_tree(small_scene(101), spread=0.0)


def test_one_root_and_median_splits(tree):
    assert tree.num_nodes == 201 and len(tree.roots) == 1
    means = small_scene(101).means.numpy()
    for i in range(101, 201):
        left, right = (leaves_under(tree, [c]) for c in tree.children[i])
        assert abs(len(left) - len(right)) <= 1  # the median
        both = left + right
        extent = means[both].max(0) - means[both].min(0)
        axis = int(np.argmax(extent))  # split along the longest axis of the box: the halves do not interleave
        assert means[left, axis].max() <= means[right, axis].min()


def test_every_node_is_the_moment_match_of_its_leaves(tree):
    """With the plain rule (no spread) a node is the moment match of all the leaves below it."""
    s = small_scene(101)
    for i in (101, 150, int(tree.roots[0])):
        group = np.full(101, -1)
        group[leaves_under(tree, [i])] = 0
        expected = moment_match(s, group).to(dtype=torch.float64)
        got = tree.splats([i]).to(dtype=torch.float64)
        torch.testing.assert_close(got.means, expected.means, rtol=0, atol=1e-6)
        torch.testing.assert_close(got.covariances, expected.covariances, rtol=1e-4, atol=1e-8)


@pytest.mark.parametrize("count", [1, 2, 50, 101])
def test_frontier_has_exactly_the_count_and_covers_every_leaf_once(tree, count):
    rows = tree.frontier(count)
    assert len(rows) == count
    covered = np.concatenate([leaves_under(tree, [r]) for r in rows])
    assert sorted(covered.tolist()) == list(range(101))
    with pytest.raises(ValueError):
        tree.frontier(102)
