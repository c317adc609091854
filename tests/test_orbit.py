"""Tests of splatfield.orbit: automatic framing of scenes of any scale (and of an empty one)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from _projection import box_corners, project
from splatfield.camera import Camera
from splatfield.orbit import orbit_cameras, robust_bounds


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


def test_orbit_of_an_empty_scene_frames_the_unit_sphere_at_the_origin():
    cams = orbit_cameras(np.zeros((0, 3)), 4, 64, 48)
    assert len(cams) == 4
    for c in cams:
        u, v, z = project(c, (0, 0, 0))
        assert z[0] > 1 and (u[0], v[0]) == pytest.approx((c.cx, c.cy), abs=1e-6)
        # the unit sphere fits the narrower field of view: a point at distance 1 off-axis stays in the image
        assert np.linalg.norm(c.center) == pytest.approx(1 / math.sin(2 * math.atan(24 / c.fy) / 2), rel=1e-6)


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


def test_azimuth_offset_turns_the_ring():
    pts = np.random.default_rng(0).normal(size=(500, 3))
    base = orbit_cameras(pts, 4, 64, 48, elevation_degrees=0.0)
    turned = orbit_cameras(pts, 4, 64, 48, elevation_degrees=0.0, azimuth_degrees=90.0)
    # a quarter turn of a 4-view ring is the same ring, shifted by one view
    for i in range(4):
        assert np.allclose(turned[i].center, base[(i + 1) % 4].center, atol=1e-9)
    half = orbit_cameras(pts, 4, 64, 48, elevation_degrees=0.0, azimuth_degrees=45.0)
    centre = (base[0].center + base[2].center) / 2
    a, b = base[0].center - centre, half[0].center - centre
    assert math.degrees(math.acos(np.dot(a, b) / np.linalg.norm(a) / np.linalg.norm(b))) == pytest.approx(45.0)
