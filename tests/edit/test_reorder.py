"""Tests of splatfield.edit.order: Morton reordering is a permutation that groups nearby splats."""

from __future__ import annotations

import torch
from _edit_scenes import labelled, small_scene

from splatfield.edit import morton_reorder
from splatfield.morton import morton_order


def test_morton_reorder_permutes_rows_with_their_extras():
    s = labelled(small_scene(500, sh_degree=1))
    out = morton_reorder(s)
    order = torch.from_numpy(morton_order(s.means.double().numpy()))
    assert out == s[order]
    assert sorted(order.tolist()) == list(range(500))
    # neighbours in the file are near in space: consecutive distances shrink against the original order
    step = lambda m: (m[1:] - m[:-1]).norm(dim=1).mean()  # noqa: E731
    assert step(out.means) < 0.5 * step(s.means)
    assert len(morton_reorder(s[:0])) == 0
