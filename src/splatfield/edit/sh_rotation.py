"""Rotating spherical-harmonic colour: one real Wigner-D matrix per band, in graphdeco's real SH basis.

Convention:
    - Basis and signs are those of :mod:`splatfield.sh` (graphdeco-inria's, which the renderer evaluates):
      band l holds coefficients ``l^2 .. (l+1)^2 - 1`` and the DC term (band 0) never changes.
    - Rotating a splat by R (active, column vectors: ``x -> R x``) must leave what it shows along each
      direction attached to that direction: the rotated colour along ``R d`` is the original colour along
      ``d``, i.e. ``f'(d) = f(R^T d)``. The coefficients change as ``c'_l = D_l(R) c_l`` per band.
    - ``D_l(R)`` is derived, not tabulated: the basis of one band is a space of polynomials that rotations
      map into itself, so ``Y_l(R^T d) = Y_l(d) D_l`` (basis values as a row) holds exactly for every direction;
      the least-squares solution over a fixed, well-spread set of directions recovers it to float64 rounding
      (~1e-15). The graphdeco basis is orthonormal, so every ``D_l`` is orthogonal and ``D_l(R1 R2) =
      D_l(R1) D_l(R2)`` (``tests/edit/test_sh_rotation.py`` checks both, and that renders agree).
    - Entries within 1e-12 of -1, 0 or 1 are snapped to them, so axis flips (180-degree turns about an
      axis) are exact sign changes and round trips through them are bit-exact.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import torch
from torch import Tensor

from ..sh import MAX_SH_DEGREE, sh_basis, sh_degree_from_coeffs

_N_DIRECTIONS = 64
_SNAP = 1e-12


@functools.cache
def _sample_directions() -> np.ndarray:
    """(M, 3) float64 unit directions on a Fibonacci sphere: spread evenly, so every band's basis
    matrix over them is well conditioned."""
    i = np.arange(_N_DIRECTIONS) + 0.5
    z = 1.0 - 2.0 * i / _N_DIRECTIONS
    r = np.sqrt(1.0 - z * z)
    phi = math.pi * (3.0 - math.sqrt(5.0)) * i
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def _band_basis(dirs: np.ndarray, band: int) -> np.ndarray:
    """(M, 2l + 1) basis values of band ``band`` at ``dirs`` (float64)."""
    values = sh_basis(band, torch.from_numpy(np.ascontiguousarray(dirs))).numpy()
    return values[:, band * band:(band + 1) ** 2]


@functools.cache
def _band_pseudoinverses() -> tuple[np.ndarray, ...]:
    """pinv of each band's (M, 2l + 1) basis matrix at the sample directions, bands 1..3."""
    dirs = _sample_directions()
    return tuple(np.linalg.pinv(_band_basis(dirs, band)) for band in range(1, MAX_SH_DEGREE + 1))


def check_rotation(rotation: Tensor | np.ndarray, atol: float = 1e-5) -> np.ndarray:
    """``rotation`` as a (3, 3) float64 array, once checked to be a proper rotation (orthonormal, det +1).

    Raises:
        ValueError: wrong shape, non-finite entries, not orthonormal within ``atol``, or a reflection.
    """
    r = np.asarray(rotation.detach().cpu().numpy() if isinstance(rotation, Tensor) else rotation, dtype=np.float64)
    if r.shape != (3, 3) or not np.isfinite(r).all():
        raise ValueError(f"a rotation must be a finite 3x3 matrix, got shape {r.shape}")
    if not np.allclose(r @ r.T, np.eye(3), atol=atol):
        raise ValueError("the matrix is not a rotation: R R^T differs from the identity")
    if np.linalg.det(r) < 0:
        raise ValueError("the matrix is a reflection (det -1), not a rotation")
    return r


def wigner_d_matrices(rotation: Tensor | np.ndarray, degree: int = MAX_SH_DEGREE) -> list[np.ndarray]:
    """The real Wigner-D matrices ``D_1 .. D_degree`` of ``rotation`` (3, 3) in graphdeco's basis.

    Returns:
        ``degree`` float64 arrays; ``D_l`` is (2l + 1, 2l + 1) and maps band l's coefficients of a splat to
        those of the rotated splat (see the module's convention).
    """
    r = check_rotation(rotation)
    if not 0 <= degree <= MAX_SH_DEGREE:
        raise ValueError(f"SH degree must be in 0..{MAX_SH_DEGREE}, got {degree}")
    dirs = _sample_directions()
    turned_back = dirs @ r  # rows R^T d
    out = []
    for band in range(1, degree + 1):
        d = _band_pseudoinverses()[band - 1] @ _band_basis(turned_back, band)
        for target in (-1.0, 0.0, 1.0):
            d[np.abs(d - target) < _SNAP] = target
        out.append(d)
    return out


def rotate_sh(sh: Tensor, rotation: Tensor | np.ndarray) -> Tensor:
    """SH coefficients (N, K, 3) of splats rotated by ``rotation`` (3, 3); DC unchanged, same dtype.

    The arithmetic is float64 (one matrix product with the block-diagonal matrix of every band); the result is
    cast back to ``sh``'s dtype. Where every ``D_l`` is diagonal (the identity, half turns about an axis) the
    coefficients only change sign, exactly, in their own dtype.
    """
    degree = sh_degree_from_coeffs(sh.shape[1])
    if degree == 0:
        return sh
    k = sh.shape[1]
    blocks = np.zeros((k - 1, k - 1))
    for band, d in enumerate(wigner_d_matrices(rotation, degree), start=1):
        lo, hi = band * band - 1, (band + 1) ** 2 - 1
        blocks[lo:hi, lo:hi] = d
    out = sh.clone()
    if np.array_equal(blocks, np.diag(np.diag(blocks))):
        out[:, 1:] *= torch.as_tensor(np.diag(blocks).copy(), dtype=sh.dtype, device=sh.device)[None, :, None]
        return out
    rest = sh[:, 1:].to(torch.float64).transpose(1, 2).reshape(-1, k - 1)
    turned = rest @ torch.as_tensor(blocks.T, device=sh.device)
    out[:, 1:] = turned.reshape(len(sh), 3, k - 1).transpose(1, 2).to(sh.dtype)
    return out
