"""Progressive pairwise merging."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from _lod_scenes import grid_scene, small_scene

from splatfield.lod import merge_pairwise
from splatfield.lod.moments import splats_arrays


@pytest.fixture(scope="module")
def full_tree():
    return merge_pairwise(small_scene(200))


def test_the_full_tree_is_one_binary_tree(full_tree):
    assert full_tree.num_leaves == 200 and full_tree.num_nodes == 399
    assert full_tree.roots.tolist() == [398]
    inner = full_tree.children[200:]
    assert (inner < np.arange(200, 399)[:, None]).all()  # children before parents
    assert np.bincount(inner.reshape(-1), minlength=399)[:398].tolist() == [1] * 398  # each merged exactly once


@pytest.mark.parametrize("target", [1, 7, 100, 199, 200])
def test_merging_stops_at_exactly_the_target(target):
    tree = merge_pairwise(small_scene(200), target=target)
    assert len(tree.roots) == target and tree.num_nodes == 200 + (200 - target)


def test_a_cut_of_the_full_tree_is_the_shorter_run(full_tree):
    """Internal nodes come in collapse order: the frontier of n nodes equals merging until n remain."""
    short = merge_pairwise(small_scene(200), target=60)
    rows = full_tree.frontier(60)
    a, b = full_tree.splats(rows), short.splats(short.roots)
    ka, kb = np.lexsort(a.means.numpy().T), np.lexsort(b.means.numpy().T)
    torch.testing.assert_close(a.means[ka], b.means[kb], rtol=0, atol=0)
    torch.testing.assert_close(a.opacity_logits[ka], b.opacity_logits[kb], rtol=0, atol=0)


def test_leaves_are_the_input_splats(full_tree):
    s = small_scene(200).to(dtype=torch.float64)
    leaves = full_tree.splats(np.arange(200)).to(dtype=torch.float64)
    torch.testing.assert_close(leaves.means, s.means, rtol=0, atol=1e-6)
    torch.testing.assert_close(leaves.covariances, s.covariances, rtol=1e-5, atol=1e-9)


def test_the_root_holds_the_whole_scene():
    """The plain rule (no spread) is associative: the root's mean and covariance are those of all leaves."""
    full_tree = merge_pairwise(small_scene(200), spread=0.0)
    a = splats_arrays(small_scene(200))
    p = a["weights"] / a["weights"].sum()
    mean = p @ a["means"]
    d = a["means"] - mean
    cov = np.einsum("i,ijk->jk", p, a["covs"] + d[:, :, None] * d[:, None, :])
    np.testing.assert_allclose(full_tree.means[398], mean, atol=1e-9)
    r, s = full_tree.rotations[398], full_tree.scales[398]
    np.testing.assert_allclose(r @ np.diag(s ** 2) @ r.T, cov, rtol=1e-6, atol=1e-12)
    assert full_tree.weights[398] == pytest.approx(a["weights"].sum())


def test_subtree_boxes_contain_their_children(full_tree):
    b = full_tree.bounds
    for i in range(200, 399):
        for c in full_tree.children[i]:
            assert (b[i, :3] <= b[c, :3]).all() and (b[i, 3:] >= b[c, 3:]).all()


def test_neighbours_merge_before_far_splats():
    """On a regular grid the first merges join grid neighbours (spacing 0.1), never splats farther apart."""
    tree = merge_pairwise(grid_scene(8), target=48)
    first = tree.children[64:]
    gaps = np.linalg.norm(tree.means[first[:, 0]] - tree.means[first[:, 1]], axis=1)
    np.testing.assert_allclose(gaps, 0.1, atol=1e-6)


def test_bad_arguments_are_value_errors():
    s = small_scene(10)
    with pytest.raises(ValueError, match="target"):
        merge_pairwise(s, target=0)
    with pytest.raises(ValueError, match="mass"):
        merge_pairwise(s, mass=-np.ones(10))
