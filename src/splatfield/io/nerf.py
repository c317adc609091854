"""NeRF-style ``transforms.json`` (Blender synthetic, instant-ngp, nerfstudio) camera files.

Intrinsics may be given at the top level, overridden per frame: ``fl_x``/``fl_y`` (pixels) or
``camera_angle_x``/``camera_angle_y`` (radians, full field of view), ``cx``/``cy`` (default: the image
centre, measured from the top-left image corner like :class:`~splatfield.camera.Camera`'s), ``w``/``h``.
When no size is given (the Blender synthetic scenes), it is read from each frame's image header.

``transform_matrix`` is camera-to-world with OpenGL/Blender camera axes (x right, y up, z back); it is
converted to an OpenCV world-to-camera by flipping the camera's y and z axes. Scene normalisations that
some tools store beside the frames (instant-ngp ``scale``/``offset``/``aabb_scale``, nerfstudio
``applied_transform``) are not applied: the cameras stay in the frame the matrices are written in.
Distortion coefficients (``k1``, ``k2``, ``p1``, ``p2``, ...) are ignored with a warning naming their
values, fisheye camera models too; equirectangular cameras are refused.
"""

from __future__ import annotations

import json
import math
import os
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .._atomic import atomic_write
from ..camera import Camera
from ..errors import CameraFormatError

# flips the camera's y and z axes: OpenGL (x right, y up, z back) <-> OpenCV (x right, y down, z forward)
_GL_TO_CV = np.diag([1.0, -1.0, -1.0, 1.0])
_DISTORTION_KEYS = ("k1", "k2", "k3", "k4", "p1", "p2")
# suffixes tried for frames whose file_path has none (Blender synthetic writes "./train/r_0")
_IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".PNG", ".JPG", ".JPEG")


def _number(value: Any, key: str, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise CameraFormatError(f"{where}: {key!r} must be a finite number, got {value!r}")
    return float(value)


def frame_image_path(folder: str | os.PathLike, file_path: str) -> Path | None:
    """The image file a frame's ``file_path`` names (relative to ``folder``; a path without a suffix is tried
    with the usual image suffixes, as the Blender scenes write them), or None when there is none."""
    path = Path(folder) / file_path
    candidates = [path] if path.suffix else []
    candidates += [path.with_name(path.name + s) for s in _IMAGE_SUFFIXES]
    return next((p for p in candidates if p.is_file()), None)


def _image_size(folder: Path, file_path: Any, where: str) -> tuple[int, int]:
    """(width, height) from the header of the frame's image."""
    from PIL import Image, UnidentifiedImageError

    if not isinstance(file_path, str):
        raise CameraFormatError(f"{where}: no 'w'/'h' given and no 'file_path' to read the image size from")
    p = frame_image_path(folder, file_path)
    if p is None:
        raise CameraFormatError(
            f"{where}: no 'w'/'h' given and the image {folder / file_path} was not found to read its size from"
        )
    try:
        with Image.open(p) as im:  # reads the header only
            return im.size
    except (OSError, UnidentifiedImageError) as e:
        raise CameraFormatError(f"{where}: cannot read the image size of {p} ({e})") from None


def _frame_camera(frame: Any, top: dict, folder: Path, where: str) -> tuple[Camera, list[str]]:
    """The frame's camera, and the distortion it had to ignore (e.g. ``["k1=0.1"]``, ``["OPENCV_FISHEYE"]``)."""
    if not isinstance(frame, dict):
        raise CameraFormatError(f"{where}: a frame must be an object")

    def get(key: str) -> Any:
        return frame.get(key, top.get(key))

    model = get("camera_model")
    if isinstance(model, str) and model.upper() == "EQUIRECTANGULAR":
        raise CameraFormatError(f"{where}: equirectangular cameras cannot be represented as pinhole cameras")
    fisheye = isinstance(model, str) and "FISHEYE" in model.upper()

    if get("w") is not None and get("h") is not None:
        width, height = _number(get("w"), "w", where), _number(get("h"), "h", where)
        if width != int(width) or height != int(height) or width <= 0 or height <= 0:
            raise CameraFormatError(f"{where}: image size must be positive integers, got {width}x{height}")
        width, height = int(width), int(height)
    else:
        width, height = _image_size(folder, frame.get("file_path"), where)

    def focal(fl_key: str, angle_key: str, size: int) -> float | None:
        if get(fl_key) is not None:
            return _number(get(fl_key), fl_key, where)
        if get(angle_key) is not None:
            angle = _number(get(angle_key), angle_key, where)
            if not 0 < angle < math.pi:
                raise CameraFormatError(f"{where}: {angle_key!r} must be in (0, pi) radians, got {angle}")
            return 0.5 * size / math.tan(angle / 2)
        return None

    fx = focal("fl_x", "camera_angle_x", width)
    fy = focal("fl_y", "camera_angle_y", height)
    if fx is None and fy is None:
        raise CameraFormatError(f"{where}: no focal length ('fl_x'/'fl_y' or 'camera_angle_x'/'camera_angle_y')")
    # square pixels when only one axis is given (the Blender scenes give camera_angle_x alone)
    fx = fy if fx is None else fx
    fy = fx if fy is None else fy
    cx = _number(get("cx"), "cx", where) if get("cx") is not None else width / 2
    cy = _number(get("cy"), "cy", where) if get("cy") is not None else height / 2

    if "transform_matrix" not in frame:
        raise CameraFormatError(f"{where}: the frame has no 'transform_matrix'")
    try:
        c2w = np.asarray(frame["transform_matrix"], dtype=np.float64)
    except (TypeError, ValueError):
        raise CameraFormatError(f"{where}: 'transform_matrix' is not a numeric matrix") from None
    if c2w.shape == (3, 4):
        c2w = np.vstack([c2w, [0.0, 0.0, 0.0, 1.0]])
    if c2w.shape != (4, 4) or not np.isfinite(c2w).all():
        raise CameraFormatError(f"{where}: 'transform_matrix' must be a finite 4x4 (or 3x4) matrix")
    rot = c2w[:3, :3]
    if not np.allclose(rot.T @ rot, np.eye(3), atol=1e-4) or np.linalg.det(rot) < 0:
        raise CameraFormatError(f"{where}: 'transform_matrix' is not a rigid camera-to-world transform")
    w2c = np.linalg.inv(c2w @ _GL_TO_CV)

    name = frame.get("file_path", "")
    distorted = [model.upper()] if fisheye else []
    distorted += [f"{k}={get(k)}" for k in _DISTORTION_KEYS if get(k) not in (None, 0)]
    try:
        cam = Camera(fx, fy, cx, cy, width, height, w2c, name if isinstance(name, str) else str(name))
    except CameraFormatError as e:
        raise CameraFormatError(f"{where}: {e}") from None
    return cam, distorted


def read_transforms_json(path: str | os.PathLike, skip_missing_images: bool = False) -> list[Camera]:
    """The cameras of a ``transforms.json``, in the order of its frames.

    Args:
        path: the JSON file; image paths (``file_path``) are relative to its folder.
        skip_missing_images: leave out the frames whose image file does not exist (one warning says how
            many), as a dataset for fitting needs; by default such frames are kept (only the poses matter).

    Returns:
        One :class:`Camera` per frame, ``name`` = the frame's ``file_path`` as written.

    Raises:
        CameraFormatError: not JSON, no frames, or a frame lacking a pose, focal length or image size.
    """
    path = Path(path)
    try:
        with open(path, encoding="utf-8") as f:
            doc = json.load(f)
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise CameraFormatError(f"{path}: not a JSON file ({e})") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("frames"), list):
        raise CameraFormatError(f"{path}: expected an object with a 'frames' list (NeRF transforms.json)")
    if not doc["frames"]:
        raise CameraFormatError(f"{path}: the 'frames' list is empty")
    frames = doc["frames"]
    if skip_missing_images:
        frames = [f for f in frames if not isinstance(f, dict) or
                  (isinstance(f.get("file_path"), str) and frame_image_path(path.parent, f["file_path"]))]
        if len(frames) < len(doc["frames"]):
            warnings.warn(f"{path}: {len(doc['frames']) - len(frames)} of {len(doc['frames'])} frames skipped: "
                          f"their image files are missing", stacklevel=2)
        if not frames:
            raise CameraFormatError(f"{path}: no frame has an image file")
    cams, distorted = [], []
    for i, frame in enumerate(frames):
        cam, d = _frame_camera(frame, doc, path.parent, f"{path}: frame {i}")
        cams.append(cam)
        distorted += [x for x in d if x not in distorted]
    if distorted:
        shown = ", ".join(distorted[:6]) + (f" and {len(distorted) - 6} more" if len(distorted) > 6 else "")
        warnings.warn(f"{path}: lens distortion ignored ({shown}; only the pinhole part is used)", stacklevel=2)
    return cams


def write_transforms_json(cameras: Sequence[Camera], path: str | os.PathLike,
                          file_paths: Sequence[str] | None = None) -> None:
    """Write ``cameras`` as a ``transforms.json`` (atomically), intrinsics and size per frame.

    Args:
        file_paths: each frame's ``file_path`` (relative to the file's folder); default the camera names.
    """
    names = [c.name for c in cameras] if file_paths is None else list(file_paths)
    if not cameras:
        raise ValueError("no cameras to write")
    if len(names) != len(cameras):
        raise ValueError(f"{len(names)} file paths for {len(cameras)} cameras")
    frames = []
    for c, name in zip(cameras, names, strict=True):
        c2w = c.camera_to_world @ _GL_TO_CV  # OpenCV camera axes -> OpenGL's
        frames.append({"file_path": name, "fl_x": c.fx, "fl_y": c.fy, "cx": c.cx, "cy": c.cy, "w": c.width,
                       "h": c.height, "transform_matrix": c2w.tolist()})
    with atomic_write(path, "w", encoding="utf-8") as f:
        json.dump({"frames": frames}, f, indent=1)
