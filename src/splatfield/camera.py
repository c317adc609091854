"""The pinhole camera type (OpenCV convention: x right, y down, z forward). Camera files are read and written
by :mod:`splatfield.io.cameras`; automatic framing is :mod:`splatfield.orbit`."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import torch

from .errors import CameraFormatError


@dataclass
class Camera:
    """A pinhole camera.

    Attributes:
        fx, fy, cx, cy: intrinsics in pixels (principal point measured from the top-left pixel corner).
        width, height: image size in pixels.
        world_to_camera: (4, 4) float64 rigid transform, x_cam = R x_world + t (OpenCV axes).
        name: optional label (image file name for cameras read from a dataset).
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    world_to_camera: np.ndarray = field(default_factory=lambda: np.eye(4))
    name: str = ""

    def __post_init__(self) -> None:
        self.world_to_camera = np.array(self.world_to_camera, dtype=np.float64)
        if self.world_to_camera.shape != (4, 4):
            raise CameraFormatError(f"world_to_camera must be 4x4, got shape {self.world_to_camera.shape}")
        if not np.isfinite(self.world_to_camera).all():
            raise CameraFormatError("world_to_camera has non-finite entries")
        if int(self.width) != self.width or int(self.height) != self.height or self.width <= 0 or self.height <= 0:
            raise CameraFormatError(f"image size must be positive integers, got {self.width}x{self.height}")
        self.width, self.height = int(self.width), int(self.height)
        if not (self.fx > 0 and self.fy > 0 and math.isfinite(self.fx) and math.isfinite(self.fy)):
            raise CameraFormatError(f"focal lengths must be positive and finite, got fx={self.fx}, fy={self.fy}")
        if not (math.isfinite(self.cx) and math.isfinite(self.cy)):
            raise CameraFormatError(f"principal point must be finite, got cx={self.cx}, cy={self.cy}")
        self.fx, self.fy, self.cx, self.cy = map(float, (self.fx, self.fy, self.cx, self.cy))

    # ------------------------------------------------------------------ derived quantities
    @property
    def rotation(self) -> np.ndarray:
        """(3, 3) world-to-camera rotation R."""
        return self.world_to_camera[:3, :3]

    @property
    def translation(self) -> np.ndarray:
        """(3,) world-to-camera translation t."""
        return self.world_to_camera[:3, 3]

    @property
    def center(self) -> np.ndarray:
        """(3,) camera centre in world coordinates, -R^T t."""
        return -self.rotation.T @ self.translation

    @property
    def camera_to_world(self) -> np.ndarray:
        return np.linalg.inv(self.world_to_camera)

    @property
    def intrinsics(self) -> np.ndarray:
        """(3, 3) matrix K."""
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1]], dtype=np.float64)

    @property
    def fov_x(self) -> float:
        return 2 * math.atan(self.width / (2 * self.fx))

    @property
    def fov_y(self) -> float:
        return 2 * math.atan(self.height / (2 * self.fy))

    def viewmat(self, device: str | torch.device = "cpu", dtype: torch.dtype = torch.float32) -> torch.Tensor:
        """(4, 4) world-to-camera matrix as a tensor."""
        return torch.as_tensor(self.world_to_camera, dtype=dtype, device=device)

    def K(self, device: str | torch.device = "cpu", dtype: torch.dtype = torch.float32) -> torch.Tensor:
        """(3, 3) intrinsics as a tensor."""
        return torch.as_tensor(self.intrinsics, dtype=dtype, device=device)

    def resized(self, width: int, height: int) -> Camera:
        """The same view at another resolution (intrinsics scaled)."""
        sx, sy = width / self.width, height / self.height
        return Camera(self.fx * sx, self.fy * sy, self.cx * sx, self.cy * sy, width, height,
                      self.world_to_camera.copy(), self.name)

    # ------------------------------------------------------------------ construction
    @classmethod
    def look_at(
        cls,
        eye: Sequence[float],
        target: Sequence[float],
        up: Sequence[float] = (0.0, -1.0, 0.0),
        width: int = 640,
        height: int = 480,
        fov_y_degrees: float = 50.0,
        name: str = "",
    ) -> Camera:
        """A camera at ``eye`` looking at ``target``; ``up`` is the world direction shown at the top.

        The default up is -y, the convention of graphdeco-inria PLY scenes (COLMAP frame, y down).
        """
        eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
        forward = target - eye
        if np.linalg.norm(forward) == 0:
            raise ValueError("look_at: eye and target coincide")
        forward /= np.linalg.norm(forward)
        right = np.cross(forward, up)  # camera x; image y (down) is then -up projected
        if np.linalg.norm(right) < 1e-9:
            raise ValueError("look_at: view direction is parallel to up")
        right /= np.linalg.norm(right)
        down = np.cross(forward, right)
        rot = np.stack([right, down, forward])  # rows: camera axes in world coords
        w2c = np.eye(4)
        w2c[:3, :3] = rot
        w2c[:3, 3] = -rot @ eye
        fy = 0.5 * height / math.tan(math.radians(fov_y_degrees) / 2)
        return cls(fy, fy, width / 2, height / 2, width, height, w2c, name)

    # ------------------------------------------------------------------ serialisation
    def to_dict(self) -> dict:
        return {
            "name": self.name, "width": self.width, "height": self.height,
            "fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy,
            "world_to_camera": self.world_to_camera.tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict) -> Camera:
        try:
            return cls(d["fx"], d["fy"], d["cx"], d["cy"], d["width"], d["height"],
                       np.asarray(d["world_to_camera"], dtype=np.float64), d.get("name", ""))
        except KeyError as e:
            raise CameraFormatError(f"camera entry lacks the field {e.args[0]!r}") from None
        except (TypeError, ValueError) as e:
            raise CameraFormatError(f"bad camera entry: {e}") from None
