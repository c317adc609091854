"""Mask folders and label PNGs: which mask belongs to which camera, and the values read back."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

import splatfield as sf
from splatfield.imageio import read_label_image, save_label_image
from splatfield.segment.masks import MaskFolderError, load_label_maps, match_masks


def _cams(names):
    return [sf.Camera(50, 50, 8, 6, 16, 12, name=n) for n in names]


def test_label_pngs_round_trip_8_and_16_bit(tmp_path):
    small = np.array([[0, 3], [255, -1]])
    save_label_image(small, tmp_path / "a.png")
    assert read_label_image(tmp_path / "a.png").tolist() == [[0, 3], [255, 0]]  # negative: background 0
    assert Image.open(tmp_path / "a.png").mode == "L"
    big = np.array([[0, 300], [65535, 7]])
    save_label_image(big, tmp_path / "b.png")
    assert read_label_image(tmp_path / "b.png").tolist() == big.tolist()
    with pytest.raises(ValueError, match="16-bit"):
        save_label_image(np.array([[70000]]), tmp_path / "c.png")


def test_palette_grey_rgb_and_colour_masks(tmp_path):
    p = Image.fromarray(np.array([[0, 1], [2, 1]], np.uint8), mode="L").convert("P")
    p.putpalette([0, 0, 0, 255, 0, 0, 0, 255, 0] + [0] * 759)
    p.save(tmp_path / "p.png")
    assert read_label_image(tmp_path / "p.png").tolist() == [[0, 1], [2, 1]]
    grey = np.repeat(np.array([[0, 9]], np.uint8)[..., None], 3, -1)
    Image.fromarray(grey).save(tmp_path / "g.png")
    assert read_label_image(tmp_path / "g.png").tolist() == [[0, 9]]
    colour = np.array([[[0, 0, 0], [255, 0, 0], [0, 0, 1]]], np.uint8)
    Image.fromarray(colour).save(tmp_path / "c.png")
    assert read_label_image(tmp_path / "c.png").tolist() == [[0, 255 << 16, 1]]


def test_masks_match_cameras_by_image_name(tmp_path):
    for stem in ("IMG_02", "IMG_01", "other"):
        save_label_image(np.zeros((6, 8), np.int64), tmp_path / f"{stem}.png")
    cams = _cams(["images/IMG_01.JPG", "IMG_02.jpg", "IMG_03.jpg", r"sub\IMG_02.JPG"])
    matched = match_masks(tmp_path, cams)
    assert [m.name if m else None for m in matched] == ["IMG_01.png", "IMG_02.png", None, "IMG_02.png"]
    maps = load_label_maps(tmp_path, cams)
    assert maps[2] is None and maps[0].shape == (6, 8)


def test_masks_in_camera_order_when_no_name_matches(tmp_path):
    for i in range(3):
        save_label_image(np.full((6, 8), i), tmp_path / f"mask_{i}.png")
    maps = load_label_maps(tmp_path, _cams(["a.jpg", "b.jpg", "c.jpg"]))
    assert [int(m[0, 0]) for m in maps] == [0, 1, 2]
    with pytest.raises(MaskFolderError, match="not one per camera"):
        match_masks(tmp_path, _cams(["a.jpg", "b.jpg"]))


def test_bad_mask_folders(tmp_path):
    with pytest.raises(FileNotFoundError):
        match_masks(tmp_path / "missing", _cams(["a"]))
    with pytest.raises(MaskFolderError, match="no mask images"):
        match_masks(tmp_path, _cams(["a"]))
    (tmp_path / "a.png").write_bytes(b"not a png")
    with pytest.raises(MaskFolderError, match="not a readable image"):
        load_label_maps(tmp_path, _cams(["a.jpg"]))
