"""Tests of splatfield.segment.features: standardised columns and the position block's weight."""

from __future__ import annotations

import pytest
import torch

from splatfield.segment import cluster_features, standardise


def test_standardise_gives_zero_mean_unit_variance_and_only_centres_constant_columns():
    x = torch.stack([torch.arange(10.0) * 3 + 7, torch.full((10,), 4.0)], -1)
    s = standardise(x)
    torch.testing.assert_close(s.mean(0), torch.zeros(2, dtype=torch.float64), atol=1e-12, rtol=0)
    assert float(s[:, 0].std(unbiased=False)) == pytest.approx(1.0)
    assert torch.equal(s[:, 1], torch.zeros(10, dtype=torch.float64))


def test_cluster_features_position_weight():
    f = torch.randn(100, 6, dtype=torch.float64)
    pos = torch.randn(100, 3, dtype=torch.float64) * 50
    both = cluster_features(f, pos, 1.0)
    assert both.shape == (100, 9)
    assert both[:, :6].pow(2).sum(1).mean() == pytest.approx(both[:, 6:].pow(2).sum(1).mean())
    double = cluster_features(f, pos, 2.0)  # weight 2: the position block has 4 times the variance
    assert double[:, 6:].pow(2).sum(1).mean() == pytest.approx(4 * both[:, 6:].pow(2).sum(1).mean())
    assert cluster_features(f, pos, 0.0).shape == (100, 6)
