"""Photos at the training resolution: sizes, area averaging, premultiplied alpha over the background, levels."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from PIL import Image

from splatfield.camera import Camera
from splatfield.fit.dataset import Dataset
from splatfield.fit.images import ImageReadError, ViewImages, level_size, silhouette, training_size, uniform_background


def test_training_size():
    assert training_size(1000, 658) == (1000, 658)
    assert training_size(1000, 658, downscale=4) == (250, 164)
    assert training_size(640, 480, max_side=320) == (320, 240)
    assert training_size(640, 480, max_side=1000) == (640, 480)  # never up
    with pytest.raises(ValueError):
        training_size(640, 480, downscale=0.5)
    with pytest.raises(ValueError):
        training_size(640, 480, downscale=2, max_side=100)
    assert level_size(320, 240, 2) == (80, 60) and level_size(5, 3, 3) == (1, 1)


def _photo(tmp_path, arr: np.ndarray, name: str = "a.png") -> Dataset:
    Image.fromarray(arr).save(tmp_path / name)
    h, w = arr.shape[:2]
    cam = Camera(w, w, w / 2, h / 2, w, h, name=name)
    return Dataset((cam,), (tmp_path / name,))


def test_downscale_averages_areas_and_cameras_follow(tmp_path):
    arr = np.zeros((4, 8, 3), np.uint8)
    arr[:, 1::2] = 255  # columns alternate black / white: a 2x box filter makes them all grey
    images = ViewImages(_photo(tmp_path, arr), downscale=2)
    img = images.target(0, (0, 0, 0))
    assert img.shape == (2, 4, 3)
    np.testing.assert_allclose(img.numpy(), 0.5, atol=0.5 / 255)  # cached as 8-bit
    cam = images.camera(0)
    assert (cam.width, cam.height, cam.fx, cam.cx) == (4, 2, 4.0, 2.0)
    coarse = images.camera(0, level=1)
    assert (coarse.width, coarse.height, coarse.fx) == (2, 1, 2.0)
    assert images.target(0, (0, 0, 0), level=1).shape == (1, 2, 3)


def test_alpha_is_premultiplied_and_composited_over_the_background(tmp_path):
    arr = np.zeros((2, 4, 4), np.uint8)
    arr[..., 0] = 255  # red
    arr[:, :2, 3] = 255  # opaque left half, transparent right half
    images = ViewImages(_photo(tmp_path, arr), downscale=2)
    # after the 2x box filter: one pixel fully red, one transparent
    np.testing.assert_allclose(images.target(0, (0, 0, 1)).numpy(), [[[1, 0, 0], [0, 0, 1]]], atol=1e-6)
    np.testing.assert_allclose(images.alpha(0).numpy(), [[1, 0]], atol=1e-6)
    assert silhouette(images, 0, (0, 0, 0)).tolist() == [[True, False]]
    assert uniform_background(images, [0], (0, 0, 0))


def test_uniform_background_is_detected_from_the_borders(tmp_path):
    arr = np.zeros((20, 20, 3), np.uint8)
    arr[5:15, 5:15] = 200
    assert uniform_background(ViewImages(_photo(tmp_path, arr)), [0], (0, 0, 0))
    assert not uniform_background(ViewImages(_photo(tmp_path, arr)), [0], (1, 1, 1))
    mask = silhouette(ViewImages(_photo(tmp_path, arr)), 0, (0, 0, 0))
    assert int(mask.sum()) == 100 and bool(mask[10, 10]) and not bool(mask[0, 0])


def test_bad_photos(tmp_path):
    (tmp_path / "a.png").write_bytes(b"not an image")
    cam = Camera(8, 8, 4, 4, 8, 8, name="a.png")
    with pytest.raises(ImageReadError, match="cannot read"):
        ViewImages(Dataset((cam,), (tmp_path / "a.png",))).target(0, (0, 0, 0))
    wrong = Dataset((Camera(8, 8, 4, 4, 16, 8, name="b.png"),), (tmp_path / "b.png",))
    Image.fromarray(np.zeros((8, 8, 3), np.uint8)).save(tmp_path / "b.png")
    with pytest.raises(ImageReadError, match="8x8 but its camera says 16x8"):
        ViewImages(wrong).preload([0])
    assert torch.is_tensor(ViewImages(Dataset((cam.resized(8, 8),), (tmp_path / "b.png",))).target(0, (0, 0, 0)))
