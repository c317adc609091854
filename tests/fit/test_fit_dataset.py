"""Datasets: every loader reads what the writers wrote, distorted COLMAP models are refused, and the split."""

from __future__ import annotations

import json
import shutil
import warnings

import numpy as np
import pytest
from _fit_scenes import small_scene

from splatfield.camera import Camera
from splatfield.errors import CameraFormatError
from splatfield.fit import load_dataset, split_views
from splatfield.fit.dataset import Dataset, pose_groups
from splatfield.fit.synthetic import LAYOUTS, ring_cameras, sparse_points, write_dataset


@pytest.fixture(scope="module")
def scene():
    return small_scene(800)


@pytest.mark.parametrize("layout", LAYOUTS)
def test_loaders_read_what_the_writers_wrote(tmp_path, scene, layout):
    cams = ring_cameras(scene, 5, 40, 30)
    points = sparse_points(scene, 50, 0.0) if layout.startswith("colmap") else None
    ds = load_dataset(write_dataset(scene, cams, tmp_path, layout, points=points))
    assert ds.source == layout.split("-")[0]
    assert len(ds) == 5 and all(p.is_file() for p in ds.image_paths)
    by_name = {c.name: c for c in ds.cameras}
    for c in cams:
        got = by_name[c.name]
        assert (got.width, got.height) == (40, 30)
        np.testing.assert_allclose([got.fx, got.fy, got.cx, got.cy], [c.fx, c.fy, c.cx, c.cy], rtol=1e-12)
        np.testing.assert_allclose(got.world_to_camera, c.world_to_camera, atol=1e-12)
    if points is None:
        assert ds.points is None
    else:
        np.testing.assert_array_equal(ds.points, points[0])
        np.testing.assert_array_equal(ds.point_colors, points[1])


def test_the_file_itself_also_names_the_dataset(tmp_path, scene):
    cams = ring_cameras(scene, 3, 32, 24)
    write_dataset(scene, cams, tmp_path / "m", "middlebury")
    assert len(load_dataset(tmp_path / "m" / "scene_par.txt")) == 3
    write_dataset(scene, cams, tmp_path / "t", "transforms")
    assert len(load_dataset(tmp_path / "t")) == len(load_dataset(tmp_path / "t" / "transforms.json")) == 3


def test_colmap_model_directly_in_sparse_and_simple_pinhole(tmp_path, scene):
    root = write_dataset(scene, ring_cameras(scene, 3, 32, 24), tmp_path, "colmap-text")
    (tmp_path / "sparse" / "0").rename(tmp_path / "sparse0")
    shutil.rmtree(tmp_path / "sparse")
    (tmp_path / "sparse0").rename(tmp_path / "sparse")
    lines = (tmp_path / "sparse" / "cameras.txt").read_text().splitlines()
    # one SIMPLE_PINHOLE camera: f, cx, cy
    simple = [" ".join([*ln.split()[:1], "SIMPLE_PINHOLE", *ln.split()[2:5], *ln.split()[6:]])
              if not ln.startswith("#") else ln for ln in lines]
    (tmp_path / "sparse" / "cameras.txt").write_text("\n".join(simple) + "\n")
    ds = load_dataset(root)
    assert all(c.fx == c.fy for c in ds.cameras) and ds.points is None


def test_distorted_colmap_model_is_a_one_line_error(tmp_path, scene):
    write_dataset(scene, ring_cameras(scene, 2, 32, 24), tmp_path, "colmap-text")
    cams = tmp_path / "sparse" / "0" / "cameras.txt"
    text = cams.read_text().replace("PINHOLE 32 24", "OPENCV 32 24")
    cams.write_text("\n".join(ln + (" 0.1 0.0 0.0 0.0" if "OPENCV" in ln else "") for ln in text.splitlines()))
    with pytest.raises(CameraFormatError, match="distorted OPENCV model") as info:
        load_dataset(tmp_path)
    assert "\n" not in str(info.value)


def test_transforms_frames_without_images_are_skipped_with_one_warning(tmp_path, scene):
    path = write_dataset(scene, ring_cameras(scene, 4, 32, 24), tmp_path, "transforms")
    (tmp_path / "view_001.png").unlink()
    (tmp_path / "view_003.png").unlink()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ds = load_dataset(path)
    assert ds.names == ["view_000.png", "view_002.png"]
    assert [str(w.message) for w in caught if "skipped" in str(w.message)] == [
        f"{path}: 2 of 4 frames skipped: their image files are missing"]


def test_transforms_distortion_is_reported_with_its_values(tmp_path, scene):
    path = write_dataset(scene, ring_cameras(scene, 2, 32, 24), tmp_path, "transforms")
    doc = json.loads(path.read_text())
    doc["k1"] = 0.25
    path.write_text(json.dumps(doc))
    with pytest.warns(UserWarning, match=r"distortion ignored \(k1=0.25"):
        load_dataset(path)


def test_not_a_dataset(tmp_path):
    with pytest.raises(CameraFormatError, match="not a dataset"):
        load_dataset(tmp_path)
    with pytest.raises(FileNotFoundError):
        load_dataset(tmp_path / "missing")


def test_missing_photo_is_named(tmp_path, scene):
    write_dataset(scene, ring_cameras(scene, 2, 32, 24), tmp_path, "colmap")
    (tmp_path / "images" / "view_001.png").unlink()
    with pytest.raises(FileNotFoundError, match="view_001.png"):
        load_dataset(tmp_path)


def _dataset(cams: list[Camera]) -> Dataset:
    return Dataset(tuple(cams), tuple(f"{c.name}" for c in cams))  # type: ignore[arg-type]


def test_split_every_kth_and_duplicate_poses_on_one_side():
    cams = [Camera.look_at((np.cos(a), 0, np.sin(a)), (0, 0, 0), name=f"v{i:02d}")
            for i, a in enumerate(np.linspace(0, 6, 17))]
    train, test = split_views(_dataset(cams), 8)
    assert test == [0, 8, 16] and train == [i for i in range(17) if i not in test]
    # view 11 repeats the pose of held-out view 0 (as templeSR0011 repeats templeSR0001): it is held out too
    cams[11] = Camera(**{**vars(cams[0]), "name": "v11"})
    assert pose_groups(cams)[11] == 0
    with pytest.warns(UserWarning, match="share a pose"):
        train, test = split_views(_dataset(cams), 8)
    assert test == [0, 8, 11, 16] and 11 not in train
    assert split_views(_dataset(cams), 0) == (list(range(17)), [])
    train, test = split_views(_dataset(cams), 8, test_views=["v03", "v05"])
    assert test == [3, 5]
    with pytest.raises(ValueError, match="not in the dataset"):
        split_views(_dataset(cams), 8, test_views=["nope"])
