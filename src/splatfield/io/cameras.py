"""Camera files: splatfield's JSON (written by ``render``), COLMAP models, NeRF ``transforms.json`` and
Middlebury ``*_par.txt``; :func:`load_cameras` tells them apart."""

from __future__ import annotations

import json
import os
from collections.abc import Sequence

from .._atomic import atomic_write
from ..camera import Camera
from ..errors import CameraFormatError
from .colmap import read_colmap_cameras
from .middlebury import read_middlebury_par
from .nerf import read_transforms_json

CAMERA_JSON_FORMAT = "splatfield-cameras"


def save_cameras(cameras: Sequence[Camera], path: str | os.PathLike) -> None:
    """Write cameras to splatfield's JSON camera file (atomically)."""
    doc = {"format": CAMERA_JSON_FORMAT, "version": 1, "convention": "opencv",
           "cameras": [c.to_dict() for c in cameras]}
    with atomic_write(path, "w", encoding="utf-8") as f:
        json.dump(doc, f, indent=1)


def load_cameras(path: str | os.PathLike) -> list[Camera]:
    """Read splatfield's JSON camera file, a NeRF ``transforms.json``, a COLMAP model folder/file or a
    Middlebury multi-view ``*_par.txt`` file."""
    path = os.fspath(path)
    if path.endswith("_par.txt"):
        return read_middlebury_par(path)
    if os.path.isdir(path) or path.endswith((".bin", ".txt")):
        return read_colmap_cameras(path)
    try:
        with open(path, encoding="utf-8") as f:
            doc = json.load(f)
    except FileNotFoundError:
        raise
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise CameraFormatError(f"{path}: not a JSON camera file ({e})") from None
    if isinstance(doc, dict) and "frames" in doc:
        return read_transforms_json(path)
    if not isinstance(doc, dict) or not isinstance(doc.get("cameras"), list):
        raise CameraFormatError(f"{path}: expected an object with a 'cameras' list (splatfield camera JSON)")
    cams = [Camera.from_dict(c) for c in doc["cameras"]]
    if not cams:
        raise CameraFormatError(f"{path}: the camera list is empty")
    return cams
