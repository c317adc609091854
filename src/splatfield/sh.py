"""Real spherical harmonics up to degree 3, with the constants and sign conventions of
graphdeco-inria's rasterizer (`utils/sh_utils.py`, `forward.cu: computeColorFromSH`).

Coefficients are stored per splat as ``sh`` of shape (N, K, 3) with K = (d+1)^2: index 0 is the DC
term, then band 1 (3 terms), band 2 (5), band 3 (7). The colour seen from direction ``dir`` is
``clamp(sum_k sh[k] * Y_k(dir) + 0.5, min=0)``.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from numba import njit, prange
from torch import Tensor

C0 = 0.28209479177387814
C1 = 0.4886025119029199
C2 = (
    1.0925484305920792,
    -1.0925484305920792,
    0.31539156525252005,
    -1.0925484305920792,
    0.5462742152960396,
)
C3 = (
    -0.5900435899266435,
    2.890611442640554,
    -0.4570457994644658,
    0.3731763325901154,
    -0.4570457994644658,
    1.445305721320277,
    -0.5900435899266435,
)

MAX_SH_DEGREE = 3
# Every constant of the basis, in the order sh_basis_into reads them: C0, C1, C2[0..4], C3[0..6], then the
# integer factors 2, 3, 4. Passed as an array of the directions' dtype, so float32 directions are evaluated
# in float32 arithmetic exactly as torch evaluates the same expressions (bitwise equal results).
SH_CONSTANTS = (C0, C1, *C2, *C3, 2.0, 3.0, 4.0)
SH_CONSTANTS_F64 = np.array(SH_CONSTANTS, dtype=np.float64)  # for float64 kernels (field, renderer)
# below this many directions the numba kernel's thread start-up costs more than torch's few small ops save
_KERNEL_MIN_DIRS = 256


def num_sh_coeffs(degree: int) -> int:
    """Number of coefficients per colour channel for SH degree ``degree`` (0..3)."""
    if not 0 <= degree <= MAX_SH_DEGREE:
        raise ValueError(f"SH degree must be in 0..{MAX_SH_DEGREE}, got {degree}")
    return (degree + 1) ** 2


def sh_degree_from_coeffs(k: int) -> int:
    """Inverse of :func:`num_sh_coeffs`; raises ``ValueError`` when ``k`` is not a square in 1..16."""
    d = math.isqrt(k) - 1
    if k <= 0 or (d + 1) ** 2 != k or d > MAX_SH_DEGREE:
        raise ValueError(f"{k} coefficients per channel is not a valid SH size (1, 4, 9 or 16)")
    return d


@njit(cache=True, inline="always")
def sh_basis_into(x: float, y: float, z: float, n_coeffs: int, c: np.ndarray, out: np.ndarray) -> None:
    """Write the first ``n_coeffs`` (1, 4, 9 or 16) basis values at unit direction (x, y, z) into ``out``.

    ``c`` is ``SH_CONSTANTS`` as an array; arithmetic is in its dtype. The expressions and their order
    are those of :func:`sh_basis`'s torch formulation, so both give identical values. Inlined into the
    kernels of ``splatfield.field``, whose numba cache does not notice edits here: clear it after one.
    """
    out[0] = c[0]
    if n_coeffs > 1:
        out[1] = -c[1] * y
        out[2] = c[1] * z
        out[3] = -c[1] * x
    if n_coeffs > 4:
        xx, yy, zz = x * x, y * y, z * z
        xy, yz, xz = x * y, y * z, x * z
        two, three, four = c[14], c[15], c[16]
        out[4] = c[2] * xy
        out[5] = c[3] * yz
        out[6] = c[4] * (two * zz - xx - yy)
        out[7] = c[5] * xz
        out[8] = c[6] * (xx - yy)
        if n_coeffs > 9:
            out[9] = c[7] * y * (three * xx - yy)
            out[10] = c[8] * xy * z
            out[11] = c[9] * y * (four * zz - xx - yy)
            out[12] = c[10] * z * (two * zz - three * xx - three * yy)
            out[13] = c[11] * x * (four * zz - xx - yy)
            out[14] = c[12] * z * (xx - yy)
            out[15] = c[13] * x * (xx - three * yy)


@njit(parallel=True, cache=True)
def _sh_basis_kernel(dirs: np.ndarray, c: np.ndarray, out: np.ndarray) -> None:
    """(M, 3) directions -> (M, K) basis values, one direction per iteration."""
    n_coeffs = out.shape[1]
    for i in prange(dirs.shape[0]):
        sh_basis_into(dirs[i, 0], dirs[i, 1], dirs[i, 2], n_coeffs, c, out[i])


def _sh_basis_torch(degree: int, dirs: Tensor) -> Tensor:
    """Differentiable formulation of :func:`sh_basis` (any device, any float dtype, autograd)."""
    x, y, z = dirs.unbind(-1)
    out = [torch.full_like(x, C0)]
    if degree >= 1:
        out += [-C1 * y, C1 * z, -C1 * x]
    if degree >= 2:
        xx, yy, zz = x * x, y * y, z * z
        xy, yz, xz = x * y, y * z, x * z
        out += [
            C2[0] * xy,
            C2[1] * yz,
            C2[2] * (2.0 * zz - xx - yy),
            C2[3] * xz,
            C2[4] * (xx - yy),
        ]
    if degree >= 3:
        out += [
            C3[0] * y * (3.0 * xx - yy),
            C3[1] * xy * z,
            C3[2] * y * (4.0 * zz - xx - yy),
            C3[3] * z * (2.0 * zz - 3.0 * xx - 3.0 * yy),
            C3[4] * x * (4.0 * zz - xx - yy),
            C3[5] * z * (xx - yy),
            C3[6] * x * (xx - 3.0 * yy),
        ]
    return torch.stack(out, dim=-1)


def sh_basis(degree: int, dirs: Tensor) -> Tensor:
    """Evaluate the real SH basis.

    CPU float32/float64 directions that need no gradient go through a numba kernel (one pass, no
    temporaries; ~10x faster than the torch formulation for many directions); anything else (autograd,
    other devices or dtypes) through the differentiable torch formulation. Both give identical values.

    Args:
        degree: 0..3.
        dirs: (..., 3) unit directions.

    Returns:
        (..., (degree+1)^2) basis values Y_k(dir), in ``dirs``' dtype and on its device.
    """
    k = num_sh_coeffs(degree)
    needs_grad = dirs.requires_grad and torch.is_grad_enabled()
    if needs_grad or dirs.device.type != "cpu" or dirs.dtype not in (torch.float32, torch.float64) \
            or dirs.numel() < 3 * _KERNEL_MIN_DIRS:
        return _sh_basis_torch(degree, dirs)
    flat = dirs.detach().reshape(-1, 3).contiguous().numpy()
    out = np.empty((flat.shape[0], k), dtype=flat.dtype)
    _sh_basis_kernel(flat, np.array(SH_CONSTANTS, dtype=flat.dtype), out)
    return torch.from_numpy(out).reshape(*dirs.shape[:-1], k)


def eval_sh(sh: Tensor, dirs: Tensor, degree: int | None = None) -> Tensor:
    """Raw SH value ``sum_k sh[..., k, :] * Y_k(dir)`` (no +0.5 offset, no clamp).

    Args:
        sh: (..., K, 3) coefficients.
        dirs: (..., 3) unit directions, broadcastable against ``sh[..., 0, :]``.
        degree: evaluate only up to this degree (default: all of ``sh``).

    Returns:
        (..., 3).
    """
    full = sh_degree_from_coeffs(sh.shape[-2])
    degree = full if degree is None else degree
    if degree > full:
        raise ValueError(f"cannot evaluate degree {degree} from SH of degree {full}")
    basis = sh_basis(degree, dirs)  # (..., k)
    k = basis.shape[-1]
    return (basis.unsqueeze(-1) * sh[..., :k, :]).sum(-2)


def sh_to_color(sh: Tensor, dirs: Tensor, degree: int | None = None) -> Tensor:
    """Colour a renderer shows: ``clamp(eval_sh + 0.5, min=0)``; shapes as :func:`eval_sh`."""
    return (eval_sh(sh, dirs, degree) + 0.5).clamp_min(0.0)


def rgb_to_sh(rgb: Tensor) -> Tensor:
    """DC coefficient that shows colour ``rgb`` (any shape): ``(rgb - 0.5) / C0``."""
    return (rgb - 0.5) / C0


def sh_to_rgb(dc: Tensor) -> Tensor:
    """Colour of a DC coefficient (any shape), without clamping: ``dc * C0 + 0.5``."""
    return dc * C0 + 0.5
