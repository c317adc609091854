"""Tests of splatfield.geometry: each statement of its ``Convention:`` block, pinned with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from splatfield.geometry import (
    canonical_rotation,
    from_smallest_three,
    orthogonal_polar_factor,
    quat_to_rotmat,
    quat_to_rotmat_into,
    rotmat_to_quat,
    slerp,
    smallest_three,
)


def _about(axis, angle: float) -> torch.Tensor:
    """The quaternion (w, x, y, z) of a right-handed turn by ``angle`` radians about ``axis``."""
    n = torch.tensor(axis, dtype=torch.float64)
    n = n / n.norm()
    return torch.cat([torch.tensor([math.cos(angle / 2)], dtype=torch.float64), math.sin(angle / 2) * n])


def _random_quats(n: int, seed: int = 0) -> torch.Tensor:
    return torch.randn(n, 4, generator=torch.Generator().manual_seed(seed), dtype=torch.float64)


def test_scalar_first_right_handed_active_rotation_of_column_vectors():
    rot = quat_to_rotmat(_about([0, 0, 1], math.pi / 2))
    x, y, z = torch.eye(3, dtype=torch.float64)
    torch.testing.assert_close(rot @ x, y, atol=1e-15, rtol=0)   # x -> y: right-handed about +z
    torch.testing.assert_close(rot @ y, -x, atol=1e-15, rtol=0)
    torch.testing.assert_close(quat_to_rotmat(_about([1, 0, 0], math.pi / 2)) @ y, z, atol=1e-15, rtol=0)
    # scalar first: (0, 0, 0, 1) is a half turn about z, not the identity
    torch.testing.assert_close(quat_to_rotmat(torch.tensor([0.0, 0, 0, 1], dtype=torch.float64)),
                               torch.diag(torch.tensor([-1.0, -1, 1], dtype=torch.float64)))


def test_quaternions_need_not_be_unit_and_q_equals_minus_q():
    q = _random_quats(16)
    rot = quat_to_rotmat(q)
    torch.testing.assert_close(quat_to_rotmat(3.7 * q), rot)
    torch.testing.assert_close(quat_to_rotmat(-q), rot)
    torch.testing.assert_close(rot @ rot.transpose(-1, -2), torch.eye(3, dtype=torch.float64).expand(16, 3, 3))
    assert torch.allclose(torch.linalg.det(rot), torch.ones(16, dtype=torch.float64))


def test_columns_are_local_axes_so_the_covariance_is_r_s2_rt():
    q = _about([1, 2, 3], 0.9)
    rot = quat_to_rotmat(q)
    s = torch.tensor([0.5, 2.0, 0.1], dtype=torch.float64)
    cov = rot @ torch.diag(s**2) @ rot.T
    for j in range(3):  # the variance along world direction R[:, j] is s_j^2
        axis = rot[:, j]
        assert float(axis @ cov @ axis) == pytest.approx(float(s[j] ** 2), rel=1e-12)


def test_rotmat_to_quat_inverts_with_w_non_negative_everywhere():
    q = torch.nn.functional.normalize(_random_quats(200, 1), dim=-1)
    back = rotmat_to_quat(quat_to_rotmat(q))
    assert (back[:, 0] >= 0).all()
    torch.testing.assert_close(back, torch.where(q[:, :1] < 0, -q, q), atol=1e-12, rtol=0)
    # rotations by pi (w = 0), where the naive trace formula divides by zero
    for axis in ([1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 2, 3]):
        r = quat_to_rotmat(_about(axis, math.pi))
        torch.testing.assert_close(quat_to_rotmat(rotmat_to_quat(r)), r, atol=1e-12, rtol=0)


def test_numba_twin_writes_the_same_matrix_and_returns_the_norm():
    q = _random_quats(8, 2).numpy()
    out = np.empty((3, 3))
    for row in q:
        norm = quat_to_rotmat_into(*row, out)
        assert norm == pytest.approx(np.linalg.norm(row))
        np.testing.assert_allclose(out, quat_to_rotmat(torch.from_numpy(row)).numpy(), atol=1e-15)


def test_slerp_has_constant_angular_velocity_along_the_shorter_arc():
    q0 = _about([0, 0, 1], 0.0)[None]
    q1 = _about([0, 0, 1], math.pi / 2)[None]
    for t in (0.0, 0.25, 0.5, 1.0):  # angle grows linearly in t
        torch.testing.assert_close(slerp(q0, q1, t), _about([0, 0, 1], t * math.pi / 2)[None], atol=1e-12, rtol=0)
    # -q1 is the same rotation: the shorter arc is taken, not the 270-degree one
    torch.testing.assert_close(slerp(q0, -q1, 0.5), _about([0, 0, 1], math.pi / 4)[None], atol=1e-12, rtol=0)
    # equal inputs (sin(angle) = 0) stay finite and exact
    torch.testing.assert_close(slerp(q1, 2 * q1, 0.3), q1, atol=1e-12, rtol=0)


def test_polar_factor_is_the_rotation_part_with_its_signed_permutation():
    rot = quat_to_rotmat(torch.nn.functional.normalize(torch.randn(5, 4, generator=torch.Generator().manual_seed(3)),
                                                       dim=-1))
    scales = torch.rand(5, 3, generator=torch.Generator().manual_seed(4)) + 0.01
    perm = torch.tensor([[0.0, -1, 0], [0, 0, 1], [1, 0, 0]])  # a signed permutation of the template axes
    a = rot * scales[:, None, :] @ perm
    torch.testing.assert_close(orthogonal_polar_factor(a), rot @ perm, atol=1e-5, rtol=0)


def test_canonical_rotation_same_ellipsoid_and_unique():
    from splatfield.splats import Splats
    from splatfield.vae.data import random_training_splats

    s = random_training_splats(200, 0, torch.Generator().manual_seed(0))
    q, ls = canonical_rotation(s.quats, s.log_scales)
    canon = Splats(means=s.means, quats=q, log_scales=ls, opacity_logits=s.opacity_logits, sh=s.sh)
    assert torch.allclose(canon.covariances, s.covariances, atol=1e-5, rtol=1e-4)
    assert torch.all(ls[:, :-1] >= ls[:, 1:])
    # an equivalent parameterisation: permute axes and turn 180 degrees about a local axis
    perm = torch.tensor([2, 0, 1])
    rot = s.rotations[:, :, perm]
    rot[:, :, 0] *= -1
    rot[:, :, 1] *= -1
    q2, ls2 = canonical_rotation(-rotmat_to_quat(rot), s.log_scales[:, perm])
    assert torch.allclose(ls2, ls) and torch.allclose(q2, q, atol=1e-5)


def test_smallest_three_drops_the_largest_made_positive_and_inverts():
    q = np.array([[0.1, -0.9, 0.3, 0.2], [-0.8, 0.1, 0.1, 0.5], [0.0, 0.0, 0.0, 0.0], [2.0, 0.0, 0.0, 0.0]])
    largest, rest = smallest_three(q)
    assert largest.tolist() == [1, 0, 0, 0]  # a zero quaternion is the identity
    unit = q[0] / np.linalg.norm(q[0])
    np.testing.assert_allclose(rest[0], -unit[[0, 2, 3]])  # flipped so that the dropped -0.9 becomes positive
    np.testing.assert_allclose(rest[2], [0.0, 0.0, 0.0])
    qs = np.random.default_rng(0).normal(size=(500, 4))
    largest, rest = smallest_three(qs)
    assert np.abs(rest).max() <= 1 / np.sqrt(2) + 1e-12
    back = from_smallest_three(largest, rest)
    unit = qs / np.linalg.norm(qs, axis=-1, keepdims=True)
    np.testing.assert_allclose(np.abs((back * unit).sum(-1)), 1.0, atol=1e-12)  # the same rotation (+-q)

