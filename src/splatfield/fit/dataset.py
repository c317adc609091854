"""Posed photos of one scene: COLMAP models, NeRF ``transforms.json`` and Middlebury ``*_par.txt`` datasets.

Convention:
    - Cameras are :class:`~splatfield.camera.Camera` (OpenCV axes, x_cam = R x_world + t, principal point
      from the top-left image corner) at the photos' own resolution, in the dataset's world frame.
    - Views are in the order 3DGS uses: COLMAP images sorted by name, Middlebury and transforms.json
      frames in file order. The train/test split (:func:`split_views`) counts in that order.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..camera import Camera
from ..errors import CameraFormatError
from ..io.colmap import read_colmap_cameras, read_colmap_points
from ..io.middlebury import read_middlebury_par
from ..io.nerf import frame_image_path, read_transforms_json

SOURCES = ("colmap", "transforms", "middlebury")
# poses this close (relative to the spread of the cameras; rotation in radians) are the same pose
SAME_POSE_TOLERANCE = 1e-5


@dataclass(frozen=True)
class Dataset:
    """Photos with calibrated cameras, and the sparse points of the reconstruction when there are any.

    Attributes:
        cameras: one camera per photo, at the photo's resolution.
        image_paths: the photo files, in the same order.
        points: (P, 3) float64 sparse points (COLMAP), or None.
        point_colors: (P, 3) uint8 colours of ``points``, or None.
        source: "colmap", "transforms" or "middlebury".
        root: the folder the dataset was read from.
    """

    cameras: tuple[Camera, ...]
    image_paths: tuple[Path, ...]
    points: np.ndarray | None = None
    point_colors: np.ndarray | None = None
    source: str = "colmap"
    root: Path = Path(".")

    def __post_init__(self) -> None:
        if len(self.cameras) != len(self.image_paths):
            raise ValueError(f"{len(self.cameras)} cameras for {len(self.image_paths)} images")
        if not self.cameras:
            raise CameraFormatError(f"{self.root}: the dataset has no views")
        if (self.points is None) != (self.point_colors is None):
            raise ValueError("points and point_colors go together")
        if self.points is not None and (self.points.ndim != 2 or self.points.shape[1] != 3
                                        or self.point_colors.shape != self.points.shape):
            raise ValueError(f"points must be (P, 3) with colours of the same shape, got {self.points.shape} "
                             f"and {self.point_colors.shape}")

    def __len__(self) -> int:
        return len(self.cameras)

    @property
    def names(self) -> list[str]:
        return [c.name for c in self.cameras]


def _find_one(folder: Path, pattern: str) -> Path | None:
    found = sorted(folder.glob(pattern))
    if len(found) > 1:
        raise CameraFormatError(f"{folder}: several {pattern} files ({', '.join(p.name for p in found)}); "
                                f"name the one to use")
    return found[0] if found else None


def _has_colmap_model(folder: Path) -> bool:
    return any((d / f"cameras{ext}").is_file() and (d / f"images{ext}").is_file()
               for d in (folder / "sparse" / "0", folder / "sparse", folder) for ext in (".bin", ".txt"))


def _missing(paths: Sequence[Path], root: Path) -> None:
    missing = [p for p in paths if not p.is_file()]
    if missing:
        more = f" and {len(missing) - 1} more" if len(missing) > 1 else ""
        raise FileNotFoundError(f"{root}: image {missing[0]} is missing{more}")


def load_colmap(root: str | os.PathLike) -> Dataset:
    """A COLMAP dataset: ``images/`` beside ``sparse/0/`` (or ``sparse/``, or the model in the folder itself).

    Raises:
        CameraFormatError: no model, a malformed one, or a camera with lens distortion (the photos must be
            undistorted: PINHOLE / SIMPLE_PINHOLE, as ``colmap image_undistorter`` writes them).
    """
    root = Path(root)
    cams = read_colmap_cameras(root, distortion="error")
    image_dir = root / "images"
    if not image_dir.is_dir():
        raise CameraFormatError(f"{root}: no images/ folder beside the COLMAP model")
    paths = tuple(image_dir / c.name for c in cams)
    _missing(paths, root)
    pts = read_colmap_points(root)
    xyz, rgb = pts if pts is not None and len(pts[0]) else (None, None)
    return Dataset(tuple(cams), paths, xyz, rgb, "colmap", root)


def load_transforms(path: str | os.PathLike) -> Dataset:
    """A NeRF / instant-ngp ``transforms.json`` (or its folder); frames without an image are skipped with one
    warning, and ignored lens distortion is reported (see :func:`splatfield.io.nerf.read_transforms_json`)."""
    path = Path(path)
    if path.is_dir():
        path = path / "transforms.json"
    cams = read_transforms_json(path, skip_missing_images=True)
    paths = tuple(frame_image_path(path.parent, c.name) for c in cams)
    return Dataset(tuple(cams), paths, None, None, "transforms", path.parent)  # type: ignore[arg-type]


def load_middlebury(path: str | os.PathLike) -> Dataset:
    """A Middlebury multi-view folder (its ``*_par.txt`` found inside) or the ``*_par.txt`` file itself."""
    path = Path(path)
    if path.is_dir():
        found = _find_one(path, "*_par.txt")
        if found is None:
            raise CameraFormatError(f"{path}: no *_par.txt camera file in the folder")
        path = found
    cams = read_middlebury_par(path)
    paths = tuple(path.parent / c.name for c in cams)
    _missing(paths, path.parent)
    return Dataset(tuple(cams), paths, None, None, "middlebury", path.parent)


def load_dataset(path: str | os.PathLike) -> Dataset:
    """The dataset at ``path``: a COLMAP folder (``images/`` + ``sparse/`` or ``sparse/0/``), a
    ``transforms.json`` or its folder, or a Middlebury folder / ``*_par.txt`` file.

    Raises:
        FileNotFoundError: ``path`` does not exist, or a photo is missing.
        CameraFormatError: none of the layouts above, or a malformed camera file.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no such file or folder: {path}")
    if path.is_file():
        if path.name.endswith("_par.txt"):
            return load_middlebury(path)
        if path.suffix == ".json":
            return load_transforms(path)
        raise CameraFormatError(f"{path}: not a dataset (expected a transforms.json, a *_par.txt or a folder)")
    if (path / "transforms.json").is_file():
        return load_transforms(path)
    if _has_colmap_model(path):
        return load_colmap(path)
    if _find_one(path, "*_par.txt") is not None:
        return load_middlebury(path)
    raise CameraFormatError(
        f"{path}: not a dataset (expected images/ + sparse/ (COLMAP), transforms.json, or a Middlebury *_par.txt)"
    )


def pose_groups(cameras: Sequence[Camera], tolerance: float = SAME_POSE_TOLERANCE) -> list[int]:
    """For each camera, the index of the first camera with the same pose (itself when it is the first).

    Two poses are the same when their centres are within ``tolerance`` of the cameras' spread and their
    rotations within ``tolerance`` radians (a photo taken twice from one place, as templeSparseRing has).
    """
    centres = np.stack([c.center for c in cameras])
    spread = max(float(np.linalg.norm(centres - centres.mean(0), axis=1).max()), 1e-12)
    group = list(range(len(cameras)))
    for j in range(len(cameras)):
        for i in range(j):
            if group[i] != i:
                continue
            near = np.linalg.norm(centres[i] - centres[j]) <= tolerance * spread
            # the rotation angle between the two: |R_i R_j^T - I|_F = 2 sqrt(2) sin(angle / 2)
            turn = np.linalg.norm(cameras[i].rotation @ cameras[j].rotation.T - np.eye(3)) / (2 * np.sqrt(2))
            if near and turn <= np.sin(tolerance / 2):
                group[j] = i
                break
    return group


def split_views(dataset: Dataset, test_every: int = 8,
                test_views: Sequence[str] | None = None) -> tuple[list[int], list[int]]:
    """(train indices, test indices): every ``test_every``-th view held out (indices 0, k, 2k, ..., the 3DGS
    convention), or the views named in ``test_views``; ``test_every=0`` holds out nothing.

    Views with the same pose (:func:`pose_groups`) stay on one side: a view whose pose equals that of a
    held-out view is held out too, so no test photo is seen from its own viewpoint in training.
    """
    n = len(dataset)
    if test_views is not None:
        names = dataset.names
        unknown = [v for v in test_views if v not in names]
        if unknown:
            raise ValueError(f"test views not in the dataset: {', '.join(unknown[:5])}")
        held = {names.index(v) for v in test_views}
    else:
        if test_every < 0:
            raise ValueError(f"test_every must be >= 0, got {test_every}")
        held = set(range(0, n, test_every)) if test_every > 0 else set()
    group = pose_groups(dataset.cameras)
    held_groups = {group[i] for i in held}
    test = [i for i in range(n) if group[i] in held_groups]
    train = [i for i in range(n) if group[i] not in held_groups]
    if not train:
        raise ValueError(f"every one of the {n} views is held out: nothing is left to train on")
    if len(test) > len(held):
        warnings.warn(f"{len(test) - len(held)} view(s) share a pose with a held-out view and are held out too",
                      stacklevel=2)
    return train, test
