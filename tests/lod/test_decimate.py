"""decimate: exact counts, what it merges, fine-tuning and its errors."""

from __future__ import annotations

import importlib
import math

import numpy as np
import pytest
import torch
from _lod_scenes import grid_scene, small_scene

import splatfield as sf
from splatfield.errors import SplatValidationError
from splatfield.lod import decimate, self_distill, target_count
from splatfield.lod.decimate import NEGLIGIBLE, SELECTION_STRIDE, _deleted, _without_negligible, significance_views
from splatfield.lod.moments import spread_saturated, surface
from splatfield.lod.pairwise import SPREAD

decimate_module = importlib.import_module("splatfield.lod.decimate")  # the name is also the function's


@pytest.mark.parametrize("n", [1, 37, 150, 299])
def test_decimate_returns_exactly_n(n):
    out = decimate(small_scene(300), n)
    assert len(out) == n and out.sh_degree == 1
    out.validate()


def test_the_full_count_is_the_scene_itself_and_zero_is_empty():
    s = small_scene(50)
    assert decimate(s, 50) is s
    empty = decimate(s, 0)
    assert len(empty) == 0 and empty.sh_degree == 1


def test_twins_merge_with_each_other():
    """A scene whose every disc has an identical twin decimates to half by merging each pair: the grid itself,
    with the weight of two on one surface (opacity 1.8, saturated) spread as spread_saturated says."""
    grid = grid_scene(6)
    twins = sf.Splats.concat([grid, grid])
    half = decimate(twins, len(grid))
    order = np.lexsort(half.means.numpy().T)
    expected = np.lexsort(grid.means.numpy().T)
    torch.testing.assert_close(half.means[order], grid.means[expected], rtol=0, atol=1e-6)
    disc = grid.scales.double().numpy()[:1]
    scales, opacity = spread_saturated(disc, 2 * 0.9 * surface(disc), SPREAD)
    np.testing.assert_allclose(np.sort(half.scales.numpy(), 1), np.sort(np.repeat(scales, len(grid), 0), 1), rtol=1e-4)
    np.testing.assert_allclose(half.opacities.numpy(), opacity[0], rtol=1e-5)


def test_negligible_splats_go_first_and_no_more_than_asked():
    sig = np.array([1.0, 0.0, 2.0, 0.001, 3.0, 0.002])
    assert NEGLIGIBLE * sig.mean() > 0.002
    np.testing.assert_array_equal(_without_negligible(sig, 10), [True, False, True, False, True, False])
    np.testing.assert_array_equal(_without_negligible(sig, 2), [True, False, True, False, True, True])


def test_a_share_of_one_is_pruning_by_significance():
    """Share 1 deletes every splat to go, the least significant first; share 0.5 half of them (the negligible
    ones counted)."""
    sig = np.array([5.0, 0.0, 2.0, 4.0, 3.0, 1.0, 6.0, 0.001])
    np.testing.assert_array_equal(_deleted(sig, 4, 1.0), [True, False, False, True, True, False, True, False])
    np.testing.assert_array_equal(_deleted(sig, 4, 0.5), [True, False, True, True, True, True, True, False])
    np.testing.assert_array_equal(_deleted(sig, 4, 0.0), _without_negligible(sig, 4))


def test_the_candidate_closest_to_the_original_is_kept(monkeypatch):
    """decimate returns, of its candidates (one per deletion share), the one whose renders on every third
    significance view are closest to the original's: no single share does better there."""
    s = small_scene(300, seed=4)
    n = 90
    views = significance_views(s)[::SELECTION_STRIDE]

    def err(x):
        with torch.no_grad():
            return sum(float(((sf.render(x, c).rgb.clamp(0, 1) - sf.render(s, c).rgb.clamp(0, 1)) ** 2).mean())
                       for c in views)

    chosen = decimate(s, n)
    singles = []
    for share in decimate_module.DELETION_SHARES:
        monkeypatch.setattr(decimate_module, "DELETION_SHARES", (share,))
        singles.append(decimate(s, n))
    errors = [err(x) for x in singles]
    assert err(chosen) == pytest.approx(min(errors), rel=1e-6)
    assert len({round(e, 12) for e in errors}) > 1  # the shares differ here: the choice is a real one


def test_decimation_renders_closer_than_random_pruning():
    s = grid_scene(16)
    cams = sf.orbit_cameras(s, 2, 96, 72)
    n = len(s) // 4
    merged = decimate(s, n)
    pruned = s[torch.randperm(len(s), generator=torch.Generator().manual_seed(0))[:n]]

    def err(x):
        return sum(float((sf.render(x, c).rgb - sf.render(s, c).rgb).abs().mean()) for c in cams)

    assert err(merged) < 0.5 * err(pruned)


def test_self_distillation_recovers_the_original():
    """Started from the original with every opacity logit 2 lower, distillation against the original's renders
    brings the renders most of the way back."""
    s = small_scene(60, sh_degree=0, seed=2)
    faded = s.replace(opacity_logits=s.opacity_logits - 2.0)
    views = sf.orbit_cameras(s, 3, 48, 36)
    with torch.no_grad():
        targets = [sf.render(s, c).rgb.clamp(0, 1) for c in views]

    def loss(x):
        return sum(float((sf.render(x, c).rgb - t).abs().mean()) for c, t in zip(views, targets, strict=True))

    tuned = self_distill(faded, s, 20, targets=targets, views=views, lr_scale=30.0)
    assert len(tuned) == 60
    assert loss(tuned) < 0.5 * loss(faded)


def test_self_distillation_keeps_its_input_when_it_does_not_improve():
    """Started from the original itself at a learning rate far too high, the steps can only make it worse:
    the input comes back unchanged (the same object)."""
    s = small_scene(60, sh_degree=1, seed=3)
    views = sf.orbit_cameras(s, 3, 48, 36)
    with torch.no_grad():
        targets = [sf.render(s, c).rgb.clamp(0, 1) for c in views]
    nudged = s.replace(means=s.means + 1e-4)  # a nonzero error, so that the gradient is not zero
    assert self_distill(nudged, s, 10, targets=targets, views=views, lr_scale=3000.0) is nudged


@pytest.mark.parametrize(("spec", "total", "expected"),
                         [("25%", 1000, 250), ("10.5%", 1000, 105), ("100%", 7, 7), ("0%", 7, 0), (300, 1000, 300),
                          ("300", 1000, 300), (" 5 %", 100, 5)])
def test_target_count(spec, total, expected):
    assert target_count(spec, total) == expected


@pytest.mark.parametrize("spec", ["25x", "-3", "101%", "1001", "", "1e3"])
def test_bad_target_counts_are_value_errors(spec):
    with pytest.raises(ValueError):
        target_count(spec, 1000)


def test_bad_arguments():
    s = small_scene(20)
    with pytest.raises(ValueError, match="count"):
        decimate(s, 21)
    with pytest.raises(ValueError, match="method"):
        decimate(s, 10, method="random")
    with pytest.raises(ValueError, match="steps"):
        decimate(s, 10, finetune_steps=-1)
    bad = s.replace(means=s.means.clone().index_fill_(0, torch.tensor([3]), math.nan))
    with pytest.raises(SplatValidationError):
        decimate(bad, 10)
