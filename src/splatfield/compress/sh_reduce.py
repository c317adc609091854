"""SH reduction per Gaussian: keep the bands whose view-dependent colour matters, refit the kept ones.

graphdeco's SH basis is orthonormal on the sphere, so the mean over all directions of the squared colour a
band adds is its coefficients' sum of squares over 4 pi: :func:`band_energy` is that sum. A Gaussian keeps
the bands up to the highest whose energy reaches its threshold (the codec sets thresholds from its SH
quantisation step, so a dropped band is one that would nearly quantise to zeros).

Truncation is the least-squares fit over uniformly spread directions; :func:`refit` fits the kept bands to
the full colour over given directions (those the Gaussian is seen from) with the uniform-sphere error as a
regulariser, so a Gaussian looks as before from the views that matter while staying sane elsewhere.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from ..sh import num_sh_coeffs, sh_basis, sh_degree_from_coeffs


def band_energy(sh: Tensor) -> Tensor:
    """(N, D) sum of squared coefficients of bands 1..D (all channels); D = the SH degree of ``sh`` (N, K, 3)."""
    degree = sh_degree_from_coeffs(sh.shape[1])
    return torch.stack([(sh[:, b * b:(b + 1) ** 2] ** 2).sum((1, 2)) for b in range(1, degree + 1)], 1) \
        if degree else sh.new_zeros(len(sh), 0)


def kept_degrees(sh: Tensor, thresholds: Tensor) -> Tensor:
    """(N,) int64: per Gaussian the highest band whose :func:`band_energy` is >= its threshold (0 if none).

    Args:
        sh: (N, K, 3). thresholds: (N, D) per Gaussian and band (bands 1..D).
    """
    energy = band_energy(sh)
    keep = energy >= thresholds
    bands = torch.arange(1, energy.shape[1] + 1)
    return torch.where(keep, bands, 0).amax(1) if energy.shape[1] else torch.zeros(len(sh), dtype=torch.int64)


def refit(sh: Tensor, degrees: Tensor, dirs: Tensor | None = None, prior_weight: float = 1.0) -> Tensor:
    """Coefficients of bands above ``degrees`` zeroed and the kept ones (DC included) refit.

    Minimises, per Gaussian, mean_v |colour_kept(d_v) - colour_full(d_v)|^2 over its directions ``dirs`` plus
    ``prior_weight`` times the same error averaged over the whole sphere (which for this orthonormal basis is
    |c - c_truncated|^2 / 4 pi plus a constant). Without directions the result is plain truncation.

    Args:
        sh: (N, K, 3). degrees: (N,) kept degree per Gaussian.
        dirs: (N, V, 3) unit directions per Gaussian, or None.

    Returns:
        (N, K, 3) in sh's dtype; rows whose bands are all kept come back unchanged.
    """
    k = sh.shape[1]
    trunc = sh.clone()
    for d in range(sh_degree_from_coeffs(k)):
        rows = degrees == d
        trunc[rows, num_sh_coeffs(d):] = 0
    if dirs is None:
        return trunc
    out = trunc.clone()
    full_degree = sh_degree_from_coeffs(k)
    for d in range(full_degree):
        rows = (degrees == d).nonzero().flatten()
        if len(rows) == 0:
            continue
        kd = num_sh_coeffs(d)
        dv = dirs[rows].to(torch.float64)
        y_full = sh_basis(full_degree, dv)  # (n, V, K)
        target = torch.einsum("nvk,nkc->nvc", y_full, sh[rows].to(torch.float64))
        a = y_full[..., :kd]
        v = dv.shape[1]
        reg = prior_weight / (4 * math.pi)
        lhs = a.transpose(1, 2) @ a / v + reg * torch.eye(kd, dtype=torch.float64)
        rhs = a.transpose(1, 2) @ target / v + reg * trunc[rows, :kd].to(torch.float64)
        out[rows, :kd] = torch.linalg.solve(lhs, rhs).to(sh.dtype)
    return out


def view_directions(means: Tensor, centres: Tensor) -> Tensor:
    """(N, V, 3) unit directions from each of V camera centres (V, 3) to each mean (N, 3) (the renderer's
    SH direction)."""
    d = means[:, None, :].to(torch.float64) - centres[None].to(torch.float64)
    return d / d.norm(dim=-1, keepdim=True).clamp_min(1e-12)
