"""Between a browser client's camera (viser: position, orientation, vertical field of view, canvas size) and
:class:`~splatfield.camera.Camera`.

Convention: both follow OpenCV (x right, y down, z forward); viser's ``wxyz`` is the camera-to-world rotation
(``P_world = R p_camera + position``), quaternion order w, x, y, z; square pixels, principal point at the
image centre.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from ..camera import Camera
from ..geometry import quat_to_rotmat


def camera_from_pose(position: np.ndarray, wxyz: np.ndarray, fov_y: float, width: int, height: int,
                     name: str = "") -> Camera:
    """The :class:`Camera` a client with this pose (``fov_y`` in radians) and canvas size sees through."""
    r = quat_to_rotmat(torch.as_tensor(np.asarray(wxyz, dtype=np.float64))[None])[0].numpy()  # camera-to-world
    w2c = np.eye(4)
    w2c[:3, :3] = r.T
    w2c[:3, 3] = -r.T @ np.asarray(position, dtype=np.float64)
    fy = 0.5 * height / math.tan(fov_y / 2)
    return Camera(fy, fy, width / 2, height / 2, int(width), int(height), w2c, name)


def pose_of(camera: Camera, look_distance: float) -> dict:
    """What to set on a client's camera to look through ``camera``: position, look-at point ``look_distance``
    ahead, up direction and vertical field of view (radians). A principal point off the centre or non-square
    pixels cannot be shown and are ignored."""
    r = camera.camera_to_world[:3, :3]
    eye = camera.center
    return {"position": eye, "look_at": eye + look_distance * r[:, 2], "up_direction": -r[:, 1],
            "fov": 2 * math.atan(camera.height / (2 * camera.fy))}
