"""Mask folders: which label image belongs to which camera."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path, PurePosixPath, PureWindowsPath

import numpy as np

from ..camera import Camera
from ..errors import SplatfieldError
from ..imageio import read_label_image

MASK_SUFFIXES = (".png",)


class MaskFolderError(SplatfieldError, ValueError):
    """A mask folder that matches no camera, or a mask that cannot be read."""


def image_stem(name: str) -> str:
    """The file stem of a camera's image name, whatever the separator ("images/IMG_01.JPG" -> "IMG_01")."""
    return PurePosixPath(PureWindowsPath(name).as_posix()).stem


def match_masks(folder: str | os.PathLike, cameras: Sequence[Camera]) -> list[Path | None]:
    """The mask file of each camera (None: the view has no mask).

    A mask belongs to a camera when its stem is the stem of the camera's image name (``IMG_01.JPG`` ->
    ``IMG_01.png``). When no mask is named after any camera and the folder holds exactly one mask per camera,
    they are taken in the cameras' order (masks sorted by name).
    """
    root = Path(folder)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: no such mask folder")
    files = sorted(p for p in root.iterdir() if p.is_file() and p.suffix.lower() in MASK_SUFFIXES)
    if not files:
        raise MaskFolderError(f"{root}: no mask images ({', '.join(MASK_SUFFIXES)}) in the folder")
    by_stem = {p.stem: p for p in files}
    matched = [by_stem.get(image_stem(c.name)) if c.name else None for c in cameras]
    if any(m is not None for m in matched):
        return matched
    if len(files) == len(cameras):
        return list(files)
    first = image_stem(cameras[0].name) if cameras and cameras[0].name else "(the first camera has no image name)"
    raise MaskFolderError(f"{root}: no mask is named after a camera's image (e.g. {first}.png), and its "
                          f"{len(files)} masks are not one per camera ({len(cameras)}) to take in order")


def load_label_maps(folder: str | os.PathLike, cameras: Sequence[Camera]) -> list[np.ndarray | None]:
    """Each camera's label map from ``folder`` (:func:`match_masks`), None where the view has no mask."""
    maps: list[np.ndarray | None] = []
    for path in match_masks(folder, cameras):
        if path is None:
            maps.append(None)
            continue
        try:
            maps.append(read_label_image(path))
        except OSError as e:
            raise MaskFolderError(f"{path}: not a readable image ({e})") from None
    return maps
