"""Tests of splatfield.edit.regions on centres placed on and around each region's boundary."""

from __future__ import annotations

import pytest
import torch
from scipy.spatial.transform import Rotation

import splatfield as sf
from splatfield.edit import in_box, in_half_space, in_oriented_box, in_sphere


def _at(points) -> sf.Splats:
    pts = torch.tensor(points, dtype=torch.float32)
    n = len(pts)
    return sf.Splats(means=pts, quats=torch.tensor([[1.0, 0, 0, 0]]).repeat(n, 1), log_scales=torch.zeros(n, 3),
                     opacity_logits=torch.zeros(n), sh=torch.zeros(n, 1, 3))


def test_box_is_closed_and_per_axis():
    s = _at([[0, 0, 0], [1, 1, 1], [1.0001, 0, 0], [-1, -1, -1], [0, 2, 0], [0.5, -0.5, 1]])
    assert in_box(s, (-1, -1, -1), (1, 1, 1)).tolist() == [True, True, False, True, False, True]
    with pytest.raises(ValueError, match="exceeds"):
        in_box(s, (1, 0, 0), (0, 1, 1))


def test_sphere_is_open():
    s = _at([[0, 0, 0], [1, 0, 0], [0.999, 0, 0], [0, 0.6, 0.6]])
    assert in_sphere(s, (0, 0, 0), 1.0).tolist() == [True, False, True, True]
    assert in_sphere(s, (1, 0, 0), 0.0).tolist() == [False] * 4


def test_oriented_box_follows_its_rotation():
    # a box 2 long along its local x, turned 90 degrees about z: it now extends along world y
    r = Rotation.from_euler("z", 90, degrees=True).as_matrix()
    s = _at([[0, 0.9, 0], [0.9, 0, 0], [0, -0.9, 0.05], [0, 0, 0.2]])
    assert in_oriented_box(s, (0, 0, 0), (1.0, 0.1, 0.1), r).tolist() == [True, False, True, False]
    assert in_oriented_box(s, (0, 0, 0), (1.0, 0.1, 0.1), [1, 0, 0, 0]).tolist() == [False, True, False, False]


def test_half_space_is_the_side_the_normal_points_to():
    s = _at([[0, 0, 1], [0, 0, -1], [5, 5, 0.5], [0, 0, 0.5]])
    assert in_half_space(s, (0, 0, 0.5), (0, 0, 1)).tolist() == [True, False, True, True]
    with pytest.raises(ValueError, match="non-zero"):
        in_half_space(s, (0, 0, 0), (0, 0, 0))


def test_selections_combine_with_and_or_not():
    s = _at([[0, 0, 0], [0.8, 0, 0], [2, 0, 0]])
    box, ball = in_box(s, (-1, -1, -1), (1, 1, 1)), in_sphere(s, (0, 0, 0), 0.5)
    assert (box & ~ball).tolist() == [False, True, False]
    assert (ball | ~box).tolist() == [True, False, True]
