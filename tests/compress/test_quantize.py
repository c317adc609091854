"""Scalar quantisation bounds, the integer colour transform, weighted k-means."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from splatfield.compress.quantize import dequantize, quantize, weighted_kmeans, ycocg_forward, ycocg_inverse


def test_uniform_quantiser_error_is_at_most_half_a_step():
    rng = np.random.default_rng(0)
    x = rng.normal(0, 3, (1000, 3))
    step = rng.uniform(1e-3, 0.5, (1000, 1))
    err = np.abs(dequantize(quantize(x, step), step) - x)
    assert (err <= step / 2 + 1e-12).all()
    assert err.max() > 0.45 * step.min()  # and the bound is not vacuous


def test_ycocg_is_exact_and_decorrelates_grey():
    rng = np.random.default_rng(1)
    rgb = rng.integers(-300, 300, (5000, 3))
    np.testing.assert_array_equal(ycocg_inverse(ycocg_forward(rgb)), rgb)
    grey = np.repeat(rng.integers(0, 256, (100, 1)), 3, axis=1)
    ycc = ycocg_forward(grey)
    np.testing.assert_array_equal(ycc[:, 0], grey[:, 0])  # Y carries the grey level
    assert not ycc[:, 1:].any()  # Co and Cg vanish


def test_weighted_kmeans_finds_separated_clusters_and_follows_the_weights():
    g = torch.Generator().manual_seed(0)
    centres = torch.tensor([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]])
    labels = torch.arange(600) % 3
    x = centres[labels] + 0.1 * torch.randn(600, 2, generator=g)
    c, got = weighted_kmeans(x, torch.ones(600), 3, iters=20)
    # every true cluster maps to one centroid
    for k in range(3):
        assert len(torch.unique(got[labels == k])) == 1
    assert torch.cdist(c, centres).min(1).values.max() < 0.1
    # two points, one centroid: it sits at the weighted mean
    c1, _ = weighted_kmeans(torch.tensor([[0.0], [1.0]]), torch.tensor([3.0, 1.0]), 1, iters=3)
    assert float(c1[0, 0]) == pytest.approx(0.25)


def test_kmeans_rejects_bad_k():
    with pytest.raises(ValueError):
        weighted_kmeans(torch.zeros(3, 2), torch.ones(3), 4)
