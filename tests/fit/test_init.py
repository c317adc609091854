"""The fitting frame and the first Gaussians: a similarity that changes no image, visual-hull sampling, sizes."""

from __future__ import annotations

import math

import numpy as np
import torch
from _fit_scenes import two_splats

from splatfield.camera import Camera
from splatfield.fit.init import (
    WorldFrame,
    initial_splats,
    knn_log_scales,
    look_at_centre,
    shell_points,
    visual_hull_points,
)
from splatfield.render import render


def _ring(n: int, radius: float, centre=(0.0, 0.0, 0.0), size: int = 64) -> list[Camera]:
    c = np.asarray(centre, dtype=float)
    return [Camera.look_at(c + radius * np.array([math.cos(a), -0.3, math.sin(a)]), c, width=size, height=size,
                           fov_y_degrees=40) for a in np.linspace(0, 2 * math.pi, n, endpoint=False)]


def test_the_fitting_frame_changes_no_image():
    cams = _ring(6, 7.0, centre=(3.0, -1.0, 2.0))
    frame = WorldFrame.of_cameras(cams)
    np.testing.assert_allclose(frame.centre, [3.0, -1.0 - 0.3 * 7 * 1, 2.0], atol=1e-12)
    assert math.isclose(frame.scale, 7.0, rel_tol=1e-12)  # the ring lies in one plane about its centroid
    world = two_splats().replace(means=two_splats().means * 7 + torch.tensor([3.0, -1.0, 2.0]),
                                 log_scales=two_splats().log_scales + math.log(7))
    local = frame.splats_from_world(world)
    for cam in cams[:3]:
        a = render(world, cam).rgb
        b = render(local, frame.camera(cam)).rgb
        torch.testing.assert_close(a, b, atol=2e-5, rtol=0)
    back = frame.splats_to_world(local)
    torch.testing.assert_close(back.means, world.means, atol=1e-5, rtol=0)
    torch.testing.assert_close(back.log_scales, world.log_scales, atol=1e-6, rtol=0)
    np.testing.assert_allclose(frame.points(world.means.double().numpy()), local.means.double().numpy(), atol=1e-6)


def test_look_at_centre_finds_the_point_the_cameras_look_at():
    np.testing.assert_allclose(look_at_centre(_ring(5, 3.0, centre=(1.0, 2.0, -1.0))), [1, 2, -1], atol=1e-2)


def _sphere_masks(cams: list[Camera], radius: float) -> list[np.ndarray]:
    """Exact silhouettes of a sphere at the origin: pixels whose ray passes within ``radius`` of it."""
    masks = []
    for cam in cams:
        v, u = np.mgrid[0:cam.height, 0:cam.width] + 0.5
        rays = np.stack([(u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, np.ones_like(u)], -1) @ cam.rotation
        rays /= np.linalg.norm(rays, axis=-1, keepdims=True)
        o = cam.center
        t = -(rays @ o)
        closest = o + t[..., None] * rays
        masks.append(np.linalg.norm(closest, axis=-1) <= radius)
    return masks


def test_visual_hull_of_a_sphere_fills_the_sphere():
    cams = _ring(8, 1.0, size=48) + [Camera.look_at((0, -1.0, 0.01), (0, 0, 0), width=48, height=48,
                                                    fov_y_degrees=40)]
    radius = 0.15
    pts = visual_hull_points(cams, 4000, torch.Generator().manual_seed(0), _sphere_masks(cams, radius))
    r = np.linalg.norm(pts, axis=1)
    # the hull of 9 views is a little larger than the sphere; points fill it (mean radius of a uniform ball: 3/4)
    assert r.max() < 1.35 * radius
    assert 0.6 * radius < r.mean() < 0.95 * radius
    # without silhouettes: the region every view's frustum holds, about the look-at point
    loose = visual_hull_points(cams, 1000, torch.Generator().manual_seed(0))
    assert np.linalg.norm(loose, axis=1).max() > 1.35 * radius


def test_initial_sizes_are_the_neighbour_spacing():
    g = np.stack(np.meshgrid(*[np.arange(6) * 0.1] * 3, indexing="ij"), -1).reshape(-1, 3)
    ls = knn_log_scales(g)
    interior = (g > 0.05).all(1) & (g < 0.45).all(1)
    np.testing.assert_allclose(ls[interior], math.log(0.1), atol=1e-9)
    t = initial_splats(g, np.full_like(g, 0.5), sh_degree=2, opacity=0.1, scale_factor=0.5)
    assert t["sh_rest"].shape == (216, 8, 3) and t["sh_dc"].shape == (216, 1, 3)
    torch.testing.assert_close(torch.sigmoid(t["opacity_logits"]), torch.full((216,), 0.1))
    torch.testing.assert_close(t["log_scales"][interior][:, 0], torch.full((int(interior.sum()),),
                                                                           math.log(0.05)), rtol=0, atol=1e-6)
    torch.testing.assert_close(t["sh_dc"], torch.zeros(216, 1, 3))  # grey is SH DC 0


def test_shell_points_lie_on_the_sphere_where_a_camera_sees_them():
    cams = _ring(4, 1.0, size=32)
    pts = shell_points(cams, 500, 3.0, torch.Generator().manual_seed(0))
    assert 0 < len(pts) <= 500
    np.testing.assert_allclose(np.linalg.norm(pts, axis=1), 3.0, rtol=1e-12)
    for p in pts[:50]:  # each in front of some camera and inside its image
        seen = False
        for cam in cams:
            x = cam.rotation @ p + cam.translation
            u, v = cam.fx * x[0] / x[2] + cam.cx, cam.fy * x[1] / x[2] + cam.cy
            seen |= bool(x[2] > 0 and 0 <= u < cam.width and 0 <= v < cam.height)
        assert seen
    # a 40-degree view sees a small part of the sphere: most of the drawn directions were left out
    assert float(np.abs(pts[:, 1]).max()) < 3.0 * 0.9
    again = shell_points(cams, 500, 3.0, torch.Generator().manual_seed(0))
    np.testing.assert_array_equal(pts, again)
