"""Pruning removes exactly the least significant fraction; significance as LightGaussian defines it."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from splatfield.compress import prune, significance
from splatfield.example import random_splats


def test_keep_fraction_removes_exactly_the_lowest():
    rng = np.random.default_rng(0)
    scores = rng.random(1000)
    keep = prune.keep_fraction(scores, 0.3)
    assert keep.sum() == 700
    assert scores[~keep].max() < scores[keep].min()


def test_keep_fraction_ties_are_deterministic():
    scores = np.array([1.0, 0.0, 0.0, 0.0, 2.0])
    np.testing.assert_array_equal(prune.keep_fraction(scores, 0.4), [True, True, False, False, True])
    np.testing.assert_array_equal(prune.keep_fraction(scores, 0.0), [True] * 5)
    assert not prune.keep_fraction(scores, 1.0).any()
    with pytest.raises(ValueError):
        prune.keep_fraction(scores, 1.5)


def test_prune_applies_the_mask():
    s = random_splats(10, 0, seed=0)
    keep = np.array([True, False] * 5)
    out = prune.prune(s, keep)
    assert torch.equal(out.means, s.means[::2])


def test_scores_are_significance_times_normalised_volume_to_the_tenth():
    s = random_splats(300, 0, seed=1)
    cams = significance.significance_cameras(s, 3, 64, 48)
    sig = significance.global_significance(s, cams)
    vol = s.log_scales.double().sum(1).exp().numpy()
    expected = sig * (vol / np.quantile(vol, 0.1)) ** 0.1
    assert np.allclose(significance.significance_scores(s, cams), expected, rtol=1e-6)
    assert len(cams) == 3 and len({round(float(c.center[1]), 6) for c in cams}) == 3  # three elevations


def test_learnt_mask_drops_hidden_gaussians_and_keeps_visible_ones():
    import splatfield as sf

    # an opaque wall, a Gaussian hidden right behind it, and one beside it in plain view
    means = torch.tensor([[0.0, 0.0, 0.0], [0.0, 0.0, 0.3], [1.2, 0.0, 0.0]])
    log_scales = torch.tensor([[-0.2, -0.2, -3.0], [-2.0, -2.0, -2.0], [-1.5, -1.5, -1.5]])
    s = sf.Splats(means=means, quats=torch.tensor([[1.0, 0, 0, 0]] * 3), log_scales=log_scales,
                  opacity_logits=torch.tensor([8.0, 4.0, 4.0]), sh=torch.tensor([[[1.0, 0.0, -1.0]]] * 3))
    cam = sf.Camera.look_at([0.3, 0.0, -4.0], [0.3, 0.0, 0.0], [0.0, -1.0, 0.0], 64, 48, 50.0)
    target = sf.render(s, cam).rgb
    keep = prune.learn_mask(s, [cam], [target], steps=60, weight=0.002)
    np.testing.assert_array_equal(keep, [True, False, True])
