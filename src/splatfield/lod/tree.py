"""``MergeTree``: a forest of binary merge trees over a scene, every node a Gaussian.

Convention:
    - Rows 0..N-1 are the leaves, the scene's splats in their order; rows N..M-1 are the merged nodes in
      *collapse order*: each after its two children, and such that collapsing the first k of them (replacing
      their children by them) gives the tree's best cut of N - k nodes. A cut of any count from the number of
      roots up to N is therefore one slice of that order (:meth:`MergeTree.frontier`).
    - ``children[i]`` = (left, right) rows, (-1, -1) for a leaf; ``parents[i]`` = the row that merged it, -1
      for a root.
    - ``bounds[i]`` = (min xyz, max xyz) of the axis-aligned box around the 3-sigma ellipsoids of every
      Gaussian in node i's subtree (its own included), so a parent's box contains its children's.
    - The node Gaussians are float64 arrays: means (M, 3), rotations (M, 3, 3) (column j the axis of scale j),
      scales (M, 3) (standard deviations), opacities (M,) in [0, 1) or [0, 1] for leaves, sh (M, K, 3), and
      ``weights`` (M,): the summed merge weights of the leaves below (see :mod:`splatfield.lod.moments`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch
from numba import njit

from ..splats import Splats
from .moments import to_splats

SIGMA_EXTENT = 3.0  # the box around a Gaussian: its 3-sigma ellipsoid, as the renderer culls


def gaussian_boxes(means: np.ndarray, rotations: np.ndarray, scales: np.ndarray) -> np.ndarray:
    """(N, 6) min / max corners of the axis-aligned boxes around 3-sigma ellipsoids."""
    half = SIGMA_EXTENT * np.sqrt(((rotations * scales[:, None, :]) ** 2).sum(-1))
    return np.concatenate([means - half, means + half], 1)


@njit(cache=True)
def _subtree_bounds(boxes, children, first_internal):  # pragma: no cover
    out = boxes.copy()
    for i in range(first_internal, len(children)):  # children come before parents
        for c in range(2):
            k = children[i, c]
            for a in range(3):
                out[i, a] = min(out[i, a], out[k, a])
                out[i, 3 + a] = max(out[i, 3 + a], out[k, 3 + a])
    return out


@dataclass(frozen=True, eq=False)
class MergeTree:
    """A forest of binary merge trees; see the module's Convention for every array's meaning."""

    means: np.ndarray
    rotations: np.ndarray
    scales: np.ndarray
    opacities: np.ndarray
    sh: np.ndarray
    weights: np.ndarray
    children: np.ndarray
    num_leaves: int
    bounds: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        m = len(self.means)
        if self.children.shape != (m, 2) or not 0 <= self.num_leaves <= m:
            raise ValueError(f"MergeTree: children {self.children.shape} and {self.num_leaves} leaves for {m} nodes")
        leaf = self.children[: self.num_leaves]
        inner = self.children[self.num_leaves:]
        rows = np.arange(self.num_leaves, m)[:, None]
        if (leaf != -1).any() or (inner < 0).any() or (inner >= rows).any():
            raise ValueError("MergeTree: leaves must come first and every merged node after its children")
        boxes = gaussian_boxes(self.means, self.rotations, self.scales)
        object.__setattr__(self, "bounds", _subtree_bounds(boxes, self.children.astype(np.int64), self.num_leaves))

    @property
    def num_nodes(self) -> int:
        return len(self.means)

    @property
    def sh_degree(self) -> int:
        return int(round(np.sqrt(self.sh.shape[1]))) - 1

    @property
    def parents(self) -> np.ndarray:
        """(M,) the row that merged each node, -1 for roots."""
        parents = np.full(self.num_nodes, -1, dtype=np.int64)
        inner = np.arange(self.num_leaves, self.num_nodes)
        parents[self.children[self.num_leaves:, 0]] = inner
        parents[self.children[self.num_leaves:, 1]] = inner
        return parents

    @property
    def roots(self) -> np.ndarray:
        """Rows of the nodes that nothing merged, ascending."""
        return np.flatnonzero(self.parents < 0)

    def frontier(self, count: int) -> np.ndarray:
        """Rows of the tree's cut of exactly ``count`` nodes (ascending): the leaves and the first
        N - ``count`` merged nodes, less every node one of those merged.

        Raises:
            ValueError: ``count`` outside [number of roots, N].
        """
        n_roots = self.num_nodes - 2 * (self.num_nodes - self.num_leaves)
        if not n_roots <= count <= self.num_leaves:
            raise ValueError(f"a cut of this tree has {n_roots}..{self.num_leaves} nodes, not {count}")
        end = self.num_leaves + (self.num_leaves - count)
        alive = np.zeros(self.num_nodes, dtype=bool)
        alive[:end] = True
        alive[self.children[self.num_leaves:end].reshape(-1)] = False
        return np.flatnonzero(alive)

    def splats(self, rows: np.ndarray | None = None, dtype: torch.dtype = torch.float32) -> Splats:
        """The Gaussians of ``rows`` (default all nodes) as Splats, in that order."""
        r = np.arange(self.num_nodes) if rows is None else np.asarray(rows, dtype=np.int64)
        return to_splats(self.means[r], self.rotations[r], self.scales[r], self.opacities[r], self.sh[r], dtype)

    def gaussians(self, rows: np.ndarray) -> Splats:
        """:meth:`splats` of ``rows``: the reading interface a view-dependent cut shares with a stored tree."""
        return self.splats(rows)
