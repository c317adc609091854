"""Tests of splatfield.edit.projected: selections drawn on a camera's image."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import splatfield as sf
from _projection import project
from splatfield.camera import Camera
from splatfield.edit import in_image_mask, in_polygon, in_rectangle
from splatfield.example import random_splats


@pytest.fixture(scope="module")
def cam():
    return Camera.look_at((0.0, 0.0, -3.0), (0.0, 0.0, 0.0), width=64, height=48)


@pytest.fixture(scope="module")
def scene():
    s = random_splats(300, 0, seed=5, extent=0.8, log_scale_range=(-4.0, -3.0))
    means = s.means.clone()
    means[0] = torch.tensor([0.0, 0.0, -3.5])  # behind the camera: projects, but the view culls it
    return s.replace(means=means)


def test_rectangle_by_centre_is_half_open_in_pixels(scene, cam):
    u, v, depth = project(cam, scene.means.numpy())
    rect = (10.0, 5.0, 40.0, 30.0)
    want = (u >= 10) & (u < 40) & (v >= 5) & (v < 30) & (depth > 0.2)
    got = in_rectangle(scene, cam, rect).numpy()
    assert 10 < want.sum() < len(scene) and np.array_equal(got, want)
    with pytest.raises(ValueError, match="u0 <= u1"):
        in_rectangle(scene, cam, (40, 5, 10, 30))


def test_polygon_by_centre_uses_the_exact_centre(scene, cam):
    u, v, depth = project(cam, scene.means.numpy())
    tri = np.array([[5.0, 5.0], [60.0, 10.0], [20.0, 45.0]])

    def side(a, b):
        return (b[0] - a[0]) * (v - a[1]) - (b[1] - a[1]) * (u - a[0])

    s1, s2, s3 = side(tri[0], tri[1]), side(tri[1], tri[2]), side(tri[2], tri[0])
    want = (((s1 > 0) & (s2 > 0) & (s3 > 0)) | ((s1 < 0) & (s2 < 0) & (s3 < 0))) & (depth > 0.2)
    assert np.array_equal(in_polygon(scene, cam, tri).numpy(), want) and want.sum() > 10


def test_mask_is_read_at_the_centre_pixel(scene, cam):
    mask = torch.from_numpy(np.random.default_rng(0).random((48, 64)) < 0.3)
    u, v, depth = project(cam, scene.means.numpy())
    inside = (u >= 0) & (u < 64) & (v >= 0) & (v < 48) & (depth > 0.2)
    want = np.zeros(len(scene), dtype=bool)
    want[inside] = mask.numpy()[np.floor(v[inside]).astype(int), np.floor(u[inside]).astype(int)]
    assert np.array_equal(in_image_mask(scene, cam, mask).numpy(), want)
    with pytest.raises(ValueError, match="bool of shape"):
        in_image_mask(scene, cam, mask.float())


def test_footprint_catches_a_large_splat_whose_centre_is_outside(cam):
    big = random_splats(1, 0, seed=1)
    big = big.replace(means=torch.tensor([[0.3, 0.0, 0.0]]), log_scales=torch.full((1, 3), -1.5),
                      opacity_logits=torch.tensor([3.0]))
    u, _, _ = project(cam, big.means.numpy())
    rect = (0.0, 0.0, float(u[0]) - 3, 48.0)  # stops 3 pixels left of the centre
    assert not in_rectangle(big, cam, rect).item()
    assert in_rectangle(big, cam, rect, footprint=True).item()
    drawn = sf.render(big, cam).alpha > 0
    assert bool(drawn[:, : int(u[0]) - 3].any())  # the renderer does draw it there


def test_visible_surface_only_keeps_what_the_view_sees(cam):
    pair = random_splats(2, 0, seed=2)
    pair = pair.replace(means=torch.tensor([[0.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),  # the second behind the first
                        log_scales=torch.full((2, 3), -2.0), opacity_logits=torch.tensor([6.0, 6.0]))
    everything = (0.0, 0.0, 64.0, 48.0)
    assert in_rectangle(pair, cam, everything).tolist() == [True, True]
    assert in_rectangle(pair, cam, everything, min_transmittance=0.5).tolist() == [True, False]
    with pytest.raises(ValueError, match="min_transmittance"):
        in_rectangle(pair, cam, everything, min_transmittance=1.5)
