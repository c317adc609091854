"""Tests of splatfield.segment.agreement: the adjusted Rand index on hand-computed cases."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from splatfield.segment import adjusted_rand_index


def test_ari_hand_computed_cases():
    # contingency [[2, 1, 0], [0, 1, 2]]: index 2, row pairs 6, column pairs 3, E = 6*3/15 = 1.2, max 4.5
    assert adjusted_rand_index([0, 0, 0, 1, 1, 1], [0, 0, 1, 1, 2, 2]) == pytest.approx(0.8 / 3.3)
    # index 1, row pairs 1, column pairs 2, E = 2/6, max 1.5
    assert adjusted_rand_index([0, 0, 1, 2], [0, 0, 1, 1]) == pytest.approx((1 - 1 / 3) / (1.5 - 1 / 3))
    # perfectly crossed halves: index 0, below chance
    assert adjusted_rand_index([0, 0, 1, 1], [0, 1, 0, 1]) == pytest.approx(-0.5)


def test_ari_identical_renamed_and_independent():
    rng = np.random.default_rng(0)
    a = rng.integers(0, 4, 5000)
    assert adjusted_rand_index(a, a) == 1.0
    assert adjusted_rand_index(a, (a + 1) % 4 * 10) == pytest.approx(1.0)  # names do not matter
    assert abs(adjusted_rand_index(a, rng.integers(0, 4, 5000))) < 0.01
    assert adjusted_rand_index(torch.zeros(10), torch.zeros(10)) == 1.0
    with pytest.raises(ValueError, match="lengths"):
        adjusted_rand_index([0, 1], [0, 1, 1])
