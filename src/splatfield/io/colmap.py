"""COLMAP sparse models: read the cameras of ``cameras.{bin,txt}`` + ``images.{bin,txt}`` and the sparse
points of ``points3D.{bin,txt}``; write all three (text or binary).

Only the pinhole part of each COLMAP camera model is used (fx, fy, cx, cy). Models with lens
distortion (SIMPLE_RADIAL, RADIAL, OPENCV, FULL_OPENCV, FOV, ...) are read with the distortion ignored,
and a :class:`UserWarning` names them when a distortion parameter is non-zero; fisheye models always warn,
since their projection is not a pinhole one even with zero parameters. Undistort the images first
(``colmap image_undistorter``) for exact results, as 3DGS training does; ``distortion="error"`` refuses
such models instead (fitting needs exact pinhole cameras).

COLMAP's conventions match :class:`~splatfield.camera.Camera`'s: OpenCV axes, the image quaternion
qvec = (w, x, y, z) and tvec map world to camera, and the principal point is measured from the
top-left corner of the image (the centre of the first pixel is (0.5, 0.5)).
"""

from __future__ import annotations

import contextlib
import mmap
import os
import struct
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from .._atomic import atomic_write
from ..camera import Camera
from ..errors import CameraFormatError
from ..geometry import quat_to_rotmat, rotmat_to_quat


@dataclass(frozen=True)
class _Model:
    name: str
    num_params: int
    fisheye: bool = False


# COLMAP's model ids (src/colmap/sensor/models.h); the first 3 or 4 parameters are f, cx, cy or fx, fy, cx, cy
CAMERA_MODELS: dict[int, _Model] = {
    0: _Model("SIMPLE_PINHOLE", 3),
    1: _Model("PINHOLE", 4),
    2: _Model("SIMPLE_RADIAL", 4),
    3: _Model("RADIAL", 5),
    4: _Model("OPENCV", 8),
    5: _Model("OPENCV_FISHEYE", 8, fisheye=True),
    6: _Model("FULL_OPENCV", 12),
    7: _Model("FOV", 5),
    8: _Model("SIMPLE_RADIAL_FISHEYE", 4, fisheye=True),
    9: _Model("RADIAL_FISHEYE", 5, fisheye=True),
    10: _Model("THIN_PRISM_FISHEYE", 12, fisheye=True),
    11: _Model("RAD_TAN_THIN_PRISM_FISHEYE", 16, fisheye=True),
}
_MODEL_IDS = {m.name: i for i, m in CAMERA_MODELS.items()}
# models whose parameters start with a single focal length f (then cx, cy)
_SINGLE_FOCAL = {"SIMPLE_PINHOLE", "SIMPLE_RADIAL", "RADIAL", "SIMPLE_RADIAL_FISHEYE", "RADIAL_FISHEYE"}


@dataclass(frozen=True)
class _Intrinsics:
    model: _Model
    width: int
    height: int
    params: np.ndarray  # (num_params,) float64

    def pinhole(self) -> tuple[float, float, float, float]:
        """(fx, fy, cx, cy)."""
        p = self.params
        if self.model.name in _SINGLE_FOCAL:
            return float(p[0]), float(p[0]), float(p[1]), float(p[2])
        return float(p[0]), float(p[1]), float(p[2]), float(p[3])

    def ignored_distortion(self) -> bool:
        first_extra = 3 if self.model.name in _SINGLE_FOCAL else 4
        return self.model.fisheye or bool(np.any(self.params[first_extra:] != 0))


@dataclass(frozen=True)
class _Image:
    name: str
    camera_id: int
    qvec: np.ndarray  # (4,) w, x, y, z
    tvec: np.ndarray  # (3,)


# ---------------------------------------------------------------------- locating the files
def _model_files(path: str | os.PathLike) -> tuple[Path, Path]:
    """(cameras file, images file) of one format for a model folder or either of its files."""
    path = Path(path)
    if path.is_dir():
        # a dataset root as laid out for 3DGS training keeps the model in sparse/0
        for folder in (path, path / "sparse" / "0", path / "sparse"):
            for ext in (".bin", ".txt"):
                cams, imgs = folder / f"cameras{ext}", folder / f"images{ext}"
                if cams.is_file() and imgs.is_file():
                    return cams, imgs
        raise CameraFormatError(
            f"{path}: no COLMAP model here (expected cameras.bin + images.bin or cameras.txt + images.txt, "
            f"possibly in sparse/0)"
        )
    stem, ext = path.stem, path.suffix
    if stem not in ("cameras", "images") or ext not in (".bin", ".txt"):
        raise CameraFormatError(
            f"{path}: not a COLMAP model file (expected cameras.bin/.txt or images.bin/.txt, or their folder)"
        )
    if not path.exists():
        raise FileNotFoundError(f"no such file: {path}")
    cams, imgs = path.with_name(f"cameras{ext}"), path.with_name(f"images{ext}")
    for p in (cams, imgs):
        if not p.is_file():
            raise CameraFormatError(f"{path}: the COLMAP model is incomplete, {p.name} is missing beside it")
    return cams, imgs


# ---------------------------------------------------------------------- binary format
class _BinaryReader:
    """Sequential little-endian reads from a memory-mapped file, raising on truncation."""

    def __init__(self, path: Path, buf: mmap.mmap | bytes) -> None:
        self.path, self.buf, self.pos = path, buf, 0

    def unpack(self, fmt: str) -> tuple:
        size = struct.calcsize(fmt)
        if self.pos + size > len(self.buf):
            raise CameraFormatError(f"{self.path}: truncated (needed {size} bytes at offset {self.pos})")
        out = struct.unpack_from(fmt, self.buf, self.pos)
        self.pos += size
        return out

    def cstring(self) -> str:
        end = self.buf.find(b"\x00", self.pos)
        if end < 0:
            raise CameraFormatError(f"{self.path}: truncated (unterminated image name at offset {self.pos})")
        raw = bytes(self.buf[self.pos : end])
        self.pos = end + 1
        try:
            return raw.decode("utf-8")
        except UnicodeDecodeError:
            raise CameraFormatError(f"{self.path}: image name at offset {self.pos} is not UTF-8") from None

    def skip(self, n: int) -> None:
        if self.pos + n > len(self.buf):
            raise CameraFormatError(f"{self.path}: truncated (needed {n} bytes at offset {self.pos})")
        self.pos += n

    def count(self, min_record: int, what: str) -> int:
        """A uint64 record count, checked against the bytes left so a corrupt count fails early."""
        (n,) = self.unpack("<Q")
        if n * min_record > len(self.buf) - self.pos:
            raise CameraFormatError(f"{self.path}: truncated or corrupt ({n} {what} cannot fit in the file)")
        return n


@contextlib.contextmanager
def _mapped(path: Path) -> Iterator[_BinaryReader]:
    """A reader over the file, memory-mapped: images.bin also holds every 2-D keypoint and can be huge."""
    with open(path, "rb") as f:
        if os.fstat(f.fileno()).st_size == 0:
            yield _BinaryReader(path, b"")
            return
        with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as buf:
            yield _BinaryReader(path, buf)


def _read_cameras_bin(path: Path) -> dict[int, _Intrinsics]:
    cams: dict[int, _Intrinsics] = {}
    with _mapped(path) as r:
        # smallest record: ids, size and the 3 parameters of SIMPLE_PINHOLE
        for _ in range(r.count(24 + 3 * 8, "cameras")):
            cam_id, model_id, width, height = r.unpack("<iiQQ")
            model = CAMERA_MODELS.get(model_id)
            if model is None:
                raise CameraFormatError(f"{path}: camera {cam_id} has unknown model id {model_id}")
            params = np.array(r.unpack(f"<{model.num_params}d"), dtype=np.float64)
            _add_camera(cams, path, cam_id, model, width, height, params)
        _check_end(r)
    return cams


def _read_images_bin(path: Path) -> list[_Image]:
    images = []
    with _mapped(path) as r:
        # fixed part of a record: id, qvec, tvec, camera id, an empty name's NUL, point count
        for _ in range(r.count(4 + 56 + 4 + 1 + 8, "images")):
            (_image_id, qw, qx, qy, qz, tx, ty, tz, cam_id) = r.unpack("<i7di")
            name = r.cstring()
            (n_points,) = r.unpack("<Q")
            r.skip(24 * n_points)  # (x, y) float64 + point3D id int64 per keypoint, not needed here
            images.append(_Image(name, cam_id, np.array([qw, qx, qy, qz]), np.array([tx, ty, tz])))
        _check_end(r)
    return images


def _check_end(r: _BinaryReader) -> None:
    if r.pos != len(r.buf):
        raise CameraFormatError(f"{r.path}: {len(r.buf) - r.pos} unexpected bytes after the last record")


# ---------------------------------------------------------------------- text format
def _data_lines(path: Path) -> list[tuple[int, str]]:
    """(line number, text) of every line, comments blanked, so that callers can still see empty lines."""
    try:
        with open(path, encoding="utf-8") as f:
            lines = f.read().splitlines()
    except UnicodeDecodeError:
        raise CameraFormatError(f"{path}: not a COLMAP text file (not UTF-8)") from None
    return [(i + 1, "" if line.lstrip().startswith("#") else line.strip()) for i, line in enumerate(lines)]


def _read_cameras_txt(path: Path) -> dict[int, _Intrinsics]:
    cams: dict[int, _Intrinsics] = {}
    for lineno, line in _data_lines(path):
        if not line:
            continue
        fields = line.split()
        where = f"{path}:{lineno}"
        if len(fields) < 4:
            raise CameraFormatError(f"{where}: expected 'CAMERA_ID MODEL WIDTH HEIGHT PARAMS...'")
        model_id = _MODEL_IDS.get(fields[1])
        if model_id is None:
            raise CameraFormatError(f"{where}: unknown camera model {fields[1]!r}")
        model = CAMERA_MODELS[model_id]
        if len(fields) != 4 + model.num_params:
            raise CameraFormatError(
                f"{where}: {model.name} takes {model.num_params} parameters, got {len(fields) - 4}"
            )
        try:
            cam_id, width, height = int(fields[0]), int(fields[2]), int(fields[3])
            params = np.array([float(v) for v in fields[4:]], dtype=np.float64)
        except ValueError:
            raise CameraFormatError(f"{where}: bad number in {line!r}") from None
        _add_camera(cams, path, cam_id, model, width, height, params)
    return cams


def _read_images_txt(path: Path) -> list[_Image]:
    lines = _data_lines(path)
    images = []
    i = 0
    while i < len(lines):
        lineno, line = lines[i]
        i += 1
        if not line:
            continue
        # the name is the rest of the line: it may contain spaces
        fields = line.split(maxsplit=9)
        where = f"{path}:{lineno}"
        if len(fields) != 10:
            raise CameraFormatError(f"{where}: expected 'IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME'")
        try:
            q = np.array([float(v) for v in fields[1:5]])
            t = np.array([float(v) for v in fields[5:8]])
            cam_id = int(fields[8])
        except ValueError:
            raise CameraFormatError(f"{where}: bad number in {line!r}") from None
        images.append(_Image(fields[9], cam_id, q, t))
        # every image line is followed by its keypoint line (possibly empty), which COLMAP always writes
        i += 1
    return images


def _add_camera(cams: dict[int, _Intrinsics], path: Path, cam_id: int, model: _Model, width: int,
                height: int, params: np.ndarray) -> None:
    if cam_id in cams:
        raise CameraFormatError(f"{path}: camera id {cam_id} appears twice")
    if width <= 0 or height <= 0:
        raise CameraFormatError(f"{path}: camera {cam_id} has image size {width}x{height}")
    if not np.isfinite(params).all():
        raise CameraFormatError(f"{path}: camera {cam_id} has non-finite parameters")
    cams[cam_id] = _Intrinsics(model, width, height, params)


# ---------------------------------------------------------------------- public API
def read_colmap_cameras(path: str | os.PathLike, distortion: str = "warn") -> list[Camera]:
    """The registered images of a COLMAP sparse model as cameras, sorted by image name.

    Args:
        path: the model folder (with cameras.bin + images.bin or cameras.txt + images.txt; a dataset root
            with the model in ``sparse/0`` also works) or the path of either file.
        distortion: what to do with a camera whose model has non-zero distortion (or is a fisheye):
            "warn" (use its pinhole part, with one warning) or "error" (raise CameraFormatError naming
            the model).

    Returns:
        One :class:`Camera` per image, ``name`` = the image name (its path relative to the image folder).

    Raises:
        CameraFormatError: missing, truncated or malformed files, unknown camera ids or models, or a
            distorted model with ``distortion="error"``.
    """
    if distortion not in ("warn", "error"):
        raise ValueError(f"distortion must be 'warn' or 'error', got {distortion!r}")
    cams_path, imgs_path = _model_files(path)
    binary = cams_path.suffix == ".bin"
    intrinsics = (_read_cameras_bin if binary else _read_cameras_txt)(cams_path)
    if distortion == "error":
        for cam_id, cam in sorted(intrinsics.items()):
            if cam.ignored_distortion():
                raise CameraFormatError(
                    f"{cams_path}: camera {cam_id} uses the distorted {cam.model.name} model; undistort the "
                    f"images first (colmap image_undistorter) to get PINHOLE / SIMPLE_PINHOLE cameras"
                )
    images = (_read_images_bin if binary else _read_images_txt)(imgs_path)
    if not images:
        raise CameraFormatError(f"{imgs_path}: the model has no registered images")

    out, distorted = [], set()
    for im in sorted(images, key=lambda im: im.name):
        cam = intrinsics.get(im.camera_id)
        if cam is None:
            raise CameraFormatError(f"{imgs_path}: image {im.name!r} refers to unknown camera {im.camera_id}")
        norm = np.linalg.norm(im.qvec)
        if not (np.isfinite(norm) and norm > 0) or not np.isfinite(im.tvec).all():
            raise CameraFormatError(f"{imgs_path}: image {im.name!r} has an invalid pose")
        if cam.ignored_distortion():
            distorted.add(cam.model.name)
        w2c = np.eye(4)
        w2c[:3, :3] = quat_to_rotmat(torch.from_numpy(np.asarray(im.qvec, dtype=np.float64))).numpy()
        w2c[:3, 3] = im.tvec
        fx, fy, cx, cy = cam.pinhole()
        try:
            out.append(Camera(fx, fy, cx, cy, cam.width, cam.height, w2c, im.name))
        except CameraFormatError as e:
            raise CameraFormatError(f"{cams_path}: camera {im.camera_id}: {e}") from None
    if distorted:
        warnings.warn(
            f"{cams_path}: lens distortion of {', '.join(sorted(distorted))} camera(s) ignored "
            f"(only the pinhole part is used; undistort the images for exact results)",
            stacklevel=2,
        )
    return out


def _points_file(path: str | os.PathLike) -> Path | None:
    """``points3D`` of the model at ``path`` (same folder and format as its cameras file), or None."""
    cams, _ = _model_files(path)
    points = cams.with_name(f"points3D{cams.suffix}")
    return points if points.is_file() else None


def read_colmap_points(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray] | None:
    """The sparse points of a COLMAP model: (P, 3) float64 positions and (P, 3) uint8 colours.

    Args:
        path: as for :func:`read_colmap_cameras`; ``points3D.bin`` / ``.txt`` is read from the folder
            (and in the format) of the model's cameras file.

    Returns:
        (xyz, rgb), or None when the model has no points3D file.

    Raises:
        CameraFormatError: a truncated or malformed points file.
    """
    points = _points_file(path)
    if points is None:
        return None
    xyz: list[tuple[float, float, float]] = []
    rgb: list[tuple[int, int, int]] = []
    if points.suffix == ".bin":
        with _mapped(points) as r:
            # fixed part of a record: id, xyz, rgb, error, track length
            for _ in range(r.count(8 + 24 + 3 + 8 + 8, "points")):
                (_pid, x, y, z, cr, cg, cb, _err, n_track) = r.unpack("<Q3d3BdQ")
                r.skip(8 * n_track)  # (image id, keypoint index) int32 pairs, not needed here
                xyz.append((x, y, z))
                rgb.append((cr, cg, cb))
            _check_end(r)
    else:
        for lineno, line in _data_lines(points):
            if not line:
                continue
            fields = line.split()
            if len(fields) < 8 or (len(fields) - 8) % 2:
                raise CameraFormatError(f"{points}:{lineno}: expected 'POINT3D_ID X Y Z R G B ERROR TRACK[]'")
            try:
                xyz.append((float(fields[1]), float(fields[2]), float(fields[3])))
                rgb.append((int(fields[4]), int(fields[5]), int(fields[6])))
            except ValueError:
                raise CameraFormatError(f"{points}:{lineno}: bad number in {line!r}") from None
    xyz_arr = np.array(xyz, dtype=np.float64).reshape(-1, 3)
    rgb_arr = np.array(rgb, dtype=np.int64).reshape(-1, 3)
    if not np.isfinite(xyz_arr).all():
        raise CameraFormatError(f"{points}: non-finite point positions")
    if ((rgb_arr < 0) | (rgb_arr > 255)).any():
        raise CameraFormatError(f"{points}: point colours outside 0..255")
    return xyz_arr, rgb_arr.astype(np.uint8)


def _check_names(cameras: Sequence[Camera]) -> None:
    names = [c.name for c in cameras]
    if not cameras:
        raise ValueError("no cameras to write")
    if len(set(names)) != len(names):
        raise ValueError("camera names must be unique (they are COLMAP image names)")
    for n in names:
        if not n or n != n.strip() or "\n" in n or "\r" in n or "\x00" in n:
            raise ValueError(f"camera name {n!r} cannot be a COLMAP image name")


def _pose(c: Camera) -> tuple[float, ...]:
    q = rotmat_to_quat(torch.from_numpy(np.asarray(c.rotation, dtype=np.float64))).numpy()
    return tuple(float(v) for v in (*q, *c.translation))


def write_colmap_cameras(cameras: Sequence[Camera], folder: str | os.PathLike, binary: bool = False) -> None:
    """Write ``cameras`` and ``images`` (``.txt``, or ``.bin`` when ``binary``) atomically: PINHOLE, one camera
    per image, no keypoints.

    Image ids and camera ids are 1..N in the given order; names must be unique, non-empty, single-line and
    without leading/trailing spaces (COLMAP's text format could not represent them otherwise).
    """
    _check_names(cameras)
    folder = Path(folder)
    if binary:
        out = [struct.pack("<Q", len(cameras))]
        for i, c in enumerate(cameras, start=1):
            out.append(struct.pack("<iiQQ4d", i, _MODEL_IDS["PINHOLE"], c.width, c.height, c.fx, c.fy, c.cx, c.cy))
        with atomic_write(folder / "cameras.bin") as f:
            f.write(b"".join(out))
        out = [struct.pack("<Q", len(cameras))]
        for i, c in enumerate(cameras, start=1):
            out.append(struct.pack("<i7di", i, *_pose(c), i) + c.name.encode("utf-8") + b"\x00"
                       + struct.pack("<Q", 0))
        with atomic_write(folder / "images.bin") as f:
            f.write(b"".join(out))
        return
    with atomic_write(folder / "cameras.txt", "w", encoding="utf-8") as f:
        f.write("# Camera list with one line of data per camera:\n")
        f.write("#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n")
        f.write(f"# Number of cameras: {len(cameras)}\n")
        for i, c in enumerate(cameras, start=1):
            f.write(f"{i} PINHOLE {c.width} {c.height} {c.fx!r} {c.fy!r} {c.cx!r} {c.cy!r}\n")
    with atomic_write(folder / "images.txt", "w", encoding="utf-8") as f:
        f.write("# Image list with two lines of data per image:\n")
        f.write("#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n")
        f.write("#   POINTS2D[] as (X, Y, POINT3D_ID)\n")
        f.write(f"# Number of images: {len(cameras)}, mean observations per image: 0\n")
        for i, c in enumerate(cameras, start=1):
            # repr() of a float round-trips exactly
            f.write(f"{i} {' '.join(repr(v) for v in _pose(c))} {i} {c.name}\n\n")


def write_colmap_points(xyz: np.ndarray, rgb: np.ndarray, folder: str | os.PathLike, binary: bool = False) -> None:
    """Write ``points3D.txt`` (or ``.bin``) atomically: ids 1..P, error 0, empty tracks.

    Args:
        xyz: (P, 3) positions; rgb: (P, 3) colours in 0..255.
    """
    xyz = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
    rgb = np.asarray(rgb)
    if rgb.shape != xyz.shape:
        raise ValueError(f"rgb has shape {rgb.shape}, expected {xyz.shape}")
    if not np.isfinite(xyz).all():
        raise ValueError("point positions must be finite")
    if ((rgb < 0) | (rgb > 255)).any():
        raise ValueError("point colours must be in 0..255")
    rgb = rgb.astype(np.uint8)
    folder = Path(folder)
    if binary:
        rows = np.zeros(len(xyz), dtype=np.dtype([("id", "<u8"), ("xyz", "<f8", 3), ("rgb", "u1", 3),
                                                  ("error", "<f8"), ("track", "<u8")]))
        rows["id"], rows["xyz"], rows["rgb"] = np.arange(1, len(xyz) + 1), xyz, rgb
        with atomic_write(folder / "points3D.bin") as f:
            f.write(struct.pack("<Q", len(xyz)) + rows.tobytes())
        return
    with atomic_write(folder / "points3D.txt", "w", encoding="utf-8") as f:
        f.write("# 3D point list with one line of data per point:\n")
        f.write("#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n")
        f.write(f"# Number of points: {len(xyz)}, mean track length: 0\n")
        for i, (p, c) in enumerate(zip(xyz, rgb, strict=True), start=1):
            f.write(f"{i} {float(p[0])!r} {float(p[1])!r} {float(p[2])!r} {c[0]} {c[1]} {c[2]} 0\n")
