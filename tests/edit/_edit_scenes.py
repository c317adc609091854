"""Small scenes and cameras for the edit tests (fractions of a second to render at 64x48)."""

from __future__ import annotations

import numpy as np
import torch

import splatfield as sf
from splatfield.camera import Camera
from splatfield.example import random_splats


def small_scene(n: int = 60, sh_degree: int = 3, seed: int = 0, sh_std: float = 0.4) -> sf.Splats:
    """``n`` random Gaussians in [-0.5, 0.5]^3, mid-sized, with strong view-dependent colour."""
    return random_splats(n, sh_degree, seed=seed, extent=0.5, log_scale_range=(-3.0, -2.0),
                         opacity_logit_range=(-1.0, 3.0), higher_sh_std=sh_std)


def camera(width: int = 64, height: int = 48) -> Camera:
    return Camera.look_at((0.4, -0.6, -2.5), (0.0, 0.0, 0.0), width=width, height=height)


def moved_camera(cam: Camera, rotation: np.ndarray, scale: float = 1.0,
                 translation=(0.0, 0.0, 0.0)) -> Camera:
    """The camera that sees the scene mapped by x -> scale R x + t as ``cam`` saw the original.

    For a similarity (scale != 1) the camera moves with the scene and keeps its orientation; its image is the
    same because perspective projection is invariant to scaling the scene and the camera centre together.
    """
    rot = np.asarray(rotation, dtype=np.float64)
    t = np.asarray(translation, dtype=np.float64)
    r_cam = cam.rotation @ rot.T
    centre = scale * rot @ cam.center + t
    w2c = np.eye(4)
    w2c[:3, :3] = r_cam
    w2c[:3, 3] = -r_cam @ centre
    return Camera(cam.fx, cam.fy, cam.cx, cam.cy, cam.width, cam.height, w2c)


def labelled(s: sf.Splats) -> sf.Splats:
    return s.with_extras(label=torch.arange(len(s), dtype=torch.int32) % 4)
