"""Mask-free segmentation: k-means on per-splat features (SF-VAE latents, position, colour, ...) and the split
of labels into parts connected in 3D.

Convention:
    - Every feature block is brought to total variance 1 before it is weighted and concatenated: the columns
      of a descriptive block (latent, colour, opacity, scale, theta) are standardised (zero mean, unit
      variance) and divided by sqrt(columns that vary); the position block is centred and divided by one overall scale
      (the scene keeps its shape). A block's weight w then gives it total variance w^2, so with weights 1
      every block counts as much as any other however many columns it has.
    - Labels are int64 in [0, k) (cluster) or [0, parts) (components, largest part first).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
import torch
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components as _graph_components
from scipy.spatial import cKDTree
from torch import Tensor

from ..splats import Splats
from .features import cluster_features, normalise_positions, standardise
from .kmeans import kmeans

FEATURES = ("latent", "position", "colour", "opacity", "scale", "theta")
MIN_PART_SHARE = 0.005  # connected parts smaller than this share of their label's splats join a larger part
LOGIT_CLAMP = 20.0  # opacity logits of +-inf (opacity exactly 1 / 0) are clamped here where features need finite


def theta_features(splats: Splats, hemisphere: bool = True) -> Tensor:
    """(N, 8 + 3K) raw parameters without position: quaternion (normalised), log-scales, opacity logit
    (clamped to +-20), SH flattened. ``hemisphere`` flips quaternions to w >= 0 (q and -q are one rotation;
    the only canonicalisation applied: scales are not sorted)."""
    q = torch.nn.functional.normalize(splats.quats.double(), dim=-1)
    if hemisphere:
        q = torch.where(q[:, :1] < 0, -q, q)
    return torch.cat([q, splats.log_scales.double(),
                      splats.opacity_logits.double().clamp(-LOGIT_CLAMP, LOGIT_CLAMP)[:, None],
                      splats.sh.double().reshape(len(splats), -1)], -1)


def default_codec_name(splats: Splats) -> str:
    """The shipped SF-VAE that sees all of these splats' colour: ``sfvae-sh0`` for SH degree 0, else ``sfvae-sh3``."""
    return "sfvae-sh0" if splats.sh_degree == 0 else "sfvae-sh3"


def feature_blocks(splats: Splats, features: Sequence[str], codec: object | None = None) -> dict[str, Tensor]:
    """The named per-splat feature blocks, (N, F_b) float64 each.

    ``latent``: the SF-VAE's latent z (``codec``: a :class:`~splatfield.vae.VAECodec`, a shipped model name or
    a model file; default :func:`default_codec_name`); ``position``: the centres; ``colour``: the DC colour;
    ``opacity``: the opacity logit (clamped to +-20); ``scale``: the log-scales, sorted (the axes' order is
    arbitrary); ``theta``: :func:`theta_features`.
    """
    unknown = [f for f in features if f not in FEATURES]
    if unknown or not features:
        raise ValueError(f"unknown feature(s) {', '.join(map(repr, unknown)) or '(none given)'}; choose from "
                         f"{', '.join(FEATURES)}")
    cpu = splats.detach().to("cpu")
    blocks: dict[str, Tensor] = {}
    for name in dict.fromkeys(features):
        if name == "latent":
            from ..vae.codec import VAECodec, load

            model = codec if isinstance(codec, VAECodec) else load(codec or default_codec_name(cpu))
            blocks[name] = model.encode(cpu).z.double()
        elif name == "position":
            blocks[name] = cpu.means.double()
        elif name == "colour":
            blocks[name] = cpu.colors.double()
        elif name == "opacity":
            blocks[name] = cpu.opacity_logits.double().clamp(-LOGIT_CLAMP, LOGIT_CLAMP)[:, None]
        elif name == "scale":
            blocks[name] = cpu.log_scales.double().sort(-1).values
        else:
            blocks[name] = theta_features(cpu)
    return blocks


def feature_matrix(blocks: Mapping[str, Tensor], weights: Mapping[str, float] | None = None) -> Tensor:
    """(N, sum F_b) float64: the blocks at total variance ``weights[name]^2`` each (default 1; see the module
    docstring). ``position`` is scaled as one block (its shape kept), every other block per column."""
    weights = dict(weights or {})
    bad = [n for n in weights if n not in blocks]
    if bad:
        raise ValueError(f"weights for feature(s) {', '.join(bad)} that are not clustered on ({', '.join(blocks)})")
    parts = []
    for name, block in blocks.items():
        w = float(weights.get(name, 1.0))
        if not w >= 0:
            raise ValueError(f"feature weight of {name!r} must be >= 0, got {w}")
        if name == "position":
            part = normalise_positions(block)
        else:
            varying = int((block.double().std(0, unbiased=False) > 1e-12).sum())  # constant columns carry nothing
            part = standardise(block) / math.sqrt(max(varying, 1))
        parts.append(part * w)
    return torch.cat(parts, -1)


def cluster_labels(features: Tensor, k: int, seed: int = 0, positions: Tensor | None = None,
                   position_weight: float = 1.0) -> Tensor:
    """(N,) int64 k-means labels of standardised ``features``, optionally with ``positions`` appended at
    ``position_weight`` (:func:`~splatfield.segment.features.cluster_features`): the latent-space study's
    clustering."""
    return kmeans(cluster_features(features, positions, position_weight), k, seed).labels


def cluster(
    splats: Splats,
    k: int,
    features: Sequence[str] = ("latent", "position"),
    weights: Mapping[str, float] | None = None,
    codec: object | None = None,
    seed: int = 0,
) -> Tensor:
    """(N,) int64 labels in [0, k): k-means (k-means++ starts, best of 3) on the weighted feature blocks.

    Args:
        features: any of :data:`FEATURES`; see :func:`feature_blocks`.
        weights: per-block weights (default 1 each; see :func:`feature_matrix`).
        codec: the SF-VAE for ``latent`` (see :func:`feature_blocks`).
    """
    if isinstance(k, bool) or not isinstance(k, int) or not 1 <= k <= len(splats):
        raise ValueError(f"k must be an int in [1, {len(splats)}] (the number of splats), got {k!r}")
    x = feature_matrix(feature_blocks(splats, features, codec), weights)
    return kmeans(x, k, seed).labels.to(splats.device)


def connected_components(
    points: Splats | Tensor | np.ndarray,
    labels: Tensor | np.ndarray | None = None,
    neighbours: int = 8,
    radius: float | None = None,
    min_size: int | None = None,
) -> Tensor:
    """Split each label's splats into the parts that are connected in 3D; (N,) int64 part ids, largest first.

    Two splats are linked when they share a label and one is among the other's ``neighbours`` nearest splats
    of that label, no further than ``radius`` apart (default: 4 x the median distance from a splat to its
    nearest neighbour over the whole scene). Parts of fewer than ``min_size`` splats (default: 0.5% of the
    label's splats, at least 2) join the part of the nearest splat in a larger part of the same label (where the
    label has one): stray floaters do not become objects of their own.

    Args:
        points: Splats (their means) or (N, 3) centres.
        labels: (N,) integer labels to split (default: one label for all).
    """
    pts = points.means if isinstance(points, Splats) else points
    pts = np.asarray(pts.detach().cpu().double().numpy() if isinstance(pts, Tensor) else pts, dtype=np.float64)
    n = len(pts)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must be (N, 3), got {pts.shape}")
    lab = np.zeros(n, np.int64) if labels is None else np.asarray(
        labels.cpu().numpy() if isinstance(labels, Tensor) else labels).astype(np.int64)
    if lab.shape != (n,):
        raise ValueError(f"labels must have shape ({n},), got {lab.shape}")
    if neighbours < 1 or (min_size is not None and min_size < 1):
        raise ValueError(f"neighbours and min_size must be >= 1, got {neighbours} and {min_size}")
    if n == 0:
        return torch.zeros(0, dtype=torch.int64)
    if radius is None:
        if n < 2:
            radius = 1.0
        else:
            d, _ = cKDTree(pts).query(pts, 2)
            radius = 4.0 * float(np.median(d[:, 1]))
    if not radius >= 0:
        raise ValueError(f"radius must be >= 0, got {radius}")
    part = np.empty(n, np.int64)
    next_id = 0
    for value in np.unique(lab):
        idx = np.flatnonzero(lab == value)
        comp = _split(pts[idx], neighbours, radius)
        sizes = np.bincount(comp)
        big = sizes >= (max(2, math.ceil(MIN_PART_SHARE * len(idx))) if min_size is None else min_size)
        if big.any() and not big.all():
            small = np.flatnonzero(~big[comp])
            anchor = np.flatnonzero(big[comp])
            _, near = cKDTree(pts[idx[anchor]]).query(pts[idx[small]], 1)
            comp[small] = comp[anchor[near]]
        _, comp = np.unique(comp, return_inverse=True)
        part[idx] = comp + next_id
        next_id += int(comp.max()) + 1
    # renumber: largest part first (ties by first splat), so ids do not depend on the label values
    sizes = np.bincount(part)
    first = np.full(len(sizes), n, np.int64)
    np.minimum.at(first, part, np.arange(n))
    rank = np.lexsort((first, -sizes))
    new = np.empty(len(sizes), np.int64)
    new[rank] = np.arange(len(sizes))
    return torch.from_numpy(new[part])


def _split(pts: np.ndarray, neighbours: int, radius: float) -> np.ndarray:
    """Connected components of the symmetric k-nearest-neighbour graph with edges no longer than ``radius``."""
    n = len(pts)
    k = min(neighbours, n - 1)
    if k < 1:
        return np.zeros(n, np.int64)
    d, j = cKDTree(pts).query(pts, k + 1, distance_upper_bound=radius * (1 + 1e-12))
    keep = np.isfinite(d[:, 1:])
    rows = np.repeat(np.arange(n), k)[keep.ravel()]
    cols = j[:, 1:][keep]
    graph = coo_matrix((np.ones(len(rows), np.int8), (rows, cols)), shape=(n, n))
    _, comp = _graph_components(graph, directed=False)
    return comp.astype(np.int64)
