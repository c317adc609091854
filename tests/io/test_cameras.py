"""Tests of splatfield.io.cameras: the JSON camera file and the dispatch to the dataset readers."""

from __future__ import annotations

import json

import numpy as np
import pytest

from splatfield.camera import Camera
from splatfield.errors import CameraFormatError
from splatfield.io.cameras import load_cameras, save_cameras


# ---------------------------------------------------------------------- serialisation
def test_dict_and_file_round_trip(tmp_path):
    cams = [Camera.look_at((i, 1, -4), (0, 0, 0), width=64 + i, height=48, name=f"c{i}") for i in range(3)]
    cams.append(Camera(10.5, 11.25, 3.125, 4.0, 7, 9, np.eye(4)))
    for c in cams:
        back = Camera.from_dict(json.loads(json.dumps(c.to_dict())))
        assert back.to_dict() == c.to_dict()
    path = tmp_path / "cams.json"
    save_cameras(cams, path)
    loaded = load_cameras(path)
    assert [c.to_dict() for c in loaded] == [c.to_dict() for c in cams]
    assert json.loads(path.read_text())["convention"] == "opencv"
    assert not list(tmp_path.glob(".*.tmp"))


@pytest.mark.parametrize(
    "entry, match",
    [({"fx": 1, "fy": 1, "cx": 0, "cy": 0, "width": 4}, "'height'"),
     ({"fx": "a", "fy": 1, "cx": 0, "cy": 0, "width": 4, "height": 4, "world_to_camera": np.eye(4).tolist()},
      "bad camera entry"),
     ({"fx": 1, "fy": 1, "cx": 0, "cy": 0, "width": 4, "height": 4, "world_to_camera": [[1, 2], [3]]},
      "bad camera entry"),
     ([1, 2, 3], "bad camera entry")],
)
def test_from_dict_errors(entry, match):
    with pytest.raises(CameraFormatError, match=match):
        Camera.from_dict(entry)


@pytest.mark.parametrize(
    "text, match",
    [("{broken", "not a JSON camera file"), ("[1, 2]", "'cameras' list"), ('{"cameras": []}', "empty"),
     ('{"cameras": [{"fx": 1}]}', "lacks the field")],
)
def test_load_cameras_errors(tmp_path, text, match):
    path = tmp_path / "cams.json"
    path.write_text(text)
    with pytest.raises(CameraFormatError, match=match):
        load_cameras(path)


def test_load_cameras_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_cameras(tmp_path / "nope.json")


def test_load_cameras_dispatches_to_dataset_readers(tmp_path):
    from splatfield.io.colmap import write_colmap_cameras

    cams = [Camera.look_at((i, 0, -3), (0, 0, 0), width=32, height=24, name=f"im{i}.png") for i in range(2)]
    write_colmap_cameras(cams, tmp_path)
    assert [c.name for c in load_cameras(tmp_path)] == ["im0.png", "im1.png"]
    assert [c.name for c in load_cameras(tmp_path / "cameras.txt")] == ["im0.png", "im1.png"]
    doc = {"fl_x": 20, "w": 32, "h": 24, "frames": [{"file_path": "x.png", "transform_matrix": np.eye(4).tolist()}]}
    (tmp_path / "transforms.json").write_text(json.dumps(doc))
    assert [c.name for c in load_cameras(tmp_path / "transforms.json")] == ["x.png"]

