"""Tests of splatfield.edit.floaters on constructed scenes whose floaters are known."""

from __future__ import annotations

import math

import torch
from _edit_scenes import camera

import splatfield as sf
from splatfield.edit import floater_tests, remove_floaters, scale


def _scene() -> tuple[sf.Splats, dict[str, list[int]]]:
    """A dense sheet of small splats (20 x 20 on [-0.5, 0.5]^2 at z = 0) plus known extra splats."""
    g = torch.Generator().manual_seed(0)
    u = torch.linspace(-0.5, 0.5, 20)
    grid = torch.stack(torch.meshgrid(u, u, indexing="ij"), -1).reshape(-1, 2)
    sheet = torch.cat([grid, torch.zeros(400, 1)], 1)
    extra = torch.tensor([
        [0.0, 0.0, 1.0],     # 400: a speck in empty space: isolated
        [0.1, 0.1, 0.0],     # 401: a huge blob in the content: huge
        [3.0, 0.0, 3.0],     # 402-405: a sparse ring of big background splats far away: kept
        [-3.0, 0.0, 3.0], [0.0, 3.0, 3.0], [0.0, -3.0, 3.0],
        [0.2, -0.2, 0.0],    # 406: on the sheet but invisible: faint
    ])
    means = torch.cat([sheet, extra]) + torch.randn(407, 3, generator=g) * 1e-3
    log_scales = torch.full((407, 3), math.log(0.02))
    log_scales[401] = math.log(0.5)
    log_scales[402:406] = math.log(1.2)
    logits = torch.full((407,), 2.0)
    logits[406] = -7.0  # opacity < 1/255
    s = sf.Splats(means=means, quats=torch.tensor([[1.0, 0, 0, 0]]).repeat(407, 1), log_scales=log_scales,
                  opacity_logits=logits, sh=torch.randn(407, 1, 3, generator=g))
    return s, {"isolated": [400], "huge": [401], "faint": [406]}


def test_each_test_finds_its_floater_and_nothing_else():
    s, want = _scene()
    tests = floater_tests(s)
    for name, rows in want.items():
        assert torch.nonzero(tests[name]).flatten().tolist() == rows, name
    out, report = remove_floaters(s)
    assert (report.faint, report.huge, report.isolated, report.removed) == (1, 1, 1, 3)
    assert len(out) == 404 and bool((out.means[:, 2] < 2).sum() == 400)  # the background ring stays


def test_thresholds_are_relative_to_the_scene():
    s, _ = _scene()
    big = scale(s, 37.0)
    for name, mask in floater_tests(s).items():
        assert torch.equal(floater_tests(big)[name], mask), name


def test_faint_splats_are_invisible_so_removing_them_changes_no_pixel():
    s, _ = _scene()
    faint_only = floater_tests(s)["faint"]
    cam = camera()
    assert torch.equal(sf.render(s[~faint_only], cam).rgb, sf.render(s, cam).rgb)


def test_thresholds_can_be_loosened():
    s, _ = _scene()
    assert not floater_tests(s, isolation=1000.0)["isolated"].any()
    assert not floater_tests(s, max_size=10.0)["huge"].any()
    assert floater_tests(s, min_opacity=0.9)["faint"].all()
