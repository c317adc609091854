"""``build_tree``: the level-of-detail merge tree over a whole scene, by either construction."""

from __future__ import annotations

from collections.abc import Callable

from ..splats import Splats
from .kdtree import build_kd_tree
from .pairwise import merge_pairwise
from .tree import MergeTree

TREE_METHODS = ("pairwise", "kd")


def build_tree(splats: Splats, method: str = "pairwise",
               on_progress: Callable[[int, int], None] | None = None) -> MergeTree:
    """One merge tree (a single root) over ``splats``, view-independent: the moment-matching shares and the
    merge costs use the plain merge weights o (s1 s2 + s1 s3 + s2 s3), since a tree for streaming serves
    cameras anywhere.

    Args:
        method: "pairwise" (progressive merging of nearest neighbours, cheapest first) or "kd" (Hierarchical
            3DGS's median-split tree).
        on_progress: called with (merges done, merges to do).

    Raises:
        ValueError: an unknown method or an empty scene.
    """
    if method not in TREE_METHODS:
        raise ValueError(f"unknown tree method {method!r}; choose one of {', '.join(TREE_METHODS)}")
    if len(splats) == 0:
        raise ValueError("cannot build a merge tree over an empty scene")
    splats = splats.validate().detach().to("cpu").without_extras()
    if method == "pairwise":
        return merge_pairwise(splats, target=1, on_progress=on_progress)
    tree = build_kd_tree(splats)
    if on_progress is not None:
        on_progress(len(splats) - 1, len(splats) - 1)
    return tree
