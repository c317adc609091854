"""Small known scenes and their datasets for the fitting tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from splatfield import Splats
from splatfield.example import example_scene
from splatfield.fit.synthetic import ring_cameras, sparse_points, write_dataset
from splatfield.sh import rgb_to_sh


def two_splats() -> Splats:
    """Two coloured anisotropic Gaussians about the origin (SH degree 0)."""
    return Splats(means=torch.tensor([[-0.3, 0.0, 0.0], [0.35, 0.1, 0.05]]),
                  quats=torch.tensor([[1.0, 0, 0, 0], [0.9, 0.3, 0.1, 0.0]]),
                  log_scales=torch.tensor([[-1.6, -1.9, -2.2], [-2.0, -1.5, -1.8]]),
                  opacity_logits=torch.tensor([2.0, 1.0]),
                  sh=rgb_to_sh(torch.tensor([[0.9, 0.3, 0.2], [0.2, 0.5, 0.9]]))[:, None])


def two_splat_dataset(folder: Path, layout: str = "colmap-text") -> tuple[Splats, Path]:
    """``two_splats`` photographed by 10 cameras (64x48), with sparse points a little off the true centres."""
    truth = two_splats()
    cams = ring_cameras(truth, 10, 64, 48, elevations=(10.0, 35.0))
    points = (truth.means.numpy() + np.array([[0.03, -0.02, 0.02], [-0.02, 0.03, 0.01]]),
              np.full((2, 3), 128, np.uint8))
    return truth, write_dataset(truth, cams, folder, layout, points=points if layout.startswith("colmap") else None)


def small_scene(n: int = 3000, seed: int = 0) -> Splats:
    """A random subset of the example scene (SH degree 1)."""
    scene = example_scene(1, seed=seed)
    g = torch.Generator().manual_seed(seed)
    return scene[torch.randperm(len(scene), generator=g)[:n]]


def small_dataset(folder: Path, layout: str = "colmap", views: int = 9, width: int = 48, height: int = 36,
                  alpha: bool = False) -> tuple[Splats, Path]:
    scene = small_scene()
    cams = ring_cameras(scene, views, width, height)
    points = sparse_points(scene, 200, 0.01) if layout.startswith("colmap") else None
    return scene, write_dataset(scene, cams, folder, layout, points=points, alpha=alpha)
