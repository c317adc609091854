"""Progressive pairwise merging of nearest neighbours, cheapest merge first (the merge tree that
:func:`splatfield.lod.decimate` cuts; also a way to build the level-of-detail tree).

Each generation takes every Gaussian's ``neighbours`` nearest centres (a k-d tree), prices each pair with
:func:`splatfield.lod.cost.merge_costs`, and merges disjoint pairs cheapest first, at most
``per_generation`` of the Gaussians in one generation; the parents join the next generation. splat-transform's
``--decimate`` works in generations too, but halves the scene in each (every Gaussian merges once, in groups
of up to four); taking only the cheapest quarter keeps the order close to a one-merge-at-a-time greedy: on
the validation scenes a quarter scores as well as a tenth, and half loses up to 21 dB (docs/LOD.md).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.spatial import cKDTree

from ..splats import Splats
from .cost import COLOUR_WEIGHT, REGULARISATION, greedy_pairs, merge_costs
from .moments import merge_groups, splats_arrays, spread_saturated
from .tree import MergeTree

PER_GENERATION = 0.25
NEIGHBOURS = 8
# How far a parent whose summed weight exceeds its surface grows (spread_saturated); chosen on the
# validation scenes (docs/LOD.md): 0 (the plain clamp) leaves cracks between opaque parents (up to 5 dB lost
# on the example scenes), 1 (all the weight kept) blurs them; a quarter and a half score alike on average,
# a quarter better on the deepest decimations.
SPREAD = 0.25


def merge_pairwise(splats: Splats, target: int = 1, mass: np.ndarray | None = None,
                   per_generation: float = PER_GENERATION, neighbours: int = NEIGHBOURS,
                   regularisation: float = REGULARISATION, colour_weight: float = COLOUR_WEIGHT,
                   spread: float = SPREAD, on_progress: Callable[[int, int], None] | None = None) -> MergeTree:
    """A :class:`~splatfield.lod.tree.MergeTree` whose roots are ``target`` Gaussians standing for ``splats``.

    Args:
        splats: N Gaussians (extras are not carried: merged nodes have no meaningful value for them).
        target: how many roots to stop at, in 1..N (1: one tree over the whole scene).
        mass: (N,) what each Gaussian contributes to the views (e.g. its significance); the cost's mass and the
            moment-matching shares. None: the merge weights o (s1 s2 + s1 s3 + s2 s3), the plain rule.
        per_generation: the most merges of one generation, as a fraction of its Gaussians.
        neighbours: merge candidates per Gaussian.
        spread: how far saturated parents grow (:func:`~splatfield.lod.moments.spread_saturated`) in the
            recorded nodes; the merging itself always continues from the plain moment-matched parents.
        on_progress: called with (merges done, merges to do) after each generation.
    """
    n = len(splats)
    if not (1 <= target <= n or n == target == 0):
        raise ValueError(f"target must be in 1..{n}, got {target}")
    if not 0 < per_generation <= 0.5:
        raise ValueError(f"per_generation must be in (0, 0.5], got {per_generation}")
    if neighbours < 1:
        raise ValueError(f"neighbours must be >= 1, got {neighbours}")
    a = splats_arrays(splats)
    weights = a["weights"]
    shares = weights if mass is None else np.asarray(mass, dtype=np.float64)
    if shares.shape != (n,) or not np.isfinite(shares).all() or (shares < 0).any():
        raise ValueError(f"mass must be {n} finite values >= 0")
    todo = n - target
    # the recorded tree: leaves now, parents appended per generation
    rec = {"means": [a["means"]], "rotations": [a["rotations"]], "scales": [a["scales"]],
           "opacities": [a["opacities"]], "sh": [a["sh"]], "weights": [weights],
           "children": [np.full((n, 2), -1, dtype=np.int64)]}
    # the generation's live Gaussians
    means, covs, sh, live_weights, live_shares = a["means"], a["covs"], a["sh"], weights, shares
    ids = np.arange(n)
    next_id = n
    while len(ids) > target:
        count = len(ids)
        k = min(neighbours, count - 1)
        _, nb = cKDTree(means).query(means, k + 1, workers=-1)
        ei = np.repeat(np.arange(count), k + 1)
        ej = nb.reshape(-1)
        ok = (ej < count) & (ej != ei)
        ei, ej = ei[ok], ej[ok]
        costs = merge_costs(means, covs, sh, live_shares, live_shares, ei, ej, regularisation, colour_weight)
        want = min(count - target, max(1, int(per_generation * count)))
        pa, pb = greedy_pairs(costs, ei, ej, count, want)
        g = len(pa)
        members = np.concatenate([pa, pb])
        group = np.tile(np.arange(g), 2)
        mu, cov, sh_p, w_p, rot, scales, opacity = merge_groups(means, covs, sh, live_shares, live_weights,
                                                                members, group, g)
        if spread > 0:
            scales_rec, opacity_rec = spread_saturated(scales, w_p, spread)
        else:
            scales_rec, opacity_rec = scales, opacity
        for key, value in (("means", mu), ("rotations", rot), ("scales", scales_rec), ("opacities", opacity_rec),
                           ("sh", sh_p), ("weights", w_p), ("children", np.stack([ids[pa], ids[pb]], 1))):
            rec[key].append(value)
        keep = np.ones(count, dtype=bool)
        keep[members] = False
        means = np.concatenate([means[keep], mu])
        covs = np.concatenate([covs[keep], cov])
        sh = np.concatenate([sh[keep], sh_p])
        live_weights = np.concatenate([live_weights[keep], w_p])
        live_shares = np.concatenate([live_shares[keep], live_shares[pa] + live_shares[pb]])
        ids = np.concatenate([ids[keep], np.arange(next_id, next_id + g)])
        next_id += g
        if on_progress is not None:
            on_progress(n - len(ids), todo)
    return MergeTree(**{key: np.concatenate(parts) for key, parts in rec.items()}, num_leaves=n)
