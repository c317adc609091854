"""The merge tree of Hierarchical 3DGS (Kerbl et al. 2024): a median-split k-d tree over the splat centres,
each parent the moment-matched Gaussian of its two children.

Top down, every box of two or more splats splits at the median of its centres along the box's longest axis
(one vectorised sort per level for all boxes of the level), down to single splats; bottom up, every parent
is moment-matched from its children (:mod:`splatfield.lod.moments`). The merged nodes are then put in
collapse order: a node can collapse once both its children are leaves or collapsed, and the cheapest such
node by :func:`splatfield.lod.cost.merge_costs` of its two children goes first.
"""

from __future__ import annotations

import heapq

import numpy as np

from ..splats import Splats
from .cost import COLOUR_WEIGHT, REGULARISATION, merge_costs
from .moments import merge_groups, splats_arrays, spread_saturated
from .pairwise import SPREAD
from .tree import MergeTree


def _median_splits(means: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """The k-d tree's shape: ``perm`` (N,) (the splats in leaf order), ``spans`` (T, 2) the [lo, hi) range of
    leaf positions under each of the T = 2N - 1 tree nodes (node 0 the root), and the node ids of each level."""
    n = len(means)
    perm = np.arange(n)
    spans = [np.array([[0, n]], dtype=np.int64)]
    levels = [np.array([0])]
    next_id = 1
    current = spans[0]
    while True:
        split = current[(current[:, 1] - current[:, 0]) >= 2]
        if len(split) == 0:
            break
        sizes = split[:, 1] - split[:, 0]
        label = np.repeat(np.arange(len(split)), sizes)
        positions = np.arange(sizes.sum()) + np.repeat(split[:, 0] - (np.cumsum(sizes) - sizes), sizes)
        pts = means[perm[positions]]
        lo = np.full((len(split), 3), np.inf)
        hi = np.full((len(split), 3), -np.inf)
        np.minimum.at(lo, label, pts)
        np.maximum.at(hi, label, pts)
        axis = np.argmax(hi - lo, axis=1)
        coord = pts[np.arange(len(pts)), axis[label]]
        perm[positions] = perm[positions][np.lexsort((coord, label))]
        mid = split[:, 0] + sizes // 2
        children = np.empty((2 * len(split), 2), dtype=np.int64)
        children[0::2] = np.stack([split[:, 0], mid], 1)
        children[1::2] = np.stack([mid, split[:, 1]], 1)
        ids = np.arange(next_id, next_id + len(children))
        next_id += len(children)
        spans.append(children)
        levels.append(ids)
        current = children
    return perm, np.concatenate(spans), levels


def build_kd_tree(splats: Splats, mass: np.ndarray | None = None, spread: float = SPREAD,
                  regularisation: float = REGULARISATION, colour_weight: float = COLOUR_WEIGHT) -> MergeTree:
    """The median-split merge tree over ``splats`` (one root), its merged nodes in collapse order.

    Args:
        splats: N >= 1 Gaussians (extras are not carried).
        mass: (N,) what each Gaussian contributes to the views, for the moment-matching shares and the
            collapse costs; None: the merge weights (the plain rule of Hierarchical 3DGS).
        spread: how far saturated parents grow in the recorded nodes (see ``merge_pairwise``).
    """
    n = len(splats)
    if n == 0:
        raise ValueError("cannot build a merge tree over an empty scene")
    a = splats_arrays(splats)
    shares_leaf = a["weights"] if mass is None else np.asarray(mass, dtype=np.float64)
    if shares_leaf.shape != (n,) or not np.isfinite(shares_leaf).all() or (shares_leaf < 0).any():
        raise ValueError(f"mass must be {n} finite values >= 0")
    perm, spans, levels = _median_splits(a["means"])
    t = len(spans)  # 2n - 1 nodes, top-down ids
    is_leaf = (spans[:, 1] - spans[:, 0]) == 1
    tree_children = np.full((t, 2), -1, dtype=np.int64)
    first_child = np.concatenate([[0], np.cumsum(~is_leaf)[:-1]]) * 2 + 1  # children ids follow level order
    tree_children[~is_leaf, 0] = first_child[~is_leaf]
    tree_children[~is_leaf, 1] = first_child[~is_leaf] + 1
    k = a["sh"].shape[1]
    means, covs = np.zeros((t, 3)), np.zeros((t, 3, 3))
    sh, weights, shares = np.zeros((t, k, 3)), np.zeros(t), np.zeros(t)
    rot, scales, opacity = np.zeros((t, 3, 3)), np.zeros((t, 3)), np.zeros(t)
    leaf_of = perm[spans[is_leaf, 0]]
    means[is_leaf], covs[is_leaf], sh[is_leaf] = a["means"][leaf_of], a["covs"][leaf_of], a["sh"][leaf_of]
    weights[is_leaf], shares[is_leaf] = a["weights"][leaf_of], shares_leaf[leaf_of]
    rot[is_leaf], scales[is_leaf], opacity[is_leaf] = a["rotations"][leaf_of], a["scales"][leaf_of], \
        a["opacities"][leaf_of]
    for ids in reversed(levels):  # bottom up: every child is ready before its parent
        inner = ids[~is_leaf[ids]]
        if len(inner) == 0:
            continue
        members = np.concatenate([tree_children[inner, 0], tree_children[inner, 1]])
        group = np.tile(np.arange(len(inner)), 2)
        mu, cov, sh_p, w_p, r, s, o = merge_groups(means, covs, sh, shares, weights, members, group, len(inner))
        means[inner], covs[inner], sh[inner], weights[inner], rot[inner] = mu, cov, sh_p, w_p, r
        shares[inner] = shares[tree_children[inner, 0]] + shares[tree_children[inner, 1]]
        scales[inner], opacity[inner] = spread_saturated(s, w_p, spread) if spread > 0 else (s, o)
    inner_ids = np.flatnonzero(~is_leaf)
    costs = np.zeros(t)
    costs[inner_ids] = merge_costs(means, covs, sh, shares, shares, tree_children[inner_ids, 0],
                                   tree_children[inner_ids, 1], regularisation, colour_weight)
    order = _collapse_order(tree_children, is_leaf, costs)
    row = np.empty(t, dtype=np.int64)
    row[np.flatnonzero(is_leaf)] = leaf_of
    row[order] = n + np.arange(len(order))
    nodes = np.concatenate([np.flatnonzero(is_leaf)[np.argsort(leaf_of)], order])  # top-down id of each row
    children = np.where(tree_children[nodes] >= 0, row[np.maximum(tree_children[nodes], 0)], -1)
    return MergeTree(means=means[nodes], rotations=rot[nodes], scales=scales[nodes], opacities=opacity[nodes],
                     sh=sh[nodes], weights=weights[nodes], children=children, num_leaves=n)


def _collapse_order(children: np.ndarray, is_leaf: np.ndarray, costs: np.ndarray) -> np.ndarray:
    """Merged nodes (top-down ids) cheapest-collapsible first; a node is collapsible once both children are."""
    t = len(children)
    parent = np.full(t, -1, dtype=np.int64)
    inner = np.flatnonzero(~is_leaf)
    parent[children[inner, 0]] = inner
    parent[children[inner, 1]] = inner
    pending = np.where(is_leaf, 0, 2)  # children not yet collapsed (leaves count as collapsed)
    np.subtract.at(pending, parent[is_leaf & (parent >= 0)], 1)
    heap = [(costs[i], i) for i in np.flatnonzero(~is_leaf & (pending == 0))]
    heapq.heapify(heap)
    order = []
    while heap:
        _, i = heapq.heappop(heap)
        order.append(i)
        p = parent[i]
        if p >= 0:
            pending[p] -= 1
            if pending[p] == 0:
                heapq.heappush(heap, (costs[p], p))
    return np.asarray(order, dtype=np.int64)
