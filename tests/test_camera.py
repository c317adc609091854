"""Tests of splatfield.camera: look_at geometry, resizing, derived quantities, validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from _projection import project
from splatfield.camera import Camera
from splatfield.errors import CameraFormatError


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
