"""Middlebury multi-view stereo camera files (``*_par.txt``, e.g. ``templeSR_par.txt``).

The file's first line is the number of images; then one line per image,
``name k11 k12 k13 k21 k22 k23 k31 k32 k33 r11 r12 r13 r21 r22 r23 r31 r32 r33 t1 t2 t3``, with the
projection ``K [R | t]`` and x_cam = R x_world + t (OpenCV axes, as :class:`~splatfield.camera.Camera`).

The principal point in these files puts the centre of the top-left pixel at (0, 0) (the calibration
convention of that data, as OpenCV's); :class:`~splatfield.camera.Camera` measures it from the pixel's
corner, so 0.5 is added to cx and cy (and subtracted on writing). The image size is read from each image's
header.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .._atomic import atomic_write
from ..camera import Camera
from ..errors import CameraFormatError

_FIELDS = 1 + 9 + 9 + 3


def read_middlebury_par(path: str | os.PathLike) -> list[Camera]:
    """The cameras of a Middlebury ``*_par.txt`` file, in file order; images are looked up beside it.

    Returns:
        One :class:`Camera` per line, ``name`` = the image file name.

    Raises:
        CameraFormatError: malformed lines, a count that disagrees with the lines, a skewed K, a
            non-rotation R, or an image whose size cannot be read.
    """
    from PIL import Image, UnidentifiedImageError

    path = Path(path)
    try:
        with open(path, encoding="utf-8") as f:
            lines = [(i + 1, line.split()) for i, line in enumerate(f) if line.strip()]
    except UnicodeDecodeError:
        raise CameraFormatError(f"{path}: not a Middlebury camera file (not text)") from None
    if not lines:
        raise CameraFormatError(f"{path}: empty file")
    (_, head), rows = lines[0], lines[1:]
    try:
        count = int(head[0]) if len(head) == 1 else -1
    except ValueError:
        count = -1
    if count < 0:
        raise CameraFormatError(f"{path}:1: expected the number of images, got {' '.join(head)!r}")
    if count != len(rows):
        raise CameraFormatError(f"{path}: header says {count} images but {len(rows)} lines follow")

    cams = []
    for lineno, fields in rows:
        where = f"{path}:{lineno}"
        if len(fields) != _FIELDS:
            raise CameraFormatError(f"{where}: expected 'name' and 21 numbers, got {len(fields)} fields")
        try:
            values = np.array([float(v) for v in fields[1:]], dtype=np.float64)
        except ValueError:
            raise CameraFormatError(f"{where}: bad number") from None
        k, rot, t = values[:9].reshape(3, 3), values[9:18].reshape(3, 3), values[18:]
        if not np.isfinite(values).all():
            raise CameraFormatError(f"{where}: non-finite value")
        if abs(k[0, 1]) > 1e-9 or np.any(np.abs(k[2] - [0, 0, 1]) > 1e-9) or abs(k[1, 0]) > 1e-9:
            raise CameraFormatError(f"{where}: K must be [[fx 0 cx] [0 fy cy] [0 0 1]] (no skew)")
        if not np.allclose(rot @ rot.T, np.eye(3), atol=1e-5) or np.linalg.det(rot) < 0:
            raise CameraFormatError(f"{where}: R is not a rotation matrix")
        image = path.parent / fields[0]
        try:
            with Image.open(image) as im:  # reads the header only
                width, height = im.size
        except (OSError, UnidentifiedImageError) as e:
            raise CameraFormatError(f"{where}: cannot read the size of image {image} ({e})") from None
        w2c = np.eye(4)
        w2c[:3, :3], w2c[:3, 3] = rot, t
        cams.append(Camera(k[0, 0], k[1, 1], k[0, 2] + 0.5, k[1, 2] + 0.5, width, height, w2c, fields[0]))
    return cams


def write_middlebury_par(cameras: Sequence[Camera], path: str | os.PathLike) -> None:
    """Write ``cameras`` as a Middlebury ``*_par.txt`` (atomically); each camera's ``name`` is its image file,
    which :func:`read_middlebury_par` expects beside the file."""
    if not cameras:
        raise ValueError("no cameras to write")
    for c in cameras:
        if not c.name or len(c.name.split()) != 1 or c.name != c.name.strip():
            raise ValueError(f"camera name {c.name!r} cannot be a Middlebury image name (one word)")
    lines = [f"{len(cameras)}"]
    for c in cameras:
        k = [c.fx, 0.0, c.cx - 0.5, 0.0, c.fy, c.cy - 0.5, 0.0, 0.0, 1.0]
        values = [*k, *c.rotation.reshape(-1), *c.translation]
        lines.append(" ".join([c.name, *(repr(float(v)) for v in values)]))
    with atomic_write(path, "w", encoding="utf-8") as f:
        f.write("\n".join(lines) + "\n")
