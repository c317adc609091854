"""Tests of splatfield.edit.filters: keep / delete / crop, the NaN rule of splat-transform's -N, SH bands."""

from __future__ import annotations

import math

import pytest
import torch
from _edit_scenes import labelled, small_scene

from splatfield.edit import crop_box, crop_sphere, delete, filter_nan, filter_sh, finite_mask, in_box, keep


def test_keep_and_delete_partition_the_scene_in_order_with_extras():
    s = labelled(small_scene(50))
    mask = s.means[:, 0] > 0
    kept, gone = keep(s, mask), delete(s, mask)
    assert len(kept) + len(gone) == 50
    assert torch.equal(kept.means, s.means[mask]) and torch.equal(gone.extras["label"], s.extras["label"][~mask])
    with pytest.raises(ValueError, match="bool tensor"):
        keep(s, torch.ones(50))


def test_crops_keep_what_the_regions_select():
    s = small_scene(200)
    assert crop_box(s, (-0.2, -0.2, -0.2), (0.3, 0.3, 0.3)) == s[in_box(s, (-0.2, -0.2, -0.2), (0.3, 0.3, 0.3))]
    ball = crop_sphere(s, (0.0, 0.0, 0.0), 0.3)
    assert len(ball) and bool((ball.means.norm(dim=1) < 0.3).all())
    assert len(ball) == int((s.means.to(torch.float64).norm(dim=1) < 0.3).sum())


def test_nan_filter_follows_splat_transforms_rule():
    s = small_scene(9, sh_degree=1).with_extras(score=torch.full((9,), math.nan))
    means, quats, ls, op, sh = (t.clone() for t in (s.means, s.quats, s.log_scales, s.opacity_logits, s.sh))
    op[0] = math.inf          # opacity exactly 1: kept
    ls[1, 2] = -math.inf      # zero size: kept
    means[2, 0] = math.nan    # removed
    op[3] = -math.inf         # removed (splat-transform accepts only +inf opacity)
    ls[4, 0] = math.inf       # removed
    quats[5] = 0.0            # zero quaternion: removed
    sh[6, 2, 1] = math.inf    # removed
    bad = s.replace(means=means, quats=quats, log_scales=ls, opacity_logits=op, sh=sh)
    assert finite_mask(bad).tolist() == [True, True, False, False, False, False, False, True, True]
    assert len(filter_nan(bad)) == 4  # the NaN extras column is not looked at


def test_sh_filter_drops_bands_and_never_pads():
    s = small_scene(5, sh_degree=3)
    assert torch.equal(filter_sh(s, 1).sh, s.sh[:, :4])
    low = small_scene(5, sh_degree=1)
    assert filter_sh(low, 3).sh_degree == 1
    with pytest.raises(ValueError, match="0..3"):
        filter_sh(s, 4)
