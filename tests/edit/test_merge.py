"""Tests of splatfield.edit.merge: SH degrees reconciled, extras aligned with missing-value markers."""

from __future__ import annotations

import math

import pytest
import torch
from _edit_scenes import camera, small_scene

import splatfield as sf
from splatfield.edit import merge, translate


def test_merge_pads_sh_with_zero_bands_that_change_no_pixel():
    a, b = small_scene(30, sh_degree=3, seed=1), translate(small_scene(30, sh_degree=0, seed=2), (0.2, 0, 0))
    m = merge([a, b])
    assert len(m) == 60 and m.sh_degree == 3
    assert torch.equal(m.sh[30:, 1:], torch.zeros(30, 15, 3)) and torch.equal(m.sh[:30], a.sh)
    cam = camera()
    # zero bands add no colour: the padded part renders at degree 3 exactly as it did at degree 0
    assert torch.equal(sf.render(m[30:], cam).rgb, sf.render(b, cam).rgb)


def test_extras_are_aligned_with_markers_fills_and_promotion():
    a = small_scene(4, seed=1).with_extras(label=torch.tensor([1, 2, 3, 4], dtype=torch.int32),
                                           score=torch.ones(4))
    b = small_scene(3, seed=2).with_extras(label=torch.tensor([7, 8, 9], dtype=torch.int64),
                                           seen=torch.ones(3, dtype=torch.bool))
    with pytest.raises(ValueError, match="'seen'.*fill"):
        merge([a, b])
    m = merge([a, b], fill={"seen": False}, source="scene")
    assert list(m.extras) == ["label", "score", "seen", "scene"]
    assert m.extras["label"].dtype == torch.int64 and m.extras["label"].tolist() == [1, 2, 3, 4, 7, 8, 9]
    assert m.extras["score"][:4].tolist() == [1.0] * 4 and all(math.isnan(v) for v in m.extras["score"][4:])
    assert m.extras["seen"].tolist() == [False] * 4 + [True] * 3
    assert m.extras["scene"].tolist() == [0] * 4 + [1] * 3
    c = small_scene(2, seed=3)
    assert merge([a, c]).extras["label"].tolist() == [1, 2, 3, 4, -1, -1]  # "unlabelled"
    with pytest.raises(ValueError, match="at least one"):
        merge([])
