"""Tests of splatfield.morton."""

from __future__ import annotations

import numpy as np

from splatfield.morton import morton_order


def test_morton_order_is_a_z_curve():
    # the 8 corners of a cube sort as (x, y, z) bits interleaved with x lowest
    corners = np.array([[x, y, z] for z in (0, 1) for y in (0, 1) for x in (0, 1)], dtype=np.float64)
    rng = np.random.default_rng(0)
    perm = rng.permutation(8)
    assert (perm[morton_order(corners[perm])] == np.arange(8)).all()


def test_long_runs_of_one_cell_are_refined_within_their_own_box():
    # 1,000 points crowded in one of the 1024^3 cells of the whole box, plus one far point that sets the box:
    # their first codes tie, so the crowd is re-sorted by codes over its own box (a Z curve inside it)
    rng = np.random.default_rng(1)
    crowd = rng.random((1000, 3)) * 1e-6
    pts = np.vstack([crowd, [[1.0, 1.0, 1.0]]])
    order = morton_order(pts, max_run=256)
    assert sorted(order.tolist()) == list(range(1001)) and order[-1] == 1000
    inner = order[:-1]
    assert (inner == morton_order(crowd)).all()
    # without refinement (a huge max_run) the tie keeps the input order (the sort is stable)
    assert (morton_order(pts, max_run=10**9)[:-1] == np.arange(1000)).all()


def test_degenerate_inputs():
    assert morton_order(np.zeros((0, 3))).tolist() == []
    assert morton_order(np.ones((5, 3))).tolist() == [0, 1, 2, 3, 4]  # no extent: input order
