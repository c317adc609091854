"""Reference frames and two-scene layouts, against the renderer itself."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import splatfield as sf
from splatfield.camera import Camera
from splatfield.example import random_splats
from splatfield.imageio import to_uint8
from splatfield.viewer import compose, half_camera, reference_frame


def scene(seed: int = 0) -> sf.Splats:
    return random_splats(150, 2, seed=seed, extent=0.5, log_scale_range=(-3.0, -2.0), opacity_logit_range=(0.0, 3.0))


def camera() -> Camera:
    return Camera.look_at((0.3, -0.5, -2.5), (0.0, 0.0, 0.0), width=64, height=48)


def test_rgb_frame_is_the_renderers_image():
    s, cam = scene(), camera()
    expected = to_uint8(sf.render(s, cam, background=(1.0, 1.0, 1.0)).rgb.clamp(0, 1))
    np.testing.assert_array_equal(reference_frame(s, cam, background=(1.0, 1.0, 1.0)), expected)


def test_side_by_side_of_one_scene_is_its_full_view():
    # the two halves are one camera cut in two: with a tile-aligned split, the same pixels as the full image
    s, cam = scene(), camera()
    assert half_camera(cam, 0).width + half_camera(cam, 1).width == cam.width
    np.testing.assert_array_equal(compose(s, s, cam, "side by side"), reference_frame(s, cam))


def test_swipe_takes_each_side_from_its_scene():
    a, b, cam = scene(0), scene(1), camera()
    fa, fb = reference_frame(a, cam), reference_frame(b, cam)
    np.testing.assert_array_equal(compose(a, b, cam, "swipe", split=0.0), fb)
    np.testing.assert_array_equal(compose(a, b, cam, "swipe", split=1.0), fa)
    half = compose(a, b, cam, "swipe", split=0.5)
    np.testing.assert_array_equal(half[:, :31], fa[:, :31])
    np.testing.assert_array_equal(half[:, 33:], fb[:, 33:])
    assert (half[:, 31:33] == 255).all()  # the line between them


def test_difference_is_black_where_the_scenes_agree():
    a, cam = scene(0), camera()
    assert compose(a, a, cam, "difference").max() == 0
    assert compose(a, scene(1), cam, "difference").max() > 0


def test_depth_shows_the_nearer_splat_brighter_and_alpha_the_coverage():
    means = torch.tensor([[-0.4, 0.0, 1.0], [0.4, 0.0, 3.0]])
    s = sf.Splats(means=means, quats=torch.tensor([[1.0, 0, 0, 0]] * 2), log_scales=torch.full((2, 3), -2.5),
                  opacity_logits=torch.full((2,), 8.0), sh=torch.zeros(2, 1, 3))
    cam = Camera.look_at((0.0, 0.0, -1.0), (0.0, 0.0, 1.0), width=64, height=48, fov_y_degrees=60)
    depth = reference_frame(s, cam, "depth")[..., 0].astype(int)
    near_px = np.unravel_index(np.argmax(depth), depth.shape)
    assert near_px[1] < 32  # the near splat sits left of centre
    alpha = reference_frame(s, cam, "alpha")[..., 0]
    assert alpha[24, 0] == 0 and 230 <= alpha.max() <= 253  # one splat covers at most 0.99


def test_bad_channel_layout_and_split_are_errors():
    s, cam = scene(), camera()
    with pytest.raises(ValueError, match="channel"):
        reference_frame(s, cam, "normals")
    with pytest.raises(ValueError, match="layout"):
        compose(s, s, cam, "overlay")
    with pytest.raises(ValueError, match="split"):
        compose(s, s, cam, "swipe", split=1.5)
