"""Level of detail: merge trees over a scene (Hierarchical 3DGS's median-split tree, progressive pairwise
merging), decimation to an exact count, view-dependent cuts and a streamable file layout (docs/LOD.md)."""

from .decimate import decimate, significance, target_count
from .finetune import self_distill
from .kdtree import build_kd_tree
from .moments import gaussian_from_covariance, merge_groups, merge_weights, moment_match
from .pairwise import merge_pairwise
from .tree import MergeTree

__all__ = [
    "MergeTree", "build_kd_tree", "decimate", "gaussian_from_covariance", "merge_groups", "merge_pairwise",
    "merge_weights", "moment_match", "self_distill", "significance", "target_count",
]
