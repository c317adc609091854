"""View-dependent cuts of a merge tree: for a set of cameras and a target projected size tau (pixels), the
coarsest nodes that each look no larger than tau.

Convention:
    - A node's size is the diagonal of its subtree box (``bounds``: the 3-sigma boxes of every Gaussian below
      it); its projected size in a camera is f x size / d pixels, with f = max(fx, fy) and d the distance from
      the camera centre to the box (0 inside it: an infinite size). A parent's box contains its children's,
      so a parent is never smaller on screen than a child: the cut is well defined.
    - Top down from the roots, a node is replaced by its children while its largest projected size over the
      cameras exceeds tau; leaves always stay. tau = 0 gives the leaves, a tau above every root's size the
      roots.
    - With ``cull``, a node whose box lies wholly outside every camera's view frustum (or behind its near
      plane) is not refined: what no camera sees stays coarse.

The tree is read through a small interface (``roots``, ``children``, ``bounds``, ``gaussians(rows)``) that a
:class:`~splatfield.lod.tree.MergeTree` and a stored tree (:func:`splatfield.lod.store.open_tree`) share; a
cut reads only the rows of the nodes it visits.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np

from ..camera import Camera
from ..splats import Splats

NEAR = 0.2  # the renderer's near plane (view-space z), below which it culls


class Hierarchy(Protocol):
    """What a cut reads: root rows, (M, 2) children (-1 for leaves), (M, 6) subtree boxes and Gaussians."""

    @property
    def roots(self) -> np.ndarray: ...

    @property
    def children(self) -> np.ndarray: ...

    @property
    def bounds(self) -> np.ndarray: ...

    def gaussians(self, rows: np.ndarray) -> Splats: ...


def _box_distances(boxes: np.ndarray, centre: np.ndarray) -> np.ndarray:
    nearest = np.clip(centre[None, :], boxes[:, :3], boxes[:, 3:])
    return np.linalg.norm(nearest - centre[None, :], axis=1)


def _outside_frustum(boxes: np.ndarray, camera: Camera) -> np.ndarray:
    """(K,) whether each box lies wholly on the outer side of one of the frustum's five planes."""
    corners = np.stack([np.where(np.array([(c >> a) & 1 for a in range(3)], dtype=bool), boxes[:, 3:], boxes[:, :3])
                        for c in range(8)], 1)  # (K, 8, 3)
    cam = corners @ camera.rotation.T + camera.translation
    x, y, z = cam[..., 0], cam[..., 1], cam[..., 2]
    # pixel u = fx x / z + cx lies in [0, W] iff -cx z <= fx x <= (W - cx) z (for z > 0)
    planes = (
        z < NEAR,
        camera.fx * x < -camera.cx * z,
        camera.fx * x > (camera.width - camera.cx) * z,
        camera.fy * y < -camera.cy * z,
        camera.fy * y > (camera.height - camera.cy) * z,
    )
    return np.any(np.stack([p.all(1) for p in planes]), 0)


def projected_sizes(boxes: np.ndarray, cameras: Sequence[Camera], cull: bool = False) -> np.ndarray:
    """(K,) the largest projected size (pixels) over ``cameras`` of boxes (K, 6) (see the Convention); with
    ``cull``, 0 from a camera whose frustum misses the box."""
    boxes = np.asarray(boxes, dtype=np.float64)
    size = np.linalg.norm(boxes[:, 3:] - boxes[:, :3], axis=1)
    best = np.zeros(len(boxes))
    for cam in cameras:
        d = _box_distances(boxes, cam.center)
        with np.errstate(divide="ignore"):
            px = np.where(d > 0, max(cam.fx, cam.fy) * size / np.where(d > 0, d, 1.0), np.inf)
        if cull:
            px = np.where(_outside_frustum(boxes, cam), 0.0, px)
        best = np.maximum(best, px)
    return best


def view_cut(tree: Hierarchy, cameras: Sequence[Camera], tau: float, cull: bool = False) -> np.ndarray:
    """Rows (ascending) of the cut of ``tree`` for ``cameras`` at projected size ``tau`` pixels.

    Raises:
        ValueError: no cameras, or tau negative or NaN.
    """
    if not cameras:
        raise ValueError("a view-dependent cut needs at least one camera")
    if not tau >= 0:
        raise ValueError(f"tau (pixels) must be >= 0, got {tau}")
    frontier = np.asarray(tree.roots, dtype=np.int64)
    chosen = []
    while len(frontier):
        children = np.asarray(tree.children[frontier])
        inner = children[:, 0] >= 0
        refine = np.zeros(len(frontier), dtype=bool)
        if inner.any():
            refine[inner] = projected_sizes(np.asarray(tree.bounds[frontier[inner]]), cameras, cull) > tau
        chosen.append(frontier[~refine])
        frontier = np.sort(children[refine].reshape(-1))
    return np.sort(np.concatenate(chosen)) if chosen else np.zeros(0, dtype=np.int64)


def cut(tree: Hierarchy, cameras: Sequence[Camera], tau: float, cull: bool = False) -> Splats:
    """The Gaussians of :func:`view_cut`."""
    return tree.gaussians(view_cut(tree, cameras, tau, cull))
