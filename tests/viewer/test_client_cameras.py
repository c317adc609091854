"""The client camera conversions: OpenCV axes both sides, wxyz camera-to-world, vertical field of view."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from splatfield.camera import Camera
from splatfield.geometry import rotmat_to_quat
from splatfield.viewer import camera_from_pose, pose_of


def test_identity_pose_looks_down_plus_z_with_x_right_and_y_down():
    cam = camera_from_pose(np.zeros(3), np.array([1.0, 0, 0, 0]), math.radians(90), 200, 100)
    assert cam.fy == pytest.approx(50.0)  # half the height over tan(45 degrees)
    assert (cam.cx, cam.cy) == (100.0, 50.0)
    points = np.array([[0.0, 0.0, 5.0], [1.0, 0.0, 5.0], [0.0, 1.0, 5.0]])
    view = points @ cam.rotation.T + cam.translation
    pixels = (view @ cam.intrinsics.T)[:, :2] / view[:, 2:]
    np.testing.assert_allclose(pixels[0], (100, 50))
    assert pixels[1, 0] == pytest.approx(110) and pixels[2, 1] == pytest.approx(60)  # +x right, +y down


def test_pose_round_trip_reproduces_the_camera():
    cam = Camera.look_at((1.0, -2.0, -3.0), (0.2, 0.1, 0.0), width=320, height=240, fov_y_degrees=40)
    pose = pose_of(cam, 2.0)
    assert np.linalg.norm(pose["look_at"] - pose["position"]) == pytest.approx(2.0)
    assert pose["fov"] == pytest.approx(math.radians(40))
    wxyz = rotmat_to_quat(torch.as_tensor(cam.camera_to_world[:3, :3])[None])[0].numpy()
    back = camera_from_pose(pose["position"], wxyz, pose["fov"], 320, 240)
    np.testing.assert_allclose(back.world_to_camera, cam.world_to_camera, atol=1e-9)
    assert back.fy == pytest.approx(cam.fy)
    # the up direction the client is given is the image's upward axis in the world
    np.testing.assert_allclose(pose["up_direction"], -cam.camera_to_world[:3, 1], atol=1e-12)
