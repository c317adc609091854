"""render.contributions against a brute-force reference: each Gaussian rendered alone in white."""

from __future__ import annotations

import torch
from _dense_reference import dense_render

import splatfield as sf
from splatfield.example import random_splats
from splatfield.render import contributions


def _alone(s: sf.Splats, i: int) -> sf.Splats:
    """Colour 1 for Gaussian i, 0 (clamped) for every other; nothing else changes."""
    sh = torch.full_like(s.sh, -10.0)
    sh[i, 0] = (1.0 - 0.5) / sf.sh.C0
    return sf.Splats(means=s.means, quats=s.quats, log_scales=s.log_scales, opacity_logits=s.opacity_logits, sh=sh)


def test_contributions_equal_per_gaussian_renders():
    s = random_splats(25, 0, seed=3, log_scale_range=(-2.5, -1.5)).to(dtype=torch.float64)
    cam = sf.orbit_cameras(s, 1, 40, 30)[0]
    got = contributions(s, cam)
    bg = torch.zeros(3, dtype=torch.float64)
    # the white image of Gaussian i alone (others black but still occluding) is alpha_i T_i per pixel
    expected = torch.stack([dense_render(_alone(s, i), cam, bg)["rgb"][..., 0].sum() for i in range(len(s))])
    assert torch.allclose(got, expected, rtol=1e-6, atol=1e-9)
    assert float(got.sum()) == pytest_approx(float(sf.render(s, cam).alpha.sum()))


def test_pixel_weights_weigh_the_sum():
    s = random_splats(40, 0, seed=4).to(dtype=torch.float64)
    cam = sf.orbit_cameras(s, 1, 32, 24)[0]
    w = torch.zeros(24, 32, dtype=torch.float64)
    w[:, :16] = 1.0
    left, right = contributions(s, cam, w), contributions(s, cam, 1 - w)
    assert torch.allclose(left + right, contributions(s, cam))


def pytest_approx(v: float):
    import pytest

    return pytest.approx(v, rel=1e-6)
