"""Tests of splatfield.camera: look_at geometry, automatic framing at any scale, resizing, serialisation."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from splatfield.camera import Camera, load_cameras, orbit_cameras, robust_bounds, save_cameras
from splatfield.errors import CameraFormatError


def project(cam: Camera, points) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(u, v, depth) of (N, 3) world points, pixel coordinates from the image's top-left corner."""
    pts = np.atleast_2d(np.asarray(points, dtype=np.float64))
    x = pts @ cam.rotation.T + cam.translation
    return cam.fx * x[:, 0] / x[:, 2] + cam.cx, cam.fy * x[:, 1] / x[:, 2] + cam.cy, x[:, 2]


def box_corners(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.array([[(lo, hi)[i][0], (lo, hi)[j][1], (lo, hi)[k][2]] for i in (0, 1) for j in (0, 1)
                     for k in (0, 1)])


# ---------------------------------------------------------------------- look_at
@pytest.mark.parametrize(
    "eye, target, up",
    [((0, 0, -5), (0, 0, 0), (0, -1, 0)), ((3, 2, 1), (-1, 0.5, 4), (0, 0, 1)),
     ((100, -50, 20), (0, 0, 0), (0, 1, 0)), ((0.01, 0.02, 0.0), (0.0, 0.0, 0.03), (1, 1, 0))],
)
def test_look_at_centres_target_and_puts_up_at_the_top(eye, target, up):
    cam = Camera.look_at(eye, target, up, width=320, height=200, fov_y_degrees=40)
    u, v, z = project(cam, target)
    assert z[0] == pytest.approx(np.linalg.norm(np.subtract(target, eye)))
    assert (u[0], v[0]) == pytest.approx((160, 100), abs=1e-9)
    np.testing.assert_allclose(cam.center, eye, atol=1e-9)
    np.testing.assert_allclose(cam.rotation @ cam.rotation.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(cam.rotation) == pytest.approx(1.0)
    # a point displaced along `up` from the target lands straight above the image centre
    dist = np.linalg.norm(np.subtract(target, eye))
    u, v, _ = project(cam, np.asarray(target) + 0.05 * dist * np.asarray(up) / np.linalg.norm(up))
    assert v[0] < 100 - 1 and u[0] == pytest.approx(160, abs=1e-6)
    # the vertical field of view is the one asked for
    assert math.degrees(cam.fov_y) == pytest.approx(40)


def test_look_at_right_hand_side():
    # looking down +z with -y up (graphdeco scenes): world +x is on the right of the image
    cam = Camera.look_at((0, 0, -5), (0, 0, 0))
    u, _, _ = project(cam, (1, 0, 0))
    assert u[0] > cam.cx


def test_look_at_errors():
    with pytest.raises(ValueError, match="coincide"):
        Camera.look_at((1, 2, 3), (1, 2, 3))
    with pytest.raises(ValueError, match="parallel"):
        Camera.look_at((0, 0, 0), (0, 5, 0), up=(0, -1, 0))


# ---------------------------------------------------------------------- orbit framing
def _scene(scale: float, shape, seed: int = 0) -> np.ndarray:
    """Points filling an off-centre box of the given proportions, plus far floaters."""
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-1, 1, (4000, 3)) * np.asarray(shape) * scale + np.array([3.0, -2.0, 7.0]) * scale
    floaters = rng.normal(size=(40, 3)) * 1e4 * scale
    return np.vstack([pts, floaters])


def _worst_overflow(cams: list[Camera], points: np.ndarray) -> float:
    """Largest |offset from the image centre| / half image size over the points and views (<= 1 inside)."""
    worst = 0.0
    for c in cams:
        u, v, z = project(c, points)
        assert (z > 0).all(), "a scene point is behind the camera"
        worst = max(worst, np.max(np.abs(u - c.width / 2)) / (c.width / 2),
                    np.max(np.abs(v - c.height / 2)) / (c.height / 2))
    return worst


@pytest.mark.parametrize("scale", [0.2, 1.0, 1000.0])
@pytest.mark.parametrize("shape", [(1, 1, 1), (1, 0.1, 3), (5, 1, 0.2)])
def test_orbit_frames_scenes_of_any_scale(scale, shape):
    pts = _scene(scale, shape)
    lo, hi = robust_bounds(pts)
    corners = box_corners(lo, hi)
    for elevation in (0.0, 30.0, -60.0):
        # with the sphere around the robust box exactly tangent to the narrower field of view every point
        # of the box must be in view
        cams = orbit_cameras(pts, 6, width=400, height=300, elevation_degrees=elevation)
        assert len(cams) == 6 and len({c.name for c in cams}) == 6
        assert _worst_overflow(cams, corners) <= 1.0 + 1e-9
        # and the box is not a dot: it spans a good part of the narrower side
        assert _worst_overflow(cams, corners) > 0.4
        centre = (lo + hi) / 2
        for c in cams:
            u, v, _ = project(c, centre)
            assert (u[0], v[0]) == pytest.approx((200, 150), abs=1e-6)
            assert np.linalg.norm(c.center - centre) == pytest.approx(
                np.linalg.norm(hi - lo) / 2 / math.sin(math.radians(25)), rel=1e-9)


def test_orbit_default_distance_keeps_the_robust_box_in_view():
    pts = _scene(1.0, (1, 1, 1))
    cams = orbit_cameras(pts, 8)
    assert _worst_overflow(cams, box_corners(*robust_bounds(pts))) <= 1.0


def test_orbit_accepts_splats_like_objects_and_tensors():
    pts = torch.from_numpy(_scene(1.0, (1, 1, 1))).float()

    class Holder:
        means = pts

    a = orbit_cameras(Holder(), 3)
    b = orbit_cameras(pts, 3)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_allclose(x.world_to_camera, y.world_to_camera)


def test_orbit_errors():
    with pytest.raises(ValueError, match="at least one"):
        orbit_cameras(np.zeros((5, 3)), 0)
    with pytest.raises(ValueError, match="empty"):
        orbit_cameras(np.zeros((0, 3)), 3)


def test_orbit_of_a_single_point_still_gives_valid_cameras():
    cams = orbit_cameras(np.ones((10, 3)), 4)
    for c in cams:
        u, v, z = project(c, (1, 1, 1))
        assert z[0] > 0 and (u[0], v[0]) == pytest.approx((c.cx, c.cy), abs=1e-6)


def test_orbit_does_not_modify_the_callers_up_vector():
    up = np.array([0.0, -2.0, 0.0])
    orbit_cameras(_scene(1.0, (1, 1, 1)), 2, up=up)
    np.testing.assert_array_equal(up, [0.0, -2.0, 0.0])


def test_robust_bounds_ignore_floaters():
    pts = _scene(1.0, (1, 1, 1))
    lo, hi = robust_bounds(pts)
    assert np.all(lo > np.array([3, -2, 7]) - 1.01) and np.all(hi < np.array([3, -2, 7]) + 1.01)


# ---------------------------------------------------------------------- resizing
def test_resized_scales_the_image_of_every_point():
    cam = Camera.look_at((1, -2, -6), (0.2, 0.1, 0.3), width=640, height=480, name="v")
    half = cam.resized(320, 240)
    other = cam.resized(100, 50)  # a different aspect scales the axes independently
    pts = np.random.default_rng(0).uniform(-1, 1, (20, 3))
    u, v, _ = project(cam, pts)
    for c, (sx, sy) in ((half, (0.5, 0.5)), (other, (100 / 640, 50 / 480))):
        uu, vv, _ = project(c, pts)
        np.testing.assert_allclose(uu, u * sx, rtol=1e-12)
        np.testing.assert_allclose(vv, v * sy, rtol=1e-12)
        assert c.name == "v"
        np.testing.assert_array_equal(c.world_to_camera, cam.world_to_camera)
    half.world_to_camera[0, 3] += 1
    assert cam.world_to_camera[0, 3] != half.world_to_camera[0, 3]  # copied, not shared


# ---------------------------------------------------------------------- derived quantities and tensors
def test_derived_quantities():
    cam = Camera.look_at((1, 2, 3), (0, 0, 0), width=200, height=100, fov_y_degrees=60)
    np.testing.assert_allclose(cam.camera_to_world @ cam.world_to_camera, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(cam.camera_to_world[:3, 3], cam.center, atol=1e-12)
    assert cam.K().dtype == torch.float32 and cam.K().shape == (3, 3)
    assert cam.viewmat(dtype=torch.float64).numpy() == pytest.approx(cam.world_to_camera)
    assert cam.fov_x == pytest.approx(2 * math.atan(100 / cam.fx))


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


def test_camera_validation():
    with pytest.raises(CameraFormatError, match="4x4"):
        Camera(1, 1, 0, 0, 4, 4, np.eye(3))
    bad = np.eye(4)
    bad[0, 3] = np.nan
    with pytest.raises(CameraFormatError, match="non-finite"):
        Camera(1, 1, 0, 0, 4, 4, bad)
    with pytest.raises(CameraFormatError, match="size"):
        Camera(1, 1, 0, 0, 0, 4)
    with pytest.raises(CameraFormatError, match="focal"):
        Camera(-1, 1, 0, 0, 4, 4)
    with pytest.raises(CameraFormatError, match="focal"):
        Camera(1, float("nan"), 0, 0, 4, 4)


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
