"""Middlebury ``*_par.txt`` cameras: the shared templeSparseRing ring, and malformed files."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from splatfield.errors import CameraFormatError
from splatfield.io.middlebury import read_middlebury_par

# the tight bounding box of the temple model, from the data set's README
BOX = np.array([[-0.073568, 0.021728, -0.012445], [0.028855, 0.181892, 0.062736]])


@pytest.fixture(scope="module")
def temple_cameras(temple_dir):
    return read_middlebury_par(temple_dir / "templeSR_par.txt")


def test_temple_ring_loads(temple_cameras):
    assert len(temple_cameras) == 16
    assert [c.name for c in temple_cameras] == [f"templeSR{i:04d}.png" for i in range(1, 17)]
    for c in temple_cameras:
        assert (c.width, c.height) == (640, 480)
        assert (c.fx, c.fy) == (1520.4, 1525.9)
        assert (c.cx, c.cy) == pytest.approx((302.82, 247.37))  # file values + 0.5 (pixel-corner origin)
        np.testing.assert_allclose(c.rotation @ c.rotation.T, np.eye(3), atol=1e-6)


def test_temple_cameras_look_at_the_temple(temple_cameras):
    # least-squares point closest to every optical axis (centre + s * third row of R)
    normal, rhs = np.zeros((3, 3)), np.zeros(3)
    for c in temple_cameras:
        proj = np.eye(3) - np.outer(c.rotation[2], c.rotation[2])
        normal += proj
        rhs += proj @ c.center
    point = np.linalg.solve(normal, rhs)
    distances = [np.linalg.norm((np.eye(3) - np.outer(c.rotation[2], c.rotation[2])) @ (point - c.center))
                 for c in temple_cameras]
    ranges = [np.linalg.norm(point - c.center) for c in temple_cameras]
    # every axis passes within ~1 cm of the point, seen from ~0.56 m (about 1 degree)
    assert max(distances) < 0.015 and min(ranges) > 0.3
    assert np.all(point > BOX[0]) and np.all(point < BOX[1])
    # the whole temple box is in front of every camera and projects inside its image
    corners = np.array([[BOX[i, 0], BOX[j, 1], BOX[k, 2]] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    for c in temple_cameras:
        x = corners @ c.rotation.T + c.translation
        assert (x[:, 2] > 0).all()
        u, v = c.fx * x[:, 0] / x[:, 2] + c.cx, c.fy * x[:, 1] / x[:, 2] + c.cy
        assert (u > 0).all() and (u < c.width).all() and (v > 0).all() and (v < c.height).all()


LINE = "a.png 100 0 32 0 100 24 0 0 1 1 0 0 0 1 0 0 0 1 0 0 1\n"


@pytest.mark.parametrize(
    "text, match",
    [
        ("", "empty"),
        ("two\n" + LINE, "number of images"),
        ("2\n" + LINE, "says 2 images"),
        ("1\na.png 1 2 3\n", "21 numbers"),
        ("1\n" + LINE.replace(" 32 ", " x "), "bad number"),
        ("1\n" + LINE.replace("100 0 32", "100 3 32"), "no skew"),
        ("1\n" + LINE.replace("1 0 0 0 1 0 0 0 1", "2 0 0 0 1 0 0 0 1"), "not a rotation"),
        ("1\n" + LINE.replace("a.png", "missing.png"), "cannot read the size"),
    ],
)
def test_errors(tmp_path, text, match):
    Image.new("RGB", (64, 48)).save(tmp_path / "a.png")
    (tmp_path / "cams_par.txt").write_text(text)
    with pytest.raises(CameraFormatError, match=match):
        read_middlebury_par(tmp_path / "cams_par.txt")


def test_small_file(tmp_path):
    Image.new("RGB", (64, 48)).save(tmp_path / "a.png")
    (tmp_path / "cams_par.txt").write_text("1\n" + LINE)
    (cam,) = read_middlebury_par(tmp_path / "cams_par.txt")
    assert (cam.width, cam.height, cam.cx, cam.cy) == (64, 48, 32.5, 24.5)
    np.testing.assert_allclose(cam.center, [0, 0, -1])
