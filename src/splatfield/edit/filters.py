"""Operations that drop splats or SH bands: keep / delete by mask, crop to a region, NaN / Inf cleanup, SH
band filtering.

Convention:
    - Each takes Splats and returns Splats; the kept splats stay in their order, with their extras rows.
    - ``crop_box`` / ``crop_sphere`` keep what :func:`~splatfield.edit.regions.in_box` /
      :func:`~splatfield.edit.regions.in_sphere` select (splat-transform 3.7's ``-B`` / ``-S``).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor

from ..sh import MAX_SH_DEGREE
from ..splats import Splats
from .regions import in_box, in_sphere


def _mask(splats: Splats, mask: Tensor) -> Tensor:
    mask = torch.as_tensor(mask, device=splats.device)
    if mask.dtype != torch.bool or mask.shape != (len(splats),):
        raise ValueError(f"a selection must be a bool tensor of shape ({len(splats)},), got {mask.dtype} "
                         f"{tuple(mask.shape)}")
    return mask


def keep(splats: Splats, mask: Tensor) -> Splats:
    """The splats of ``mask`` (N,) bool."""
    return splats[_mask(splats, mask)]


def delete(splats: Splats, mask: Tensor) -> Splats:
    """The splats outside ``mask`` (N,) bool."""
    return splats[~_mask(splats, mask)]


def crop_box(splats: Splats, lo: Sequence[float] | Tensor, hi: Sequence[float] | Tensor) -> Splats:
    """The splats whose centre lies in the closed box [lo, hi]."""
    return keep(splats, in_box(splats, lo, hi))


def crop_sphere(splats: Splats, centre: Sequence[float] | Tensor, radius: float) -> Splats:
    """The splats whose centre lies strictly inside the sphere."""
    return keep(splats, in_sphere(splats, centre, radius))


def finite_mask(splats: Splats) -> Tensor:
    """Splats whose Gaussian can be drawn: no NaN anywhere, no infinity except opacity logit +inf (opacity
    exactly 1) and log-scale -inf (zero size), and a quaternion of non-zero length (splat-transform 3.7's
    ``-N`` rule). Extras are not looked at: NaN may mark a missing value there."""
    ok = ~torch.isnan(splats.opacity_logits) & (splats.opacity_logits != -torch.inf)
    ok &= torch.isfinite(splats.means).all(dim=1)
    ok &= torch.isfinite(splats.quats).all(dim=1) & (splats.quats != 0).any(dim=1)
    ok &= (~torch.isnan(splats.log_scales) & (splats.log_scales != torch.inf)).all(dim=1)
    ok &= torch.isfinite(splats.sh).flatten(1).all(dim=1)
    return ok


def filter_nan(splats: Splats) -> Splats:
    """The splats of :func:`finite_mask`."""
    return splats[finite_mask(splats)]


def filter_sh(splats: Splats, degree: int) -> Splats:
    """SH bands above ``degree`` (0..3) removed; a scene of lower degree is returned as it is (no padding)."""
    if not 0 <= degree <= MAX_SH_DEGREE:
        raise ValueError(f"SH degree must be in 0..{MAX_SH_DEGREE}, got {degree}")
    return splats.with_sh_degree(min(degree, splats.sh_degree))
