"""Level of detail: merge trees over a scene (Hierarchical 3DGS's median-split tree, progressive pairwise
merging), decimation to an exact count, view-dependent cuts and a streamable file layout (docs/LOD.md)."""

from .build import build_tree
from .cuts import cut, projected_sizes, view_cut
from .decimate import decimate, significance, target_count
from .finetune import self_distill
from .kdtree import build_kd_tree
from .moments import gaussian_from_covariance, merge_groups, merge_weights, moment_match
from .pairwise import merge_pairwise
from .store import LodStore, open_tree, save_tree
from .tree import MergeTree

__all__ = [
    "LodStore", "MergeTree", "build_kd_tree", "build_tree", "cut", "decimate", "gaussian_from_covariance",
    "merge_groups", "merge_pairwise", "merge_weights", "moment_match", "open_tree", "projected_sizes", "save_tree",
    "self_distill", "significance", "target_count", "view_cut",
]
