"""Lifting 2D label maps to per-splat labels, training-free: FlashSplat's contribution-weighted vote with SAGD's
multi-view agreement and boundary decomposition, and a 3D neighbourhood filter.

Convention:
    - Labels are integers; -1 (:data:`UNKNOWN`) marks a splat no labelled pixel saw (or one whose evidence was
      too weak). They go to ``Splats.extras["label"]`` (int32, as PLY stores it) with
      ``extras["label_confidence"]`` (float32 in [0, 1]: the winning label's share of the splat's (biased)
      votes, or the share of its neighbours that agree where the 3D filter or the nearest-neighbour fill set
      it; 0 for unknown).
    - The background is an ordinary label value of the maps (``background``, 0 by default) whose votes are
      multiplied by ``background_bias`` before the argmax: above 1 the objects shrink to their confident core,
      below 1 they grow into ambiguous boundary splats.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch
from scipy.spatial import cKDTree
from torch import Tensor

from ..camera import Camera
from ..splats import Splats
from .contributions import LabelContributions, contributions

UNKNOWN = -1
UNSEEN_POLICIES = ("unknown", "nearest")

DEFAULT_BACKGROUND_BIAS = 1.0
DEFAULT_MIN_CONTRIBUTION = 0.0
DEFAULT_KNN = 16
DEFAULT_KNN_MAJORITY = 0.75
DEFAULT_BOUNDARY_SHARE = 0.25



@dataclass(frozen=True)
class Assignment:
    """labels (N,) int64 label values (-1 unknown); confidence (N,) float32 in [0, 1]."""

    labels: Tensor
    confidence: Tensor


def _neighbour_majority(points: np.ndarray, labels: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """For every point: the most frequent label in its neighbourhood (itself and its k nearest other points)
    and the share of the neighbourhood that holds it."""
    k = min(k, len(points) - 1)
    if k < 1:
        return labels.copy(), np.ones(len(labels))
    _, idx = cKDTree(points).query(points, k + 1)
    neighbour = labels[idx]  # the first hit is the point itself
    values, inverse = np.unique(neighbour, return_inverse=True)
    counts = np.zeros((len(points), len(values)), np.int64)
    np.add.at(counts, (np.repeat(np.arange(len(points)), k + 1), inverse.ravel()), 1)
    best = counts.argmax(1)
    return values[best], counts[np.arange(len(points)), best] / (k + 1)


def assign_labels(
    votes: LabelContributions,
    means: Tensor,
    background: int | None = 0,
    background_bias: float = DEFAULT_BACKGROUND_BIAS,
    min_contribution: float = DEFAULT_MIN_CONTRIBUTION,
    min_agreement: float = 0.0,
    knn: int = DEFAULT_KNN,
    knn_majority: float = DEFAULT_KNN_MAJORITY,
    unseen: str = "unknown",
) -> Assignment:
    """Each splat's label from its votes, in this order:

    1. argmax of the votes, the background's multiplied by ``background_bias`` (FlashSplat);
    2. unknown where the total vote is 0 or below ``min_contribution`` (pixels' worth of alpha x T);
    3. unknown where the label won fewer than ``min_agreement`` of the views that saw the splat (SAGD);
    4. 3D outlier filter: a labelled splat whose neighbourhood (itself and its ``knn`` nearest labelled
       splats) holds another label with a share of at least ``knn_majority`` takes that label (0: off);
    5. ``unseen="nearest"``: every unknown splat takes the label of the nearest labelled splat.

    Args:
        votes: from :func:`~splatfield.segment.contributions.contributions`.
        means: (N, 3) splat centres (for steps 4 and 5).
    """
    if unseen not in UNSEEN_POLICIES:
        raise ValueError(f"unseen must be one of {', '.join(UNSEEN_POLICIES)}, got {unseen!r}")
    if not background_bias >= 0 or not math.isfinite(background_bias):
        raise ValueError(f"background_bias must be a finite number >= 0, got {background_bias}")
    if not min_contribution >= 0:
        raise ValueError(f"min_contribution must be >= 0, got {min_contribution}")
    if not 0 <= min_agreement <= 1:
        raise ValueError(f"min_agreement must be in [0, 1], got {min_agreement}")
    if knn < 0 or not 0 < knn_majority <= 1:
        raise ValueError(f"knn must be >= 0 and knn_majority in (0, 1], got {knn} and {knn_majority}")
    weights = votes.weights.detach().cpu().double().numpy()
    n = len(weights)
    if means.shape != (n, 3):
        raise ValueError(f"means has shape {tuple(means.shape)}, expected ({n}, 3)")
    labels = np.full(n, UNKNOWN, np.int64)
    confidence = np.zeros(n)
    if votes.labels.size:
        scores = weights.copy()
        bg = votes.column(background) if background is not None else None
        if bg is not None:
            scores[:, bg] *= background_bias
        best = scores.argmax(1)
        score_sum = scores.sum(1)
        total = weights.sum(1)
        known = (total > 0) & (total >= min_contribution) & (score_sum > 0)
        if min_agreement > 0:
            won = votes.views.cpu().numpy()[np.arange(n), best]
            known &= won >= min_agreement * np.maximum(votes.seen.cpu().numpy(), 1)
        labels[known] = votes.labels[best[known]]
        confidence[known] = scores[known, best[known]] / score_sum[known]
    points = means.detach().cpu().double().numpy()
    labelled = np.flatnonzero(labels != UNKNOWN)
    if knn > 0 and len(labelled) > 1:
        majority, share = _neighbour_majority(points[labelled], labels[labelled], knn)
        flip = (majority != labels[labelled]) & (share >= knn_majority)
        labels[labelled[flip]] = majority[flip]
        confidence[labelled[flip]] = share[flip]
    if unseen == "nearest" and 0 < len(labelled) < n:
        missing = np.flatnonzero(labels == UNKNOWN)
        _, nearest = cKDTree(points[labelled]).query(points[missing], 1)
        labels[missing] = labels[labelled[nearest]]
        confidence[missing] = 0.0 if len(labelled) < 2 else _fill_confidence(points, labels, labelled, missing)
    return Assignment(torch.from_numpy(labels), torch.from_numpy(confidence.astype(np.float32)))


def _fill_confidence(points: np.ndarray, labels: np.ndarray, labelled: np.ndarray, missing: np.ndarray,
                     k: int = 8) -> np.ndarray:
    """Share of a filled splat's k nearest labelled splats that carry the label it was given."""
    k = min(k, len(labelled))
    _, idx = cKDTree(points[labelled]).query(points[missing], k)
    idx = idx.reshape(len(missing), k)
    return (labels[labelled[idx]] == labels[missing][:, None]).mean(1)


def boundary_splats(votes: LabelContributions, share: float = DEFAULT_BOUNDARY_SHARE) -> Tensor:
    """(N,) bool: splats whose second-largest label takes at least ``share`` of their votes."""
    if not 0 < share <= 0.5:
        raise ValueError(f"share must be in (0, 0.5], got {share}")
    w = votes.weights.detach().cpu().double()
    if w.shape[1] < 2:
        return torch.zeros(len(w), dtype=torch.bool)
    total = w.sum(1)
    second = w.topk(2, dim=1).values[:, 1]
    return (total > 0) & (second >= share * total)


def _truncated_moments(tau: Tensor) -> tuple[Tensor, ...]:
    """Mass, mean and standard deviation of the two parts of N(0, 1) cut at ``tau``: (x < tau) and (x > tau)."""
    normal = torch.distributions.Normal(torch.zeros((), dtype=tau.dtype), torch.ones((), dtype=tau.dtype))
    pdf, cdf = normal.log_prob(tau).exp(), normal.cdf(tau)
    lo_mass, hi_mass = cdf, 1 - cdf
    lo_mean, hi_mean = -pdf / lo_mass, pdf / hi_mass
    lo_var = 1 - tau * pdf / lo_mass - lo_mean ** 2
    hi_var = 1 + tau * pdf / hi_mass - hi_mean ** 2
    return lo_mass, lo_mean, lo_var.clamp_min(1e-12).sqrt(), hi_mass, hi_mean, hi_var.clamp_min(1e-12).sqrt()


def refine_boundaries(splats: Splats, votes: LabelContributions,
                      share: float = DEFAULT_BOUNDARY_SHARE) -> tuple[Splats, Tensor]:
    """Split each boundary splat (:func:`boundary_splats`) in two along the boundary (SAGD's decomposition).

    For a boundary splat with top labels A and B (votes w_A >= w_B): D = (where B's pixels lie) - (where A's lie),
    from ``votes.offsets`` (world space, at the splat's depth). The split axis is the splat's local axis a_j
    that reaches furthest along D (argmax_j |a_j . D| s_j), oriented towards B, and the cut is where the
    splat's mass divides as its votes do: at t = Phi^-1(w_A / (w_A + w_B)) s_j along it. Each part becomes the
    Gaussian with the part's mean and standard deviation along a_j (truncated-normal moments; the other axes
    unchanged) and the opacity that keeps the part's integral (opacity x mass x s_j / s_part, at most 0.999);
    colour and extras are the parent's.

    Returns:
        the splats, each boundary splat replaced by its A-side part and the B-side parts appended at the end,
        and (N',) int64 the index of each output splat's original.
    """
    if votes.offsets is None:
        raise ValueError("refine_boundaries needs votes gathered with contributions(..., boundary=True)")
    split = boundary_splats(votes, share).to(splats.device)
    idx = torch.nonzero(split).flatten()
    parent = torch.cat([torch.arange(len(splats), device=splats.device), idx])
    if len(idx) == 0:
        return splats, parent.cpu()
    w = votes.weights.to(splats.device, torch.float64)[idx]
    top = w.topk(2, dim=1)
    rows = torch.arange(len(idx), device=splats.device)
    a_col, b_col = top.indices[:, 0], top.indices[:, 1]
    offsets = votes.offsets.to(splats.device, torch.float64)[idx]
    direction = offsets[rows, b_col] / top.values[:, 1:2] - offsets[rows, a_col] / top.values[:, :1]
    sub = splats[idx]
    rot = sub.rotations.double()  # column j: local axis j
    scales = sub.scales.double()
    reach = torch.einsum("nij,ni->nj", rot, direction).abs() * scales
    no_direction = reach.amax(1) <= 0
    reach[no_direction] = scales[no_direction]
    axis_index = reach.argmax(1)
    axis = rot[rows, :, axis_index]
    axis = torch.where(((axis * direction).sum(1) < 0)[:, None], -axis, axis)  # towards B
    sigma = scales[rows, axis_index]
    f_a = (top.values[:, 0] / top.values.sum(1)).clamp(0.5, 0.95)
    tau = torch.special.ndtri(f_a)
    lo_mass, lo_mean, lo_std, hi_mass, hi_mean, hi_std = _truncated_moments(tau)
    opacity = sub.opacities.double()

    def part(mass: Tensor, mean: Tensor, std: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        means = sub.means.double() + axis * (mean * sigma)[:, None]
        log_scales = sub.log_scales.double().clone()
        log_scales[rows, axis_index] += torch.log(std)
        logits = torch.logit((opacity * mass / std).clamp(max=0.999))
        return means.to(splats.dtype), log_scales.to(splats.dtype), logits.to(splats.dtype)

    a_means, a_log_scales, a_logits = part(lo_mass, lo_mean, lo_std)
    b_means, b_log_scales, b_logits = part(hi_mass, hi_mean, hi_std)
    means, log_scales, logits = splats.means.clone(), splats.log_scales.clone(), splats.opacity_logits.clone()
    means[idx], log_scales[idx], logits[idx] = a_means, a_log_scales, a_logits
    first = splats.replace(means=means, log_scales=log_scales, opacity_logits=logits)
    second = sub.replace(means=b_means, log_scales=b_log_scales, opacity_logits=b_logits)
    return Splats.concat([first, second]), parent.cpu()


@dataclass(frozen=True)
class LiftResult:
    """What :func:`lift` did.

    Attributes:
        splats: the labelled splats (more than the input's with ``refine``: see :func:`refine_boundaries`).
        votes: the votes the labels were assigned from (of the output splats).
        parent: (N',) int64 the input splat each output splat is (or is half of).
        n_split: how many input splats were split in two.
    """

    splats: Splats
    votes: LabelContributions
    parent: Tensor
    n_split: int

    def counts(self) -> dict[int, int]:
        """Splats per label value (-1: unknown), ascending."""
        values, counts = np.unique(self.splats.extras["label"].cpu().numpy(), return_counts=True)
        return {int(v): int(c) for v, c in zip(values, counts, strict=True)}


def lift(
    splats: Splats,
    cameras: Sequence[Camera],
    label_maps: Sequence[Tensor | np.ndarray | None],
    ignore: int | None = None,
    background: int | None = 0,
    background_bias: float = DEFAULT_BACKGROUND_BIAS,
    min_contribution: float = DEFAULT_MIN_CONTRIBUTION,
    min_agreement: float = 0.0,
    knn: int = DEFAULT_KNN,
    knn_majority: float = DEFAULT_KNN_MAJORITY,
    unseen: str = "unknown",
    refine: bool = False,
    boundary_share: float = DEFAULT_BOUNDARY_SHARE,
    on_view: Callable[[int], None] | None = None,
) -> LiftResult:
    """Label every splat from 2D label maps of posed views (see :func:`assign_labels` for the rule).

    With ``refine``, boundary splats are first split (:func:`refine_boundaries`) and the views are walked a
    second time for the halves' votes, so each half can take its own side's label (``on_view`` then counts
    2 x len(cameras) views).

    Returns:
        :class:`LiftResult` whose splats carry ``extras["label"]`` (int32) and ``extras["label_confidence"]``
        (float32); everything else of the input is kept (extras included).
    """
    votes = contributions(splats, cameras, label_maps, ignore, boundary=refine, on_view=on_view)
    n_split = 0
    parent = torch.arange(len(splats))
    if refine:
        before = len(splats)
        splats, parent = refine_boundaries(splats, votes, boundary_share)
        n_split = len(splats) - before
        if n_split:
            def again(i: int) -> None:
                if on_view is not None:
                    on_view(len(cameras) + i)

            votes = contributions(splats, cameras, label_maps, ignore, on_view=again)
    result = assign_labels(votes, splats.means, background, background_bias, min_contribution, min_agreement, knn,
                           knn_majority, unseen)
    out = splats.with_extras(label=result.labels.to(torch.int32).to(splats.device),
                             label_confidence=result.confidence.to(splats.device))
    return LiftResult(out, votes, parent, n_split)
