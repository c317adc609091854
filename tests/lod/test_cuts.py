"""View-dependent cuts: the leaves at tau = 0, the root at a huge tau, sizes and culling."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from _lod_scenes import leaves_under, small_scene

from splatfield import Camera
from splatfield.lod import build_tree, cut, projected_sizes, view_cut


@pytest.fixture(scope="module")
def tree():
    return build_tree(small_scene(150), "pairwise")


def _camera(eye, target=(0.0, 0.0, 0.0), size=(160, 120)):
    return Camera.look_at(np.array(eye, dtype=float), np.array(target, dtype=float), np.array([0.0, -1.0, 0.0]),
                          size[0], size[1], 50.0)


def test_tau_zero_gives_the_leaves(tree):
    rows = view_cut(tree, [_camera((0, 0, 6))], 0.0)
    assert rows.tolist() == list(range(150))
    s = small_scene(150).to(dtype=torch.float64)
    got = cut(tree, [_camera((0, 0, 6))], 0.0).to(dtype=torch.float64)
    torch.testing.assert_close(got.means, s.means, rtol=0, atol=1e-6)
    torch.testing.assert_close(got.covariances, s.covariances, rtol=1e-5, atol=1e-9)


def test_a_huge_tau_gives_the_root(tree):
    assert view_cut(tree, [_camera((0, 0, 6))], 1e9).tolist() == tree.roots.tolist()


@pytest.mark.parametrize("tau", [2.0, 8.0, 30.0])
def test_a_cut_covers_every_leaf_once_and_coarsens_with_tau(tree, tau):
    cams = [_camera((0, 0, 6)), _camera((5, -2, 1))]
    rows = view_cut(tree, cams, tau)
    assert leaves_under(tree, rows) == list(range(150))
    assert len(view_cut(tree, cams, 2 * tau)) <= len(rows)
    # every chosen merged node is small enough; its parent (if any) was too big in some camera
    sizes = projected_sizes(tree.bounds[rows], cams)
    inner = tree.children[rows, 0] >= 0
    assert (sizes[inner] <= tau).all()
    parents = tree.parents[rows]
    has_parent = parents >= 0
    assert (projected_sizes(tree.bounds[parents[has_parent]], cams) > tau).all()


def test_nearer_parts_get_finer():
    """A camera close to one end of a row of splats refines that end and keeps the far end coarse."""
    s = small_scene(200, seed=4)
    s = s.replace(means=s.means * torch.tensor([10.0, 0.2, 0.2]))  # a row along x from -10 to 10
    t = build_tree(s, "kd")
    rows = view_cut(t, [_camera((-12, 0, 0), target=(0, 0, 0))], 20.0)
    centres = t.means[rows, 0]
    assert len(rows) < 100
    assert (centres < -5).sum() > 4 * (centres > 5).sum()  # as many leaves lie at either end


def test_projected_size_of_a_box():
    cam = _camera((0, 0, 10))  # looking at the origin from z = 10
    box = np.array([[-0.5, -0.5, -0.5, 0.5, 0.5, 0.5]])  # diagonal sqrt(3), nearest face 9.5 away
    expected = max(cam.fx, cam.fy) * np.sqrt(3) / 9.5
    assert projected_sizes(box, [cam])[0] == pytest.approx(expected)
    inside = _camera((0, 0, 0.1), target=(0, 0, -1))
    assert projected_sizes(box, [inside])[0] == np.inf


def test_cull_keeps_unseen_parts_coarse(tree):
    away = _camera((0, 0, 6), target=(0, 0, 12))  # outside the scene, looking away from it
    assert len(view_cut(tree, [away], 0.0)) == 150
    assert view_cut(tree, [away], 0.0, cull=True).tolist() == tree.roots.tolist()


def test_bad_arguments(tree):
    with pytest.raises(ValueError, match="camera"):
        view_cut(tree, [], 1.0)
    with pytest.raises(ValueError, match="tau"):
        view_cut(tree, [_camera((0, 0, 6))], float("nan"))
