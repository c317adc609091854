"""Moment matching against the analytic moments of Gaussian mixtures."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from _lod_scenes import small_scene

from splatfield import Splats
from splatfield.geometry import quat_to_rotmat
from splatfield.lod.moments import (
    OPACITY_EPS,
    covariances,
    gaussian_from_covariance,
    merge_groups,
    merge_weights,
    moment_match,
    splats_arrays,
    spread_saturated,
    surface,
)


def _two() -> Splats:
    return Splats(
        means=torch.tensor([[0.0, 0.0, 0.0], [1.0, 2.0, -1.0]], dtype=torch.float64),
        quats=torch.tensor([[1.0, 0.0, 0.0, 0.0], [0.9, 0.1, -0.3, 0.2]], dtype=torch.float64),
        log_scales=torch.log(torch.tensor([[0.3, 0.2, 0.1], [0.5, 0.4, 0.05]], dtype=torch.float64)),
        opacity_logits=torch.logit(torch.tensor([0.6, 0.3], dtype=torch.float64)),
        sh=torch.tensor([[[0.1, 0.2, 0.3], [1.0, 0.0, -1.0]], [[0.5, 0.4, 0.3], [0.0, 2.0, 1.0]]],
                        dtype=torch.float64).repeat(1, 2, 1),
    )


def test_two_gaussians_merge_to_the_mixture_moments():
    s = _two()
    parent = moment_match(s, np.array([0, 0])).to(dtype=torch.float64)
    o = np.array([0.6, 0.3])
    sc = np.array([[0.3, 0.2, 0.1], [0.5, 0.4, 0.05]])
    w = o * (sc[:, 0] * sc[:, 1] + sc[:, 0] * sc[:, 2] + sc[:, 1] * sc[:, 2])
    p = w / w.sum()
    mu = s.means.numpy()
    cov = s.covariances.numpy()
    mean = p @ mu
    mixture = sum(p[i] * (cov[i] + np.outer(mu[i] - mean, mu[i] - mean)) for i in range(2))
    np.testing.assert_allclose(parent.means[0].numpy(), mean, atol=1e-6)
    np.testing.assert_allclose(parent.covariances[0].numpy(), mixture, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(parent.sh[0].numpy(), np.tensordot(p, s.sh.numpy(), 1), atol=1e-6)
    ps = parent.scales[0].numpy()
    expected_opacity = min(w.sum() / (ps[0] * ps[1] + ps[0] * ps[2] + ps[1] * ps[2]), 1 - OPACITY_EPS)
    assert float(parent.opacities[0]) == pytest.approx(expected_opacity, rel=1e-5)


def test_merge_weights_are_opacity_times_the_surface_proxy():
    scales = np.array([[1.0, 2.0, 3.0]])
    assert merge_weights(scales, np.array([0.5]))[0] == pytest.approx(0.5 * (2 + 3 + 6))


def test_the_mean_opacity_saturates_at_one():
    """Two identical opaque Gaussians on top of each other: twice the weight over the same surface."""
    s = _two()[[0, 0]]
    s = s.replace(opacity_logits=torch.full((2,), 3.0, dtype=torch.float64))
    parent = moment_match(s, np.array([0, 0])).to(dtype=torch.float64)
    np.testing.assert_allclose(parent.covariances[0].numpy(), s.covariances[0].numpy(), atol=1e-7)
    assert float(parent.opacities[0]) == pytest.approx(1 - OPACITY_EPS)


def test_a_single_member_group_is_the_gaussian_itself():
    s = small_scene(20, seed=3).to(dtype=torch.float64)
    same = moment_match(s, np.arange(20)).to(dtype=torch.float64)
    torch.testing.assert_close(same.means, s.means, rtol=0, atol=1e-6)
    torch.testing.assert_close(same.covariances, s.covariances, rtol=1e-5, atol=1e-9)
    torch.testing.assert_close(same.opacities, s.opacities, rtol=1e-5, atol=1e-7)
    torch.testing.assert_close(same.sh, s.sh, rtol=0, atol=1e-6)


def test_merging_in_stages_equals_merging_at_once():
    """With the summed weights carried up, moment matching is associative: pairs of pairs give the group."""
    a = splats_arrays(small_scene(4, seed=5))
    args = (a["means"], a["covs"], a["sh"])
    at_once = merge_groups(*args, a["weights"], a["weights"], np.arange(4), np.zeros(4, dtype=int), 1)
    mu, cov, sh, w, *_ = merge_groups(*args, a["weights"], a["weights"], np.arange(4), np.array([0, 0, 1, 1]), 2)
    staged = merge_groups(mu, cov, sh, w, w, np.arange(2), np.zeros(2, dtype=int), 1)
    for x, y in zip(at_once, staged, strict=True):
        np.testing.assert_allclose(x, y, rtol=1e-9, atol=1e-12)


def test_covariance_factors_into_a_rotation_and_descending_scales():
    s = small_scene(50, seed=1).to(dtype=torch.float64)
    cov = s.covariances.numpy()
    rot, scales = gaussian_from_covariance(cov)
    np.testing.assert_allclose(covariances(rot, scales), cov, rtol=1e-7, atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(rot), 1.0, atol=1e-9)
    assert (np.diff(scales, axis=1) <= 0).all()
    np.testing.assert_allclose(np.sort(scales, 1), np.sort(s.scales.numpy(), 1), rtol=1e-7)


def test_a_flat_covariance_keeps_a_finite_thin_scale():
    cov = np.diag([1.0, 0.25, 0.0])[None]
    rot, scales = gaussian_from_covariance(cov)
    assert np.isfinite(np.log(scales)).all() and scales[0, 2] < 1e-7


def test_spread_saturated_keeps_or_conserves_the_weight():
    scales = np.array([[0.1, 0.1, 0.01], [0.1, 0.1, 0.01]])
    weights = np.array([3.0, 0.5]) * surface(scales)  # the first saturates three times over, the second not
    clamped_scales, clamped = spread_saturated(scales, weights, 0.0)
    np.testing.assert_array_equal(clamped_scales, scales)
    assert clamped[0] == pytest.approx(1 - OPACITY_EPS) and clamped[1] == pytest.approx(0.5)
    grown, opacity = spread_saturated(scales, weights, 1.0)
    np.testing.assert_allclose(grown[0], scales[0] * np.sqrt(3.0))
    assert opacity[0] * surface(grown)[0] == pytest.approx(weights[0], rel=1e-6)
    np.testing.assert_array_equal(grown[1], scales[1])


def test_bad_groups_are_value_errors():
    s = small_scene(5)
    with pytest.raises(ValueError, match="shape"):
        moment_match(s, np.zeros(4))
    with pytest.raises(ValueError, match="at least one member"):
        moment_match(s, np.array([0, 0, 2, 2, 2]))


def test_rotations_of_merged_gaussians_are_proper():
    """The parent's quaternion turns its local axes onto the covariance's eigenvectors."""
    parent = moment_match(_two(), np.array([0, 0])).to(dtype=torch.float64)
    rot = quat_to_rotmat(parent.quats).numpy()[0]
    cov = parent.covariances.numpy()[0]
    np.testing.assert_allclose(rot.T @ cov @ rot, np.diag(parent.scales[0].numpy() ** 2), atol=1e-6)
