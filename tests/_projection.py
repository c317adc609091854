"""Test helpers: pinhole projection of world points and box corners, independent of the renderer."""

from __future__ import annotations

import numpy as np

from splatfield.camera import Camera


def project(cam: Camera, points) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(u, v, depth) of (N, 3) world points, pixel coordinates from the image's top-left corner."""
    pts = np.atleast_2d(np.asarray(points, dtype=np.float64))
    x = pts @ cam.rotation.T + cam.translation
    return cam.fx * x[:, 0] / x[:, 2] + cam.cx, cam.fy * x[:, 1] / x[:, 2] + cam.cy, x[:, 2]


def box_corners(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.array([[(lo, hi)[i][0], (lo, hi)[j][1], (lo, hi)[k][2]] for i in (0, 1) for j in (0, 1)
                     for k in (0, 1)])
