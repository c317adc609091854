"""Euler angles and the two frames edits are given in: the scene's own (PLY) frame and PlayCanvas's.

Convention:
    - ``"ply"``: the frame of :class:`~splatfield.Splats`, as graphdeco-inria PLY files store scenes (COLMAP's:
      x right, y down, z forward for a camera at the identity).
    - ``"playcanvas"``: the world of PlayCanvas, SuperSplat and @playcanvas/splat-transform, which show a PLY
      scene turned 180 degrees about z (x left, y up, z forward): a point (x, y, z) of the PLY frame is
      (-x, -y, z) there (:data:`PLAYCANVAS_FROM_PLY`, its own inverse). splat-transform 3.7 reads every
      coordinate it is given (``-t``, ``-B``, ``-S``, ``-V x,...``) in that frame, so ``-t 0,1,0`` moves a PLY
      scene by (0, -1, 0) in the file. The turn is exact in floating point (sign changes only).
    - Euler angles are degrees, splat-transform's ``-r x,y,z`` (PlayCanvas's ``Quat.setFromEulerAngles``):
      ``R = Rz(z) Ry(y) Rx(x)``, i.e. turn about the fixed x axis first, then y, then z, each right-handed
      (``Rz(90)`` takes +x to +y). Given in the PlayCanvas frame, the same angles turn a PLY scene by
      ``F R F`` with F = diag(-1, -1, 1), which equals ``Rz(z) Ry(-y) Rx(-x)`` about the PLY axes.

``tests/edit/test_frames.py`` pins each statement, and checks them against the installed splat-transform.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..splats import Splats
from .transform import rotate

FRAMES = ("playcanvas", "ply")
PLAYCANVAS_FROM_PLY = np.diag([-1.0, -1.0, 1.0])
_TURN = (0.0, 0.0, 0.0, 1.0)  # the quaternion of PLAYCANVAS_FROM_PLY; its conjugate turns back exactly
_TURN_BACK = (0.0, 0.0, 0.0, -1.0)


def check_frame(frame: str) -> str:
    """``frame`` if it names one of :data:`FRAMES`, else ValueError."""
    if frame not in FRAMES:
        raise ValueError(f"unknown frame {frame!r}; choose one of {', '.join(FRAMES)}")
    return frame


def euler_to_rotmat(degrees: Sequence[float]) -> np.ndarray:
    """(3, 3) float64 ``Rz(z) Ry(y) Rx(x)`` of Euler angles (x, y, z) in degrees (splat-transform's ``-r``)."""
    angles = np.asarray(degrees, dtype=np.float64)
    if angles.shape != (3,) or not np.isfinite(angles).all():
        raise ValueError(f"Euler angles must be three finite numbers (degrees), got {degrees!r}")
    cx, cy, cz = np.cos(np.radians(angles))
    sx, sy, sz = np.sin(np.radians(angles))
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


def rotation_in_ply_frame(rotation: np.ndarray, frame: str) -> np.ndarray:
    """A rotation given in ``frame``, as it acts on the scene's (PLY-frame) coordinates."""
    if check_frame(frame) == "ply":
        return np.asarray(rotation, dtype=np.float64)
    return PLAYCANVAS_FROM_PLY @ np.asarray(rotation, dtype=np.float64) @ PLAYCANVAS_FROM_PLY


def to_playcanvas_frame(splats: Splats) -> Splats:
    """The scene in PlayCanvas's frame (turned 180 degrees about z: exact sign changes, SH included)."""
    return rotate(splats, _TURN)


def from_playcanvas_frame(splats: Splats) -> Splats:
    """Back from PlayCanvas's frame to the PLY frame, bit-exactly: ``from(to(s)) == s``."""
    return rotate(splats, _TURN_BACK)
