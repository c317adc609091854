"""Rotation maths shared by the whole package: quaternions <-> matrices, slerp, the polar factor.

Convention:
    - Quaternions are (w, x, y, z), scalar first, and need not be unit length (every function normalises
      first); q and -q are the same rotation.
    - Rotations are active and act on column vectors: ``R @ v`` rotates ``v``; the quaternion
      (cos(a/2), sin(a/2) n) turns by angle ``a`` (radians) right-handedly about the unit axis ``n``, so
      (cos 45deg, 0, 0, sin 45deg) takes the x axis to the y axis.
    - For a Gaussian, column j of its rotation matrix is its local axis j in world coordinates (the frame
      the scene is stored in), so its covariance is R diag(s^2) R^T.
    - Angles are radians; the interpolation parameter t runs from 0 (first argument) to 1 (second).

``tests/test_geometry.py`` pins each of these statements.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from numba import njit
from torch import Tensor


def quat_to_rotmat(quats: Tensor) -> Tensor:
    """Rotation matrices of (not necessarily unit) quaternions.

    Args:
        quats: (..., 4) as (w, x, y, z).

    Returns:
        (..., 3, 3); column j is the world direction of the Gaussian's local axis j.
    """
    w, x, y, z = torch.nn.functional.normalize(quats, dim=-1).unbind(-1)
    return torch.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ],
        dim=-1,
    ).reshape(*quats.shape[:-1], 3, 3)


@njit(cache=True, inline="always")
def quat_to_rotmat_into(qw: float, qx: float, qy: float, qz: float, rot: np.ndarray) -> float:
    """Numba twin of :func:`quat_to_rotmat` for one quaternion: writes the (3, 3) matrix into ``rot``.

    Same expressions and normalisation (torch's eps, 1e-12); returns the quaternion's norm, which the
    renderer's backward pass needs. Inlined into the kernels of ``splatfield.field`` and
    ``splatfield.render``, whose numba caches do not notice edits here: clear them after one.
    """
    nrm = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    inv = 1.0 / max(nrm, 1e-12)
    w, x, y, z = qw * inv, qx * inv, qy * inv, qz * inv
    rot[0, 0] = 1.0 - 2.0 * (y * y + z * z)
    rot[0, 1] = 2.0 * (x * y - w * z)
    rot[0, 2] = 2.0 * (x * z + w * y)
    rot[1, 0] = 2.0 * (x * y + w * z)
    rot[1, 1] = 1.0 - 2.0 * (x * x + z * z)
    rot[1, 2] = 2.0 * (y * z - w * x)
    rot[2, 0] = 2.0 * (x * z - w * y)
    rot[2, 1] = 2.0 * (y * z + w * x)
    rot[2, 2] = 1.0 - 2.0 * (x * x + y * y)
    return nrm


def rotmat_to_quat(rotmats: Tensor) -> Tensor:
    """Unit quaternions (w, x, y, z) with w >= 0 of rotation matrices (..., 3, 3) -> (..., 4).

    Uses the numerically stable branch (largest of w, x, y, z) per matrix.
    """
    m = rotmats
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    trace = torch.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1)
    best = trace.argmax(-1)
    s = torch.sqrt(trace.gather(-1, best.unsqueeze(-1)).squeeze(-1).clamp_min(1e-12)) * 2  # 4 * |component|
    cand = torch.stack(
        [
            torch.stack([s / 4, (m[..., 2, 1] - m[..., 1, 2]) / s, (m[..., 0, 2] - m[..., 2, 0]) / s,
                         (m[..., 1, 0] - m[..., 0, 1]) / s], -1),
            torch.stack([(m[..., 2, 1] - m[..., 1, 2]) / s, s / 4, (m[..., 0, 1] + m[..., 1, 0]) / s,
                         (m[..., 0, 2] + m[..., 2, 0]) / s], -1),
            torch.stack([(m[..., 0, 2] - m[..., 2, 0]) / s, (m[..., 0, 1] + m[..., 1, 0]) / s, s / 4,
                         (m[..., 1, 2] + m[..., 2, 1]) / s], -1),
            torch.stack([(m[..., 1, 0] - m[..., 0, 1]) / s, (m[..., 0, 2] + m[..., 2, 0]) / s,
                         (m[..., 1, 2] + m[..., 2, 1]) / s, s / 4], -1),
        ],
        -2,
    )
    q = cand.gather(-2, best[..., None, None].expand(*best.shape, 1, 4)).squeeze(-2)
    q = torch.where(q[..., :1] < 0, -q, q)
    return torch.nn.functional.normalize(q, dim=-1)


def slerp(q0: Tensor, q1: Tensor, t: float) -> Tensor:
    """Spherical linear interpolation of quaternions along the shorter arc (q1 -> -q1 if needed).

    Args:
        q0, q1: (N, 4) quaternions (w, x, y, z), normalised first; t in [0, 1].

    Returns:
        (N, 4) unit quaternions; constant angular velocity in t, q0 at t = 0 and +-q1 at t = 1.
    """
    q0 = torch.nn.functional.normalize(q0, dim=-1)
    q1 = torch.nn.functional.normalize(q1, dim=-1)
    dot = (q0 * q1).sum(-1, keepdim=True)
    q1 = torch.where(dot < 0, -q1, q1)
    dot = dot.abs().clamp(max=1.0)
    angle = torch.acos(dot)
    sin = torch.sin(angle)
    near = sin < 1e-6  # (almost) the same rotation: the normalised lerp is exact to first order
    safe = torch.where(near, torch.ones_like(sin), sin)
    slerped = (torch.sin((1 - t) * angle) * q0 + torch.sin(t * angle) * q1) / safe
    # (1 - t) a + t b rather than a + t (b - a): exact at both ends
    nlerped = torch.nn.functional.normalize(q0 * (1 - t) + q1 * t, dim=-1)
    return torch.where(near, nlerped, slerped)


def orthogonal_polar_factor(a: Tensor) -> Tensor:
    """The orthogonal factor Q of the polar decomposition A = Q H (H symmetric PSD), (..., 3, 3).

    For A = R S P (rotation, positive scales, signed permutation) Q = R P: the rotation part of a linear
    map, with any reflection it contains.
    """
    u, _, vh = torch.linalg.svd(a)
    return u @ vh


def canonical_rotation(quats: Tensor, log_scales: Tensor) -> tuple[Tensor, Tensor]:
    """One canonical parameter vector among the 24 that describe the same Gaussian ellipsoid.

    A Gaussian is unchanged by permuting its local axes together with its scales, by flipping an axis,
    and by q -> -q. This sorts the scales in descending order (permuting the rotation's columns, flipping
    one to keep det = +1) and, of the four remaining quaternions (the 180-degree turns about the local
    axes: q, q*i, q*j, q*k, whose scalar parts are w, -x, -y, -z), keeps the one with the largest |scalar
    part|, sign-fixed to be positive. Continuous except where scales tie or scalar parts tie.

    Args:
        quats: (N, 4) (w, x, y, z), any length; log_scales: (N, 3) natural logs of the standard deviations.

    Returns:
        unit quats (N, 4) and sorted log-scales (N, 3).
    """
    sorted_ls, order = log_scales.sort(dim=-1, descending=True)
    rot = quat_to_rotmat(quats)
    rot = rot.gather(-1, order.unsqueeze(-2).expand(-1, 3, -1))
    flip = torch.linalg.det(rot) < 0
    rot = torch.cat([rot[..., :2], torch.where(flip[:, None, None], -rot[..., 2:], rot[..., 2:])], -1)
    q = rotmat_to_quat(rot)
    w, x, y, z = q.unbind(-1)
    cands = torch.stack([
        torch.stack([w, x, y, z], -1),
        torch.stack([-x, w, z, -y], -1),
        torch.stack([-y, -z, w, x], -1),
        torch.stack([-z, y, -x, w], -1),
    ], -2)  # (N, 4, 4)
    best = cands[..., 0].abs().argmax(-1)
    q = cands.gather(-2, best[:, None, None].expand(-1, 1, 4)).squeeze(-2)
    return torch.where(q[:, :1] < 0, -q, q), sorted_ls


def smallest_three(quats: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The "smallest three" split of quaternions that compressed formats store (SPZ v3+, compressed PLY, SOG).

    Args:
        quats: (N, 4) in any component order (the formats differ: wxyz or xyzw), any length; a zero
            quaternion counts as the identity (1, 0, 0, 0) of that order.

    Returns:
        ``largest`` (N,) int64, the index of the largest-magnitude component, and ``rest`` (N, 3) float64, the
        other three components of the unit quaternion in their order, signed so that the dropped largest one
        is positive (q and -q are one rotation), so each lies in [-1/sqrt(2), 1/sqrt(2)].
    """
    quats = np.asarray(quats, dtype=np.float64)
    norm = np.sqrt((quats * quats).sum(-1, keepdims=True))
    with np.errstate(divide="ignore", invalid="ignore"):
        q = np.where(norm > 0, quats * (1.0 / norm), np.array([1.0, 0.0, 0.0, 0.0]))
    largest = np.abs(q).argmax(-1)
    rows = np.arange(len(q))
    q = np.where(q[rows, largest, None] < 0, -q, q)
    others = np.arange(3)[None, :] + (largest[:, None] <= np.arange(3)[None, :])  # indices skipping the largest
    return largest, q[rows[:, None], others]


def from_smallest_three(largest: np.ndarray, rest: np.ndarray) -> np.ndarray:
    """Inverse of :func:`smallest_three`: (N,) indices and (N, 3) components -> (N, 4) unit quaternions, the
    dropped component restored as sqrt(1 - |rest|^2) (clamped at 0 for quantised input)."""
    largest = np.asarray(largest, dtype=np.int64)
    rest = np.asarray(rest, dtype=np.float64)
    largest_value = np.sqrt(np.maximum(0.0, 1.0 - (rest * rest).sum(-1)))
    quats = np.empty((len(largest), 4))
    rows = np.arange(len(largest))
    for j in range(4):
        # component j is the largest one, or the j-th (j-1-th past the largest) of the rest
        quats[:, j] = np.where(largest == j, largest_value, rest[rows, np.minimum(j - (largest < j), 2)])
    return quats

