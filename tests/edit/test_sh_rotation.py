"""Tests of splatfield.edit.sh_rotation: the Wigner-D matrices are exact, orthogonal, compose, and turn what
a scene shows together with the scene (renders from the turned camera agree at >= 60 dB)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from _edit_scenes import camera, moved_camera, small_scene
from scipy.spatial.transform import Rotation

import splatfield as sf
from splatfield.edit import rotate, rotate_sh, wigner_d_matrices
from splatfield.metrics import psnr
from splatfield.sh import eval_sh, sh_basis


def _random_rotation(seed: int) -> np.ndarray:
    return Rotation.random(random_state=seed).as_matrix()


def _directions(n: int, seed: int) -> np.ndarray:
    d = np.random.default_rng(seed).normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rotated_coefficients_show_along_turned_directions_what_the_original_showed(seed):
    r = _random_rotation(seed)
    sh = torch.from_numpy(np.random.default_rng(seed).normal(size=(5, 16, 3)))
    turned = rotate_sh(sh, r)
    d = torch.from_numpy(_directions(200, seed + 10))
    # f'(R d) = f(d) for every direction, to float64 rounding
    for i in range(5):
        np.testing.assert_allclose(eval_sh(turned[i], d @ torch.from_numpy(r).T).numpy(),
                                   eval_sh(sh[i], d).numpy(), atol=1e-12)
    assert torch.equal(turned[:, 0], sh[:, 0])  # the DC term never changes


def test_band_matrices_are_orthogonal_exact_and_compose():
    a, b = _random_rotation(3), _random_rotation(4)
    da, db, dab = wigner_d_matrices(a), wigner_d_matrices(b), wigner_d_matrices(a @ b)
    d = _directions(300, 5)
    for band, (ma, mb, mab) in enumerate(zip(da, db, dab, strict=True), start=1):
        assert ma.shape == (2 * band + 1, 2 * band + 1)
        np.testing.assert_allclose(ma @ ma.T, np.eye(2 * band + 1), atol=1e-13)
        np.testing.assert_allclose(mab, ma @ mb, atol=1e-13)
        # the defining identity on directions the fit never saw: Y_l(R^T d) = Y_l(d) D_l
        y = sh_basis(3, torch.from_numpy(d)).numpy()[:, band * band:(band + 1) ** 2]
        y_back = sh_basis(3, torch.from_numpy(d @ a)).numpy()[:, band * band:(band + 1) ** 2]
        np.testing.assert_allclose(y_back, y @ ma, atol=1e-13)


def test_identity_and_axis_flips_are_exact():
    for m in wigner_d_matrices(np.eye(3)):
        assert np.array_equal(m, np.eye(len(m)))
    # a half turn about z flips the sign of every basis function odd in (x, y): exactly -1 / +1
    flips = [np.diag(m) for m in wigner_d_matrices(np.diag([-1.0, -1.0, 1.0]))]
    assert all(np.array_equal(np.abs(f), np.ones(len(f))) for f in flips)
    assert flips[0].tolist() == [-1, 1, -1]  # band 1 is (-y, z, -x) up to constants


def test_a_reflection_or_a_non_rotation_is_refused():
    with pytest.raises(ValueError, match="reflection"):
        wigner_d_matrices(np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match="not a rotation"):
        wigner_d_matrices(np.eye(3) * 2)


@pytest.mark.parametrize("degree", [0, 1, 2, 3])
def test_rotated_scene_from_the_rotated_camera_renders_like_the_original(degree):
    s = small_scene(sh_degree=degree, seed=degree)
    cam = camera()
    r = _random_rotation(10 + degree)
    original = sf.render(s, cam).rgb
    turned = sf.render(rotate(s, r), moved_camera(cam, r)).rgb
    assert original.std() > 0.05  # something to compare
    assert float(psnr(turned, original)) >= 60.0
    if degree:  # and the SH rotation matters: without it the view-dependent colour is wrong
        unrotated_sh = rotate(s, r).replace(sh=s.sh)
        assert float(psnr(sf.render(unrotated_sh, moved_camera(cam, r)).rgb, original)) < 45.0
