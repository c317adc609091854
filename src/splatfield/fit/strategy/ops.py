"""Row operations of densification on :class:`~splatfield.fit.params.GaussianParameters`: clone, split, prune,
opacity reset (graphdeco's), and relocation, growth and position noise (3DGS as MCMC, Kheradmand et al. 2024).

Every random draw takes an explicit generator (reproducible fits, exact resumption).
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from ...geometry import quat_to_rotmat
from ..params import NAMES, GaussianParameters

MAX_COPIES = 51  # relocation counts are clamped here (gsplat's n_max): more copies change nothing visible
SPLIT_SHRINK = 1.6  # graphdeco: the two halves of a split Gaussian are 1.6 times smaller


def _rows(params: GaussianParameters, index: Tensor) -> dict[str, Tensor]:
    return {name: params[name].detach()[index].clone() for name in NAMES}


@torch.no_grad()
def duplicate(params: GaussianParameters, mask: Tensor) -> int:
    """Clone the Gaussians where ``mask``: exact copies appended (the next steps pull them apart)."""
    index = torch.nonzero(mask).flatten()
    if len(index):
        params.append(_rows(params, index))
    return len(index)


@torch.no_grad()
def split(params: GaussianParameters, mask: Tensor, generator: torch.Generator) -> int:
    """Replace each Gaussian where ``mask`` by two drawn from it, each :data:`SPLIT_SHRINK` times smaller."""
    index = torch.nonzero(mask).flatten()
    if not len(index):
        return 0
    rows = _rows(params, index)
    scales = rows["log_scales"].exp()
    rot = quat_to_rotmat(torch.nn.functional.normalize(rows["quats"], dim=-1))
    noise = torch.randn((2, len(index), 3), generator=generator, device="cpu").to(scales)
    offsets = torch.einsum("nij,nj,bnj->bni", rot, scales, noise)
    new = {name: torch.cat([v, v]) for name, v in rows.items()}
    new["means"] = (rows["means"][None] + offsets).reshape(-1, 3)
    new["log_scales"] = (rows["log_scales"] - math.log(SPLIT_SHRINK)).repeat(2, 1)
    params.keep(~mask)
    params.append(new)
    return len(index)


@torch.no_grad()
def remove(params: GaussianParameters, mask: Tensor) -> int:
    """Prune the Gaussians where ``mask``."""
    n = int(mask.sum())
    if n:
        params.keep(~mask)
    return n


@torch.no_grad()
def reset_opacity(params: GaussianParameters, max_opacity: float) -> None:
    """Clamp every opacity to at most ``max_opacity`` and zero the opacities' Adam moments (graphdeco)."""
    params["opacity_logits"].clamp_(max=math.log(max_opacity / (1 - max_opacity)))
    params.reset_moments("opacity_logits")


def relocation_correction(opacities: Tensor, scales: Tensor, copies: Tensor) -> tuple[Tensor, Tensor]:
    """Opacity and scale of each of ``copies`` Gaussians that together replace one (Kheradmand et al., Eq. 9).

    The new opacity is 1 - (1 - o)^(1/N), so N of them stacked have the old opacity at the centre; the scales
    are multiplied by o / sum_{i=1..N} sum_{k=0..i-1} C(i-1, k) (-1)^k o_new^(k+1) / sqrt(k+1), which makes
    the integral of the N stacked opacity profiles along every axis equal the old one's.

    Args:
        opacities: (M,) in (0, 1); scales: (M, 3) standard deviations; copies: (M,) integers >= 1
            (clamped to :data:`MAX_COPIES`).
    """
    n = copies.clamp(1, MAX_COPIES).to(torch.float64)
    o = opacities.to(torch.float64)
    new_o = 1 - (1 - o) ** (1 / n)
    # sum over i of the inner sum = sum over k of C(N, k + 1) (-1)^k o_new^(k+1) / sqrt(k+1)
    # (hockey stick: sum_{i=k+1..N} C(i-1, k) = C(N, k+1)); terms with k + 1 > N vanish
    k = torch.arange(MAX_COPIES, dtype=torch.float64)
    log_binom = (torch.lgamma(n[:, None] + 1) - torch.lgamma(k + 2) - torch.lgamma(n[:, None] - k))
    valid = k[None] < n[:, None]
    binom = torch.where(valid, torch.exp(torch.where(valid, log_binom, 0.0)), 0.0)
    terms = binom * (-1.0) ** k * new_o[:, None] ** (k + 1) / torch.sqrt(k + 1)
    denom = terms.sum(1)
    factor = o / denom
    return new_o.to(opacities.dtype), (scales.to(torch.float64) * factor[:, None]).to(scales.dtype)


def _copies_of(sampled: Tensor, n: int) -> Tensor:
    """How many Gaussians each sampled source becomes: itself plus once per time it was drawn."""
    return torch.bincount(sampled, minlength=n)[sampled] + 1


@torch.no_grad()
def _split_sources(params: GaussianParameters, sampled: Tensor, min_opacity: float) -> dict[str, Tensor]:
    """Apply the relocation correction to the ``sampled`` sources in place; their corrected rows."""
    opac = torch.sigmoid(params["opacity_logits"].detach())
    new_o, new_s = relocation_correction(opac[sampled], params["log_scales"].detach().exp()[sampled],
                                         _copies_of(sampled, len(params)))
    eps = torch.finfo(torch.float32).eps
    new_o = new_o.clamp(min_opacity, 1 - eps)
    params.assign(sampled, {"opacity_logits": torch.logit(new_o), "log_scales": new_s.log()})
    return _rows(params, sampled)


def _sample(weights: Tensor, n: int, generator: torch.Generator) -> Tensor:
    """``n`` indices drawn with replacement, with probability proportional to ``weights``."""
    w = weights.detach().to("cpu", torch.float64)
    if not (w.sum() > 0):
        w = torch.ones_like(w)
    return torch.multinomial(w, n, replacement=True, generator=generator).to(weights.device)


@torch.no_grad()
def relocate(params: GaussianParameters, dead: Tensor, min_opacity: float, generator: torch.Generator) -> int:
    """Move the ``dead`` Gaussians onto live ones drawn in proportion to their opacity: each drawn source and its
    copies share its opacity and size (:func:`relocation_correction`); every moved row restarts its moments."""
    dead_index = torch.nonzero(dead).flatten()
    alive_index = torch.nonzero(~dead).flatten()
    if not len(dead_index) or not len(alive_index):
        return 0
    opac = torch.sigmoid(params["opacity_logits"].detach())
    sampled = alive_index[_sample(opac[alive_index], len(dead_index), generator)]
    rows = _split_sources(params, sampled, min_opacity)
    params.assign(dead_index, rows, reset=torch.cat([sampled, dead_index]))
    return len(dead_index)


@torch.no_grad()
def sample_add(params: GaussianParameters, n: int, min_opacity: float, generator: torch.Generator) -> int:
    """Add ``n`` Gaussians as copies of existing ones drawn in proportion to their opacity (sources corrected
    as in :func:`relocate`)."""
    if n <= 0 or not len(params):
        return 0
    opac = torch.sigmoid(params["opacity_logits"].detach())
    sampled = _sample(opac, n, generator)
    rows = _split_sources(params, sampled, min_opacity)
    params.assign(sampled, {}, reset=sampled)
    params.append(rows)
    return n


@torch.no_grad()
def inject_noise(params: GaussianParameters, scale: float, generator: torch.Generator,
                 min_opacity: float = 0.005) -> None:
    """Move every mean by Gaussian noise shaped by its covariance, strong for nearly transparent Gaussians and
    vanishing for opaque ones: ``scale`` * sigmoid(-100 (o - min_opacity)) * Sigma @ eta, eta ~ N(0, I)."""
    means = params["means"]
    opac = torch.sigmoid(params["opacity_logits"].detach())
    rot = quat_to_rotmat(torch.nn.functional.normalize(params["quats"].detach(), dim=-1))
    var = params["log_scales"].detach().exp() ** 2
    cov = torch.einsum("nij,nj,nkj->nik", rot, var, rot)
    eta = torch.randn(means.shape, generator=generator, device="cpu").to(means)
    gate = torch.sigmoid(-100 * (opac - min_opacity))
    means.add_(torch.einsum("nij,nj->ni", cov, eta) * (gate * scale)[:, None])
