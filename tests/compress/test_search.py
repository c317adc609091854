"""The target search returns the lowest quality that meets the target (within its tolerance)."""

from __future__ import annotations

import pytest
import torch

import splatfield as sf
from splatfield.compress.search import Fidelity, mean_psnr, render_all, search_quality
from splatfield.example import random_splats


@pytest.fixture(scope="module")
def setting():
    s = random_splats(300, 0, seed=0, log_scale_range=(-3.0, -2.0))
    cams = sf.orbit_cameras(s, 2, 64, 48)
    noise = torch.randn(len(s), 3, generator=torch.Generator().manual_seed(1))

    def decode_at(q: float) -> sf.Splats:  # colour noise halving per unit of quality: 6 dB per unit
        sh = s.sh.clone()
        sh[:, 0] += noise * 0.05 * 2.0 ** -q
        return sf.Splats(means=s.means, quats=s.quats, log_scales=s.log_scales, opacity_logits=s.opacity_logits,
                         sh=sh)

    return s, cams, decode_at


@pytest.mark.parametrize("target", [30.0, 42.0])
def test_lowest_passing_quality(setting, target):
    s, cams, decode_at = setting
    fid = Fidelity(cams, render_all(s, cams))
    q, images = search_quality(decode_at, fid, target, start=0.0, tolerance=0.05)
    assert mean_psnr(images, fid.reference) >= target
    assert mean_psnr(render_all(decode_at(q - 0.05), cams), fid.reference) < target  # a bit lower fails
    assert len(fid.probes) <= 12
    assert min(p.quality for p in fid.probes if p.passed) == q


def test_unreachable_target_settles_where_the_fidelity_levels_off(setting):
    s, cams, decode_at = setting

    def levelling(q: float) -> sf.Splats:  # no better than quality 0, however high the quality
        return decode_at(min(q, 0.0))

    fid = Fidelity(cams, render_all(s, cams))
    q, images = search_quality(levelling, fid, 99.0, start=-2.0, highest=4.0)
    assert not any(p.passed for p in fid.probes)
    top = max(p.psnr for p in fid.probes)
    assert mean_psnr(images, fid.reference) >= top - 0.25
    assert q < 4.0  # not the highest quality: the bytes above the plateau buy nothing


def test_lpips_bound_pushes_the_quality_up(setting):
    s, cams, decode_at = setting
    fid = Fidelity(cams, render_all(s, cams))
    q_psnr, _ = search_quality(decode_at, fid, 30.0, tolerance=0.1)
    fid2 = Fidelity(cams, fid.reference)
    q_both, _ = search_quality(decode_at, fid2, 30.0, max_lpips=1e-4, tolerance=0.1)
    assert q_both > q_psnr
    assert all(p.lpips <= 1e-4 for p in fid2.probes if p.passed)
