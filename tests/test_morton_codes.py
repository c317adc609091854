"""Morton codes: known values, exact inverse, and the octree property Morton order relies on."""

from __future__ import annotations

import numpy as np
import pytest

from splatfield import morton


def test_known_codes():
    ijk = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [3, 0, 0], [1, 1, 1], [0, 0, 2]])
    np.testing.assert_array_equal(morton.encode(ijk), [1, 2, 4, 9, 7, 32])


def test_inverse_over_the_full_range():
    rng = np.random.default_rng(0)
    ijk = rng.integers(0, 1 << 21, (5000, 3))
    ijk[0] = (1 << 21) - 1
    np.testing.assert_array_equal(morton.decode(morton.encode(ijk)), ijk)


def test_octree_cells_are_contiguous_in_morton_order():
    # points share a level-L octree cell exactly when their codes agree above bit 3L: sorted codes keep
    # every cell's points together, which is why consecutive differences are small
    rng = np.random.default_rng(1)
    ijk = rng.integers(0, 64, (3000, 3))
    codes = morton.encode(ijk)
    for level in (1, 3, 5):
        same_cell = (ijk[:, None] >> level == ijk[None, :] >> level).all(-1)
        same_prefix = (codes[:, None] >> np.uint64(3 * level)) == (codes[None, :] >> np.uint64(3 * level))
        np.testing.assert_array_equal(same_cell[:300, :300], same_prefix[:300, :300])
    order = np.argsort(codes)
    cells = ijk[order] >> 3
    changes = (np.diff(cells, axis=0) != 0).any(1).sum()
    assert changes == len(np.unique(cells, axis=0)) - 1  # each cell's points form one run


def test_rejects_out_of_range():
    with pytest.raises(ValueError):
        morton.encode(np.array([[1 << 21, 0, 0]]))
    with pytest.raises(ValueError):
        morton.encode(np.array([[-1, 0, 0]]))
