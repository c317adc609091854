"""Tests of splatfield.edit.compose."""

from __future__ import annotations

import pytest
import torch

from splatfield.edit import side_by_side
from splatfield.orbit import robust_bounds
from splatfield.splats import Splats


def _blob(n: int, size: float, offset: float, seed: int, sh_degree: int = 0) -> Splats:
    g = torch.Generator().manual_seed(seed)
    return Splats(means=torch.rand(n, 3, generator=g) * size + offset,
                  quats=torch.nn.functional.normalize(torch.randn(n, 4, generator=g), dim=-1),
                  log_scales=torch.full((n, 3), -4.0), opacity_logits=torch.zeros(n),
                  sh=torch.randn(n, (sh_degree + 1) ** 2, 3, generator=g))


def test_side_by_side_normalised_scenes_are_unit_sized_in_a_row_with_labels():
    scenes = [_blob(100, 10.0, 5.0, 0), _blob(80, 0.1, -3.0, 1, sh_degree=2), _blob(60, 1.0, 0.0, 2)]
    merged, labels = side_by_side(scenes, gap=0.5)
    assert len(merged) == 240 and merged.sh_degree == 2
    assert labels.tolist() == [0] * 100 + [1] * 80 + [2] * 60
    for i, s in enumerate(scenes):
        part = merged[labels == i]
        lo, hi = robust_bounds(part.means)
        assert float(max(hi - lo)) == pytest.approx(1.0, rel=1e-5)  # robust extent 1 ...
        assert (lo + hi)[0] / 2 == pytest.approx(1.5 * i, abs=1e-5)  # ... centred at i * (1 + gap)
        factor = 1.0 / float(max(robust_bounds(s.means)[1] - robust_bounds(s.means)[0]))
        torch.testing.assert_close(part.log_scales, s.log_scales + torch.log(torch.tensor(factor)))
    # robust boxes do not overlap
    his = [robust_bounds(merged[labels == i].means)[1][0] for i in range(3)]
    los = [robust_bounds(merged[labels == i].means)[0][0] for i in range(3)]
    assert his[0] < los[1] and his[1] < los[2]


def test_side_by_side_without_normalising_keeps_sizes():
    a, b = _blob(50, 2.0, 0.0, 3), _blob(50, 1.0, 9.0, 4)
    merged, labels = side_by_side([a, b], normalise=False, gap=0.25)
    torch.testing.assert_close(merged.log_scales, torch.cat([a.log_scales, b.log_scales]))
    extent = max(float(max(hi - lo)) for lo, hi in (robust_bounds(a.means), robust_bounds(b.means)))
    ca = (robust_bounds(merged[labels == 0].means)[0][0] + robust_bounds(merged[labels == 0].means)[1][0]) / 2
    cb = (robust_bounds(merged[labels == 1].means)[0][0] + robust_bounds(merged[labels == 1].means)[1][0]) / 2
    assert cb - ca == pytest.approx(1.25 * extent, rel=1e-5)
    with pytest.raises(ValueError, match="non-empty"):
        side_by_side([a, Splats.empty()])


def test_side_by_side_leaves_the_scenes_extras_out():
    a = _blob(10, 1.0, 0.0, 0).with_extras(transform=torch.zeros(10))  # a column only one scene has
    merged, labels = side_by_side([a, _blob(5, 1.0, 0.0, 1)])
    assert merged.extras == {} and labels.tolist() == [0] * 10 + [1] * 5
