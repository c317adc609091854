"""Moment matching: one Gaussian standing for a group of Gaussians (Hierarchical 3DGS, Kerbl et al. 2024).

Convention:
    - Arrays are float64 numpy; a group of Gaussians is given by a label per member (``group``, (M,) int in
      0..G-1) and the members' rows (``members``, (M,) int), so any number of groups of any sizes merge in
      one vectorised call.
    - A Gaussian's merge weight is w = o (s1 s2 + s1 s3 + s2 s3): its opacity times the second elementary
      symmetric polynomial of its scales (standard deviations), a proxy of the surface it covers.
    - The parent's mean is the weighted mean of the members' means; its covariance follows the law of total
      covariance, sum_i p_i (Sigma_i + (mu_i - mu)(mu_i - mu)^T) with p_i = w_i / sum w; its SH are the
      weighted mean of the members' SH; its opacity is sum w_i / (s1 s2 + s1 s3 + s2 s3) of its own scales,
      clamped to [0, 1 - OPACITY_EPS] (the summed weight spread over the parent's surface; kept below 1 so
      that the logit stays finite and differentiable).
    - The shares p_i may come from other weights than the ones whose sum sets the opacity (``shares`` and
      ``weights`` of :func:`merge_groups`): decimation takes the shares from what the views see.
    - Covariances factor as R diag(s^2) R^T with the scales in descending order and det R = +1
      (:func:`gaussian_from_covariance`).
"""

from __future__ import annotations

import numpy as np
import torch

from ..geometry import quat_to_rotmat, rotmat_to_quat
from ..splats import Splats

OPACITY_EPS = 1e-7
# Eigenvalues below this fraction of a covariance's largest one are numerical noise of a flat Gaussian: they
# are raised to it so that the log-scale stays finite (exp(-18) relative, as thin as trained discs get).
RELATIVE_VARIANCE_FLOOR = 1e-16
_TINY = np.finfo(np.float64).tiny


def surface(scales: np.ndarray) -> np.ndarray:
    """(N,) s1 s2 + s1 s3 + s2 s3 of (N, 3) scales."""
    s1, s2, s3 = scales[:, 0], scales[:, 1], scales[:, 2]
    return s1 * s2 + s1 * s3 + s2 * s3


def merge_weights(scales: np.ndarray, opacities: np.ndarray) -> np.ndarray:
    """(N,) merge weights o (s1 s2 + s1 s3 + s2 s3) of Gaussians with (N, 3) scales and (N,) opacities."""
    return opacities * surface(scales)


def covariances(rotations: np.ndarray, scales: np.ndarray) -> np.ndarray:
    """(N, 3, 3) R diag(s^2) R^T of (N, 3, 3) rotations and (N, 3) scales."""
    rs = rotations * scales[:, None, :]
    return rs @ rs.transpose(0, 2, 1)


def gaussian_from_covariance(cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation and scales of symmetric covariances: (N, 3, 3) -> (N, 3, 3) rotations (det +1, column j the
    axis of scale j) and (N, 3) scales in descending order, so that R diag(s^2) R^T = cov."""
    cov = 0.5 * (cov + cov.transpose(0, 2, 1))
    values, vectors = np.linalg.eigh(cov)  # ascending
    values, vectors = values[:, ::-1], vectors[:, :, ::-1].copy()
    floor = np.maximum(values[:, :1], 0.0) * RELATIVE_VARIANCE_FLOOR
    values = np.maximum(values, np.maximum(floor, _TINY))
    vectors[np.linalg.det(vectors) < 0, :, 2] *= -1
    return vectors, np.sqrt(values)


def parent_opacity(weights: np.ndarray, scales: np.ndarray) -> np.ndarray:
    """(G,) opacities of parents with summed weights (G,) and scales (G, 3): the weight spread over the
    parent's surface, clamped to [0, 1 - OPACITY_EPS]."""
    return np.clip(weights / np.maximum(surface(scales), _TINY), 0.0, 1.0 - OPACITY_EPS)


def spread_saturated(scales: np.ndarray, weights: np.ndarray, power: float) -> tuple[np.ndarray, np.ndarray]:
    """Scales and opacities of parents whose summed weight exceeds their surface (opacity o* = w / surface > 1,
    which the clamp to 1 would lose): the scales grow by o*^(power / 2), so the surface takes o*^power of the
    excess and the opacity the rest (clamped). ``power`` = 0 is the plain clamp, 1 conserves the weight.

    Overlapping Gaussians of an opaque surface saturate this way; a parent clamped to opacity 1 then covers
    less than its children did and leaves cracks between neighbours. Returns (G, 3) scales, (G,) opacities.
    """
    excess = np.maximum(weights / np.maximum(surface(scales), _TINY), 1.0)
    grown = scales * (excess ** (power / 2))[:, None]
    return grown, parent_opacity(weights, grown)


def merge_groups(means: np.ndarray, covs: np.ndarray, sh: np.ndarray, shares: np.ndarray, weights: np.ndarray,
                 members: np.ndarray, group: np.ndarray, n_groups: int) -> tuple[np.ndarray, ...]:
    """Moment-matched parents of ``n_groups`` groups (see the module's Convention).

    Args:
        means: (N, 3); covs: (N, 3, 3); sh: (N, K, 3) of all Gaussians.
        shares: (N,) what each member's share p_i is proportional to (the merge weights, for the plain rule).
        weights: (N,) merge weights, whose sum over a group sets the parent's opacity.
        members: (M,) rows of the Gaussians that merge; group: (M,) the group of each, in 0..n_groups-1.

    Returns:
        The parents' means (G, 3), covariances (G, 3, 3), SH (G, K, 3), summed weights (G,), rotations
        (G, 3, 3), scales (G, 3) and opacities (G,).
    """
    s = shares[members]
    total = np.bincount(group, s, minlength=n_groups)
    # a group whose shares are all 0 (transparent or unseen members) merges with equal shares
    count = np.bincount(group, minlength=n_groups).astype(np.float64)
    zero = total[group] <= 0
    p = np.where(zero, 1.0 / np.maximum(count[group], 1.0), s / np.where(zero, 1.0, total[group]))

    def weighted_sum(values: np.ndarray) -> np.ndarray:
        flat = values.reshape(len(values), int(np.prod(values.shape[1:])))
        out = np.empty((n_groups, flat.shape[1]))
        for c in range(flat.shape[1]):
            out[:, c] = np.bincount(group, p * flat[:, c], minlength=n_groups)
        return out.reshape((n_groups, *values.shape[1:]))

    mu = weighted_sum(means[members])
    d = means[members] - mu[group]
    cov = weighted_sum(covs[members] + d[:, :, None] * d[:, None, :])
    sh_parent = weighted_sum(sh[members])
    summed = np.bincount(group, weights[members], minlength=n_groups)
    rot, scales = gaussian_from_covariance(cov)
    return mu, cov, sh_parent, summed, rot, scales, parent_opacity(summed, scales)


def splats_arrays(splats: Splats) -> dict[str, np.ndarray]:
    """The float64 arrays moment matching works on: means, covs, sh, weights, opacities, scales, rotations."""
    s = splats.detach().to("cpu", torch.float64)
    rot = quat_to_rotmat(s.quats).numpy()
    scales = s.scales.numpy()
    opacities = s.opacities.numpy()
    return {"means": s.means.numpy(), "covs": covariances(rot, scales), "sh": s.sh.numpy(),
            "weights": merge_weights(scales, opacities), "opacities": opacities, "scales": scales, "rotations": rot}


def to_splats(means: np.ndarray, rotations: np.ndarray, scales: np.ndarray, opacities: np.ndarray, sh: np.ndarray,
              dtype: torch.dtype = torch.float32) -> Splats:
    """Splats from float64 arrays (quaternions from the rotations, logits from opacities in [0, 1])."""
    quats = rotmat_to_quat(torch.from_numpy(np.ascontiguousarray(rotations))).numpy()
    with np.errstate(divide="ignore"):
        logits = np.log(opacities) - np.log1p(-opacities)
    return Splats.from_numpy(means=means, quats=quats, log_scales=np.log(scales), opacity_logits=logits, sh=sh,
                             dtype=dtype)


def moment_match(splats: Splats, group: np.ndarray | torch.Tensor, n_groups: int | None = None) -> Splats:
    """One Gaussian per group of ``splats`` by the plain rule of the module's Convention: ``group`` (N,)
    labels each splat with its group in 0..G-1 (-1 leaves the splat out); returns G splats, parent g at row g,
    in ``splats``' dtype. G is ``n_groups``, or the largest label + 1.

    Raises:
        ValueError: ``group`` of the wrong length, or a group in 0..G-1 without members.
    """
    labels = group.cpu().numpy() if isinstance(group, torch.Tensor) else np.asarray(group)
    labels = labels.astype(np.int64)
    if labels.shape != (len(splats),):
        raise ValueError(f"group has shape {labels.shape}, expected ({len(splats)},)")
    members = np.flatnonzero(labels >= 0)
    n = (int(labels.max()) + 1 if len(members) else 0) if n_groups is None else n_groups
    if len(members) and labels[members].max() >= n:
        raise ValueError(f"group labels reach {labels[members].max()}, beyond n_groups={n}")
    if n and np.bincount(labels[members], minlength=n).min() == 0:
        raise ValueError("every group in 0..n_groups-1 needs at least one member")
    a = splats_arrays(splats)
    mu, _, sh, _, rot, scales, opacity = merge_groups(a["means"], a["covs"], a["sh"], a["weights"], a["weights"],
                                                      members, labels[members], n)
    return to_splats(mu, rot, scales, opacity, sh, splats.dtype)
