"""Segmentation: labels per splat, lifted from 2D label maps (training-free) or clustered without masks.

``lift(splats, cameras, label_maps)`` votes with each Gaussian's alpha x T over the pixels of each label
(FlashSplat), with SAGD's multi-view agreement and boundary splitting as options, and writes
``extras["label"]``; ``cluster(splats, k, features)`` is k-means on SF-VAE latents, position, colour ...;
``render_labels(splats, camera)`` draws the label image of a labelled scene.
"""

from .agreement import adjusted_rand_index
from .cluster import (
    FEATURES,
    cluster,
    cluster_labels,
    connected_components,
    feature_blocks,
    feature_matrix,
    theta_features,
)
from .contributions import LabelContributions, contributions, resize_nearest
from .features import cluster_features, normalise_positions, standardise
from .kmeans import KMeansResult, kmeans
from .lift import UNKNOWN, Assignment, LiftResult, assign_labels, boundary_splats, lift, refine_boundaries
from .render_labels import render_labels

__all__ = [
    "FEATURES", "UNKNOWN", "Assignment", "KMeansResult", "LabelContributions", "LiftResult", "adjusted_rand_index",
    "assign_labels", "boundary_splats", "cluster", "cluster_features", "cluster_labels", "connected_components",
    "contributions", "feature_blocks", "feature_matrix", "kmeans", "lift", "normalise_positions", "refine_boundaries",
    "render_labels", "resize_nearest", "standardise", "theta_features",
]
