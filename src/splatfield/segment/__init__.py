"""Segmentation: labels per splat. Today: k-means clustering of per-splat features and label agreement."""

from .agreement import adjusted_rand_index
from .features import cluster_features, standardise
from .kmeans import KMeansResult, kmeans

__all__ = ["KMeansResult", "adjusted_rand_index", "cluster_features", "kmeans", "standardise"]
