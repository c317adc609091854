"""transforms.json reading: intrinsics variants, the OpenGL -> OpenCV conversion, image-size fallback."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from splatfield.errors import CameraFormatError
from splatfield.io.cameras import load_cameras
from splatfield.io.nerf import read_transforms_json

# a camera at (0, 0, 4) looking down -z (OpenGL: the camera looks along its -z), y up
C2W_GL = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 4], [0, 0, 0, 1]]


def _write(tmp_path: Path, doc: dict, name: str = "transforms.json") -> Path:
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return path


def _project(cam, point) -> np.ndarray:
    x = cam.rotation @ np.asarray(point, dtype=float) + cam.translation
    assert x[2] > 0, "point behind the camera"
    return np.array([cam.fx * x[0] / x[2] + cam.cx, cam.fy * x[1] / x[2] + cam.cy])


def test_blender_style_angle_and_image_size_from_header(tmp_path):
    (tmp_path / "train").mkdir()
    Image.new("RGB", (40, 30)).save(tmp_path / "train" / "r_0.png")
    path = _write(tmp_path, {"camera_angle_x": 0.6911112070083618,
                             "frames": [{"file_path": "./train/r_0", "transform_matrix": C2W_GL}]})
    (cam,) = read_transforms_json(path)
    assert (cam.width, cam.height, cam.name) == (40, 30, "./train/r_0")
    assert cam.fx == pytest.approx(20 / math.tan(0.6911112070083618 / 2)) and cam.fy == cam.fx
    assert (cam.cx, cam.cy) == (20.0, 15.0)
    np.testing.assert_allclose(cam.center, [0, 0, 4], atol=1e-12)
    # the world origin is in front, at the image centre; world +y (OpenGL up) is at the top of the image
    np.testing.assert_allclose(_project(cam, [0, 0, 0]), [20, 15], atol=1e-9)
    assert _project(cam, [0, 0.5, 0])[1] < 15
    assert _project(cam, [0.5, 0, 0])[0] > 20  # world +x stays to the right
    assert load_cameras(path)[0].name == "./train/r_0"


def test_ngp_style_top_level_and_per_frame_intrinsics(tmp_path):
    c2w = np.array(C2W_GL, dtype=float)
    c2w[:3, 3] = [1, 2, 3]
    doc = {
        "fl_x": 500, "fl_y": 510, "cx": 321, "cy": 239, "w": 640, "h": 480,
        "aabb_scale": 16, "scale": 0.33, "offset": [0.5, 0.5, 0.5],
        "frames": [
            {"file_path": "images/a.jpg", "transform_matrix": c2w.tolist()},
            {"file_path": "images/b.jpg", "transform_matrix": c2w[:3].tolist(), "fl_x": 700, "w": 800},
        ],
    }
    a, b = read_transforms_json(_write(tmp_path, doc))
    assert (a.fx, a.fy, a.cx, a.cy, a.width, a.height) == (500, 510, 321, 239, 640, 480)
    assert (b.fx, b.fy, b.width, b.height) == (700, 510, 800, 480)
    np.testing.assert_allclose(a.center, [1, 2, 3], atol=1e-12)  # scale/offset are not applied
    # camera axes: OpenCV x = GL x, OpenCV y = -GL y, OpenCV z = -GL z
    np.testing.assert_allclose(a.camera_to_world[:3, :3], np.diag([1.0, -1.0, -1.0]), atol=1e-12)


def test_general_pose_conversion(tmp_path):
    # a camera at (3, 0, 0) looking at the origin, GL axes: z back = +x world, y up = +z world
    c2w = np.eye(4)
    c2w[:3, 0] = [0, 1, 0]  # right
    c2w[:3, 1] = [0, 0, 1]  # up
    c2w[:3, 2] = [1, 0, 0]  # back
    c2w[:3, 3] = [3, 0, 0]
    doc = {"fl_x": 100, "w": 64, "h": 48, "frames": [{"transform_matrix": c2w.tolist()}]}
    (cam,) = read_transforms_json(_write(tmp_path, doc))
    assert cam.fy == 100 and (cam.cx, cam.cy) == (32, 24)
    np.testing.assert_allclose(_project(cam, [0, 0, 0]), [32, 24], atol=1e-9)
    assert _project(cam, [0, 0, 1])[1] < 24 and _project(cam, [0, 1, 0])[0] > 32
    np.testing.assert_allclose(np.linalg.det(cam.rotation), 1.0)


def test_distortion_warns(tmp_path):
    doc = {"fl_x": 100, "w": 64, "h": 48, "k1": 0.1, "frames": [{"transform_matrix": C2W_GL}]}
    with pytest.warns(UserWarning, match="distortion ignored"):
        read_transforms_json(_write(tmp_path, doc))
    doc = {"fl_x": 100, "w": 64, "h": 48, "camera_model": "OPENCV_FISHEYE", "frames": [{"transform_matrix": C2W_GL}]}
    with pytest.warns(UserWarning, match="distortion ignored"):
        read_transforms_json(_write(tmp_path, doc))


@pytest.mark.parametrize(
    "doc, match",
    [
        ({"frames": []}, "empty"),
        ({"frames": {}}, "'frames' list"),
        ({"w": 64, "h": 48, "frames": [{"transform_matrix": C2W_GL}]}, "no focal length"),
        ({"fl_x": 100, "w": 64, "h": 48, "frames": [{}]}, "no 'transform_matrix'"),
        ({"fl_x": 100, "w": 64, "h": 48, "frames": [{"transform_matrix": [[1, 0], [0, 1]]}]}, "4x4"),
        ({"fl_x": 100, "w": 64, "h": 48, "frames": [{"transform_matrix": "eye"}]}, "4x4|numeric"),
        ({"fl_x": 100, "w": 64, "h": 48,
          "frames": [{"transform_matrix": (2 * np.eye(4)).tolist()}]}, "not a rigid"),
        ({"fl_x": "100", "w": 64, "h": 48, "frames": [{"transform_matrix": C2W_GL}]}, "finite number"),
        ({"fl_x": 100, "w": 64.5, "h": 48, "frames": [{"transform_matrix": C2W_GL}]}, "positive integers"),
        ({"camera_angle_x": 4.0, "w": 64, "h": 48, "frames": [{"transform_matrix": C2W_GL}]}, r"\(0, pi\)"),
        ({"fl_x": 100, "frames": [{"file_path": "missing.png", "transform_matrix": C2W_GL}]}, "not found"),
        ({"fl_x": 100, "frames": [{"transform_matrix": C2W_GL}]}, "no 'file_path'"),
        ({"fl_x": 100, "w": 64, "h": 48, "camera_model": "EQUIRECTANGULAR",
          "frames": [{"transform_matrix": C2W_GL}]}, "equirectangular"),
        ({"fl_x": 100, "w": 64, "h": 48, "frames": [3]}, "frame 0: a frame must be an object"),
    ],
)
def test_errors(tmp_path, doc, match):
    with pytest.raises(CameraFormatError, match=match):
        read_transforms_json(_write(tmp_path, doc))


def test_not_json(tmp_path):
    path = tmp_path / "transforms.json"
    path.write_text("{not json")
    with pytest.raises(CameraFormatError, match="not a JSON file"):
        read_transforms_json(path)
    (tmp_path / "bad.png").write_text("not an image")
    doc = {"fl_x": 100, "frames": [{"file_path": "bad.png", "transform_matrix": C2W_GL}]}
    with pytest.raises(CameraFormatError, match="cannot read the image size"):
        read_transforms_json(_write(tmp_path, doc))
