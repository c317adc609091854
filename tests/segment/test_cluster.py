"""segment.cluster (k-means on feature blocks) and connected_components, with known answers."""

from __future__ import annotations

import math

import pytest
import torch
from _segment_scenes import blobs

import splatfield as sf
from splatfield.example import random_quats
from splatfield.segment import adjusted_rand_index, cluster, connected_components, feature_blocks, feature_matrix


def test_position_clusters_are_the_blobs():
    s, truth = blobs(200, centres=((-1, 0, 0), (1, 0, 0), (0, 1.5, 0)))
    labels = cluster(s, 3, features=("position",))
    assert labels.dtype == torch.int64 and labels.shape == (len(s),)
    assert adjusted_rand_index(labels, truth) == 1.0


def test_latents_separate_shapes_that_positions_cannot():
    """Two kinds of splat mixed in one place: round ones and needles. Only their shape tells them apart."""
    g = torch.Generator().manual_seed(0)
    n = 150
    means = torch.rand(2 * n, 3, generator=g)
    round_ = torch.full((n, 3), math.log(0.05))
    needle = torch.tensor([math.log(0.2), math.log(0.01), math.log(0.01)]).expand(n, 3)
    s = sf.Splats(means=means, quats=random_quats(2 * n, g), log_scales=torch.cat([round_, needle]),
                  opacity_logits=torch.full((2 * n,), 2.0), sh=torch.full((2 * n, 1, 3), 0.3))
    truth = torch.cat([torch.zeros(n), torch.ones(n)]).long()
    assert adjusted_rand_index(cluster(s, 2, features=("latent",)), truth) > 0.9
    assert adjusted_rand_index(cluster(s, 2, features=("position",)), truth) < 0.1
    assert feature_blocks(s, ("latent",))["latent"].shape == (2 * n, 32)


def test_feature_blocks_weigh_equally():
    s, _ = blobs(100)
    blocks = feature_blocks(s, ("position", "colour", "scale", "opacity", "theta"))
    x = feature_matrix(blocks, {"colour": 2.0})
    start = 0
    for name, block in blocks.items():
        part = x[:, start:start + block.shape[1]]
        start += block.shape[1]
        variance = float(part.var(0, unbiased=False).sum())
        expected = {"colour": 4.0, "opacity": 0.0}.get(name, 1.0)  # the opacity block is constant here
        assert variance == pytest.approx(expected, abs=1e-9), name
    assert start == x.shape[1]


def test_bad_features_and_k():
    s, _ = blobs(20)
    with pytest.raises(ValueError, match="unknown feature"):
        cluster(s, 2, features=("depth",))
    with pytest.raises(ValueError, match="k must be"):
        cluster(s, 0, features=("position",))
    with pytest.raises(ValueError, match="not clustered"):
        feature_matrix(feature_blocks(s, ("position",)), {"colour": 1.0})


def test_connected_components_split_disconnected_parts():
    s, truth = blobs(200, centres=((-1, 0, 0), (1, 0, 0)))
    parts = connected_components(s)
    assert adjusted_rand_index(parts, truth) == 1.0
    big = blobs(300, centres=((0, 0, 0),), seed=1)[0]
    small = blobs(100, centres=((3, 0, 0),), seed=2)[0]
    parts = connected_components(sf.Splats.concat([small, big]))
    assert parts[:100].unique().tolist() == [1] and parts[100:].unique().tolist() == [0]  # largest part first
    # one label over both blobs -> two parts; two labels on one blob (halves) -> each stays whole
    halves = (s.means[:, 1] > 0).long()
    both = connected_components(s, halves)
    assert adjusted_rand_index(both, halves * 2 + truth) == 1.0


def test_small_parts_join_their_nearest_big_part():
    s, truth = blobs(1000, centres=((0, 0, 0),))
    stray = blobs(3, centres=((0.6, 0, 0),), radius=0.01, seed=5)[0]
    parts = connected_components(sf.Splats.concat([s, stray]), radius=0.1, min_size=1)
    assert len(parts.unique()) == 2
    assert connected_components(sf.Splats.concat([s, stray]), radius=0.1).unique().tolist() == [0]  # 3 < 0.5% of 1003
    merged = connected_components(sf.Splats.concat([s, stray]), radius=0.1, min_size=5)
    assert merged.unique().tolist() == [0]
    with pytest.raises(ValueError):
        connected_components(s, neighbours=0)
