"""Tests of splatfield.segment.kmeans: separated blobs are found exactly, and the seed decides everything."""

from __future__ import annotations

import pytest
import torch

from splatfield.segment import adjusted_rand_index, kmeans


def test_kmeans_separates_blobs_and_is_seeded():
    g = torch.Generator().manual_seed(1)
    centres = torch.tensor([[0.0] * 5, [6.0] + [0.0] * 4, [0.0, 6.0, 0.0, 0.0, 3.0]])
    truth = torch.arange(3).repeat_interleave(200)
    x = centres[truth] + torch.randn(600, 5, generator=g) * 0.5
    res = kmeans(x, 3, seed=0, chunk=128)  # chunking exercised
    assert adjusted_rand_index(res.labels, truth) == 1.0
    # the centroids are the blob means and the inertia the sum of squared deviations from them
    for label in range(3):
        members = x[res.labels == label]
        torch.testing.assert_close(res.centroids[label], members.mean(0), atol=1e-5, rtol=0)
    expected = sum(float(((x[res.labels == j] - res.centroids[j]) ** 2).sum()) for j in range(3))
    assert res.inertia == pytest.approx(expected, rel=1e-4)
    assert torch.equal(kmeans(x, 3, seed=0).labels, res.labels)
    assert kmeans(x, 1).labels.unique().tolist() == [0]
    with pytest.raises(ValueError, match="k"):
        kmeans(x, 0)
