"""Positions at a precision per splat: error bounds, exact stream round trip, the cell-size choice."""

from __future__ import annotations

import numpy as np

from splatfield.compress import positions


def _scene(n=4000, seed=0):
    rng = np.random.default_rng(seed)
    means = rng.normal(0, 1, (n, 3)) * [3, 1, 0.2]  # a flattened cloud, as splats on a surface
    p = rng.integers(0, 6, n)
    return means, p


def test_error_within_half_a_cell_at_each_precision():
    means, p = _scene()
    origin, s0 = means.min(0), 1e-3
    m = positions.grid_coords(means, origin, s0, p)
    centres = positions.grid_centres(m, origin, s0, p)
    step = s0 * 2.0 ** p
    assert (np.abs(centres - means) <= step[:, None] / 2 * (1 + 1e-9)).all()
    # a coarser level's cell is the finer one shifted right (floor grids nest)
    m0 = positions.grid_coords(means, origin, s0, np.zeros_like(p))
    np.testing.assert_array_equal(m, m0 >> p[:, None])


def test_stream_round_trip_in_morton_order():
    means, p = _scene()
    m = positions.grid_coords(means, means.min(0), 1e-3, p)
    bits = positions.choose_cell_bits(m, p)
    order = positions.morton_order(m, p, bits)
    data = positions.encode(m[order], p[order], bits)
    cells, got_bits = positions.decode(data, p[order])
    assert got_bits == bits
    np.testing.assert_array_equal(cells, m[order])


def test_chosen_cell_size_minimises_the_estimate_and_the_estimate_tracks_the_size():
    means, p = _scene(seed=1)
    m = positions.grid_coords(means, means.min(0), 1e-3, p)
    best = positions.choose_cell_bits(m, p)
    top = int(m.max()).bit_length()
    estimates = {b: positions.estimate_bits(m, p, b) for b in range(max(top - 21, 0), top + 1)}
    assert estimates[best] == min(estimates.values())
    order = positions.morton_order(m, p, best)
    size = len(positions.encode(m[order], p[order], best))
    assert abs(8 * size - estimates[best]) < 0.03 * estimates[best] + 2048  # table and varints on top


def test_bit_length_is_exact_near_powers_of_two():
    v = np.array([0, 1, 2, 3, (1 << 53) + 1, (1 << 63) - 1, 1 << 63], dtype=np.uint64)
    np.testing.assert_array_equal(positions.bit_length(v), [0, 1, 2, 2, 54, 63, 64])


def test_a_coarse_splat_far_out_sets_the_cell_size_bound():
    """The grid's extent is the cells' index on the finest grid (m << p), not their own index: a coarse splat
    (p = 3) at the far end of a 2^22-step span would overflow 21-bit Morton cells at cell size 0."""
    m = np.array([[0, 0, 0], [5, 7, 1], [2**19, 3, 0]], dtype=np.int64)
    p = np.array([0, 0, 3])
    bits = positions.choose_cell_bits(m, p)
    assert bits >= 1
    order = positions.morton_order(m, p, bits)
    back, got_bits = positions.decode(positions.encode(m[order], p[order], bits), p[order])
    assert got_bits == bits
    np.testing.assert_array_equal(back, m[order])
