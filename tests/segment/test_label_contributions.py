"""segment.contributions: per-(Gaussian, label) sums of alpha x T, against the renderer's contributions."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from _segment_scenes import blobs, cameras, front_camera, one_gaussian

import splatfield as sf
from splatfield.example import random_splats
from splatfield.render import contributions as render_contributions
from splatfield.render.visibility import bin_view
from splatfield.segment import contributions, resize_nearest
from splatfield.segment.contributions import view_label_sums


@pytest.fixture(scope="module")
def scene():
    s = random_splats(250, 0, seed=5, log_scale_range=(-3.0, -1.8)).to(dtype=torch.float64)
    cams = sf.orbit_cameras(s, 3, 40, 30)
    rng = np.random.default_rng(1)
    maps = [rng.integers(0, 4, (30, 40)) * 3 for _ in cams]  # labels 0, 3, 6, 9
    return s, cams, maps


def test_sum_over_labels_is_the_renderers_contribution(scene):
    s, cams, maps = scene
    votes = contributions(s, cams, maps)
    assert votes.labels.tolist() == [0, 3, 6, 9]
    expected = sum(render_contributions(s, c) for c in cams)
    assert torch.allclose(votes.total, expected, rtol=1e-10, atol=1e-12)
    assert float(expected.sum()) > 10  # the views see the scene


def test_each_label_is_the_contribution_to_its_pixels(scene):
    s, cams, maps = scene
    votes = contributions(s, cams, maps)
    for col, value in enumerate(votes.labels):
        expected = sum(render_contributions(s, c, torch.from_numpy((m == value).astype(np.float64)))
                       for c, m in zip(cams, maps, strict=True))
        assert torch.allclose(votes.weights[:, col], expected, rtol=1e-10, atol=1e-12)


def test_ignored_pixels_vote_for_nothing(scene):
    s, cams, maps = scene
    votes = contributions(s, cams, maps, ignore=3)
    assert votes.labels.tolist() == [0, 6, 9]
    keep = sum(render_contributions(s, c, torch.from_numpy((m != 3).astype(np.float64)))
               for c, m in zip(cams, maps, strict=True))
    assert torch.allclose(votes.total, keep, rtol=1e-10, atol=1e-12)


def test_pixel_counts_of_a_lone_gaussian_are_its_drawn_pixels():
    s = one_gaussian(0.05).replace(opacity_logits=torch.tensor([0.0]))  # opacity 0.5: never stops a pixel
    cam = front_camera(40, 30)
    m = np.zeros((30, 40), np.int64)
    m[:, 20:] = 1
    votes = contributions(s, [cam], [m])
    alpha = sf.render(s, cam).alpha.numpy()
    drawn = alpha >= 1 / 255 - 1e-12  # alone, a Gaussian is drawn wherever its alpha passes the threshold
    assert votes.pixels[0].tolist() == [int(drawn[:, :20].sum()), int(drawn[:, 20:].sum())]
    assert 20 < votes.pixels[0, 0] < votes.pixels[0, 1]  # it sits right of the centre
    assert votes.seen.tolist() == [1]
    assert votes.views[0].sum() == 1


def test_several_passes_give_the_same_sums(scene):
    s, cams, maps = scene
    bins = bin_view(s, cams[0])
    dense = maps[0] // 3
    one = view_label_sums(bins, dense, 4, len(s), boundary=True)
    many = view_label_sums(bins, dense, 4, len(s), boundary=True, max_rows=5)
    assert np.array_equal(one, many)
    assert one[..., 1].sum() > 0


def test_views_and_seen_count_per_view_winners():
    s, truth = blobs(80, seed=2)
    cams = cameras(s, 4, 48, 36)
    maps = [np.maximum(sf.segment.render_labels(s, c, truth).numpy(), 0) for c in cams]
    votes = contributions(s, cams, maps)
    assert int(votes.views.sum()) == int(votes.seen.sum())
    assert (votes.seen <= len(cams)).all() and (votes.views.sum(1) == votes.seen).all()


def test_unlabelled_views_and_small_maps():
    s, truth = blobs(80, seed=3)
    cams = cameras(s, 2, 48, 36)
    full = [np.maximum(sf.segment.render_labels(s, c, truth).numpy(), 0) for c in cams]
    one = contributions(s, cams, [full[0], None])
    assert torch.equal(one.weights, contributions(s, cams[:1], full[:1]).weights)
    # a half-size map is resized nearest-neighbour: the same votes as its upsampled copy
    half = [m[::2, ::2] for m in full]
    up = [np.repeat(np.repeat(m, 2, 0), 2, 1) for m in half]
    assert torch.equal(contributions(s, cams, half).weights, contributions(s, cams, up).weights)


def test_resize_nearest_known_answers():
    m = np.arange(6).reshape(2, 3)
    assert resize_nearest(m, 4, 6).tolist() == [[0, 0, 1, 1, 2, 2]] * 2 + [[3, 3, 4, 4, 5, 5]] * 2
    big = np.arange(16).reshape(4, 4)
    assert resize_nearest(big, 2, 2).tolist() == [[5, 7], [13, 15]]
    assert resize_nearest(m, 2, 3) is m


def test_bad_maps_are_value_errors(scene):
    s, cams, maps = scene
    with pytest.raises(ValueError, match="one map per camera"):
        contributions(s, cams, maps[:2])
    with pytest.raises(ValueError, match="integers"):
        contributions(s, cams[:1], [np.zeros((30, 40))])
    with pytest.raises(ValueError, match=r"\(H, W\)"):
        contributions(s, cams[:1], [np.zeros((30, 40, 3), np.int64)])
