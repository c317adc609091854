"""COLMAP model reading (binary written here independently with struct, text) and text round trips."""

from __future__ import annotations

import struct
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

from splatfield.camera import Camera
from splatfield.errors import CameraFormatError
from splatfield.geometry import quat_to_rotmat
from splatfield.io.cameras import load_cameras
from splatfield.io.colmap import read_colmap_cameras, write_colmap_cameras


def _rotation(qvec: np.ndarray) -> np.ndarray:
    return quat_to_rotmat(torch.from_numpy(np.asarray(qvec, dtype=np.float64))).numpy()


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def _cameras(n: int = 4, seed: int = 0) -> list[Camera]:
    rng = np.random.default_rng(seed)
    cams = []
    for i in range(n):
        w2c = np.eye(4)
        w2c[:3, :3] = _random_rotation(rng)
        w2c[:3, 3] = rng.normal(size=3)
        cams.append(Camera(500 + 10 * i, 510 + 10 * i, 320.5, 240.25, 640, 480, w2c, f"img_{n - i:03d}.jpg"))
    return cams


def _write_bin(folder: Path, cameras: list[tuple], images: list[tuple], points: int = 2) -> None:
    """cameras: (id, model_id, w, h, params); images: (id, qvec, tvec, cam_id, name). Layout per COLMAP."""
    out = struct.pack("<Q", len(cameras))
    for cam_id, model_id, w, h, params in cameras:
        out += struct.pack("<iiQQ", cam_id, model_id, w, h) + struct.pack(f"<{len(params)}d", *params)
    (folder / "cameras.bin").write_bytes(out)
    out = struct.pack("<Q", len(images))
    for img_id, q, t, cam_id, name in images:
        out += struct.pack("<i4d3di", img_id, *q, *t, cam_id) + name.encode() + b"\x00"
        out += struct.pack("<Q", points) + b"".join(struct.pack("<ddq", 1.5 * k, 2.5, k) for k in range(points))
    (folder / "images.bin").write_bytes(out)


def _qvec_of(theta: float, axis) -> np.ndarray:
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    return np.array([np.cos(theta / 2), *(np.sin(theta / 2) * axis)])


def test_binary_model(tmp_path):
    q1, q2 = _qvec_of(0.3, [0, 1, 0]), _qvec_of(-1.1, [1, 1, 0])
    _write_bin(
        tmp_path,
        [(1, 1, 640, 480, (500.0, 510.0, 320.0, 240.0)), (7, 0, 800, 600, (700.0, 400.0, 300.0))],
        # registered out of name order, with a name containing a folder and a space
        [(2, q2, (0.1, 0.2, 3.0), 7, "b dir/z.png"), (1, 2 * q1, (1.0, -2.0, 0.5), 1, "a.png")],
    )
    for p in (tmp_path, tmp_path / "cameras.bin", tmp_path / "images.bin"):
        cams = read_colmap_cameras(p)
        assert [c.name for c in cams] == ["a.png", "b dir/z.png"]
    a, b = cams
    assert (a.fx, a.fy, a.cx, a.cy, a.width, a.height) == (500.0, 510.0, 320.0, 240.0, 640, 480)
    assert (b.fx, b.fy, b.cx, b.cy, b.width, b.height) == (700.0, 700.0, 400.0, 300.0, 800, 600)
    # the stored quaternion need not be unit length
    np.testing.assert_allclose(a.rotation, _rotation(q1), atol=1e-12)
    np.testing.assert_allclose(a.translation, [1.0, -2.0, 0.5])
    # qvec/tvec are world-to-camera: the camera centre maps to the origin
    np.testing.assert_allclose(b.rotation @ b.center + b.translation, 0, atol=1e-12)
    assert [c.name for c in load_cameras(tmp_path)] == ["a.png", "b dir/z.png"]


def test_dataset_root_with_sparse_0(tmp_path):
    folder = tmp_path / "sparse" / "0"
    folder.mkdir(parents=True)
    write_colmap_cameras(_cameras(2), folder)
    assert len(read_colmap_cameras(tmp_path)) == 2


def test_distortion_is_ignored_with_a_warning(tmp_path):
    _write_bin(
        tmp_path,
        [(1, 4, 640, 480, (500.0, 501.0, 320.0, 240.0, 0.1, -0.02, 0.0, 0.0)),
         (2, 2, 640, 480, (450.0, 320.0, 240.0, 0.0))],
        [(1, (1, 0, 0, 0), (0, 0, 0), 1, "a.png"), (2, (1, 0, 0, 0), (0, 0, 0), 2, "b.png")],
        points=0,
    )
    with pytest.warns(UserWarning, match="OPENCV"):
        a, b = read_colmap_cameras(tmp_path)
    assert (a.fx, a.fy, a.cx, a.cy) == (500.0, 501.0, 320.0, 240.0)
    assert (b.fx, b.fy) == (450.0, 450.0)
    # SIMPLE_RADIAL with k = 0 is a pinhole: no warning
    _write_bin(tmp_path, [(2, 2, 640, 480, (450.0, 320.0, 240.0, 0.0))],
               [(2, (1, 0, 0, 0), (0, 0, 0), 2, "b.png")])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        read_colmap_cameras(tmp_path)


def test_text_round_trip(tmp_path):
    cams = _cameras(5)
    write_colmap_cameras(cams, tmp_path)
    back = read_colmap_cameras(tmp_path / "images.txt")
    by_name = {c.name: c for c in cams}
    assert [c.name for c in back] == sorted(by_name)
    for c in back:
        ref = by_name[c.name]
        assert (c.fx, c.fy, c.cx, c.cy, c.width, c.height) == (ref.fx, ref.fy, ref.cx, ref.cy, 640, 480)
        np.testing.assert_allclose(c.world_to_camera, ref.world_to_camera, atol=1e-12)
    assert not list(tmp_path.glob(".*.tmp"))


def test_text_format_details(tmp_path):
    (tmp_path / "cameras.txt").write_text(
        "# comment\n\n3 SIMPLE_PINHOLE 100 80 90 50 40\n1 PINHOLE 640 480 500 510 320 240\n"
    )
    # the keypoint line after each image line may be empty or hold points
    (tmp_path / "images.txt").write_text(
        "# IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
        "5 1 0 0 0 0 0 1 3 name with spaces.png\n"
        "10.0 20.0 -1 11.5 3.25 4\n"
        "6 0 1 0 0 1 2 3 1 b.png\n"
        "\n"
    )
    a, b = read_colmap_cameras(tmp_path)
    assert a.name == "b.png" and b.name == "name with spaces.png"
    assert (b.fx, b.fy, b.cx, b.cy, b.width, b.height) == (90.0, 90.0, 50.0, 40.0, 100, 80)
    np.testing.assert_allclose(a.rotation, np.diag([1.0, -1.0, -1.0]), atol=1e-12)


@pytest.mark.parametrize(
    "cameras_txt, images_txt, match",
    [
        ("1 PINHOLE 640 480 500 510 320\n", "1 1 0 0 0 0 0 0 1 a.png\n\n", "takes 4 parameters"),
        ("1 WEIRD 640 480 500\n", "1 1 0 0 0 0 0 0 1 a.png\n\n", "unknown camera model"),
        ("1 PINHOLE 640 480 500 510 320 abc\n", "1 1 0 0 0 0 0 0 1 a.png\n\n", "bad number"),
        ("1 PINHOLE 640 480 500 510 320 240\n", "1 1 0 0 0 0 0 0 2 a.png\n\n", "unknown camera 2"),
        ("1 PINHOLE 640 480 500 510 320 240\n", "1 1 0 0 0 0 0 1 a.png\n\n", "IMAGE_ID"),
        ("1 PINHOLE 640 480 500 510 320 240\n", "1 0 0 0 0 0 0 0 1 a.png\n\n", "invalid pose"),
        ("1 PINHOLE 640 480 500 510 320 240\n", "# nothing\n", "no registered images"),
        ("1 PINHOLE 640 0 500 510 320 240\n", "1 1 0 0 0 0 0 0 1 a.png\n\n", "image size"),
        ("1 PINHOLE 640 480 -5 510 320 240\n", "1 1 0 0 0 0 0 0 1 a.png\n\n", "focal"),
        ("1 PINHOLE 640 480 500 510 320 240\n1 PINHOLE 640 480 500 510 320 240\n",
         "1 1 0 0 0 0 0 0 1 a.png\n\n", "appears twice"),
    ],
)
def test_text_errors(tmp_path, cameras_txt, images_txt, match):
    (tmp_path / "cameras.txt").write_text(cameras_txt)
    (tmp_path / "images.txt").write_text(images_txt)
    with pytest.raises(CameraFormatError, match=match):
        read_colmap_cameras(tmp_path)


def test_binary_truncation_and_corruption(tmp_path):
    _write_bin(tmp_path, [(1, 1, 640, 480, (500.0, 510.0, 320.0, 240.0))],
               [(1, (1, 0, 0, 0), (0, 0, 0), 1, "a.png")], points=3)
    cams_bytes, imgs_bytes = (tmp_path / "cameras.bin").read_bytes(), (tmp_path / "images.bin").read_bytes()
    for cut in (0, 5, len(imgs_bytes) - 30, len(imgs_bytes) - 1):
        (tmp_path / "images.bin").write_bytes(imgs_bytes[:cut])
        with pytest.raises(CameraFormatError, match="truncated"):
            read_colmap_cameras(tmp_path)
    (tmp_path / "images.bin").write_bytes(imgs_bytes + b"\x00")
    with pytest.raises(CameraFormatError, match="unexpected bytes"):
        read_colmap_cameras(tmp_path)
    (tmp_path / "images.bin").write_bytes(imgs_bytes)
    (tmp_path / "cameras.bin").write_bytes(struct.pack("<Q", 10**12) + cams_bytes[8:])
    with pytest.raises(CameraFormatError, match="cannot fit"):
        read_colmap_cameras(tmp_path)
    (tmp_path / "cameras.bin").write_bytes(cams_bytes[:8] + struct.pack("<i", 1) + struct.pack("<i", 99)
                                           + cams_bytes[16:])
    with pytest.raises(CameraFormatError, match="unknown model id 99"):
        read_colmap_cameras(tmp_path)
    (tmp_path / "cameras.bin").write_bytes(cams_bytes[:-4])
    with pytest.raises(CameraFormatError, match="truncated"):
        read_colmap_cameras(tmp_path)


def test_path_errors(tmp_path):
    with pytest.raises(CameraFormatError, match="no COLMAP model"):
        read_colmap_cameras(tmp_path)
    (tmp_path / "templeSR_par.txt").write_text("16\n")
    with pytest.raises(CameraFormatError, match="not a COLMAP model file"):
        read_colmap_cameras(tmp_path / "templeSR_par.txt")
    (tmp_path / "cameras.txt").write_text("1 PINHOLE 640 480 500 510 320 240\n")
    with pytest.raises(CameraFormatError, match="images.txt is missing"):
        read_colmap_cameras(tmp_path / "cameras.txt")
    with pytest.raises(FileNotFoundError):
        read_colmap_cameras(tmp_path / "images.bin")


def test_write_rejects_unrepresentable_names(tmp_path):
    cams = _cameras(2)
    cams[1].name = cams[0].name
    with pytest.raises(ValueError, match="unique"):
        write_colmap_cameras(cams, tmp_path)
    cams[1].name = " padded.png"
    with pytest.raises(ValueError, match="cannot be a COLMAP image name"):
        write_colmap_cameras(cams, tmp_path)
    with pytest.raises(ValueError, match="no cameras"):
        write_colmap_cameras([], tmp_path)
