"""Datasets of renders of a known scene, written in each layout :func:`~splatfield.fit.load_dataset` reads: the
validation data of fitting (ground truth known, every loader exercised end to end)."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from ..camera import Camera
from ..imageio import save_image
from ..io.colmap import write_colmap_cameras, write_colmap_points
from ..io.middlebury import write_middlebury_par
from ..io.nerf import write_transforms_json
from ..orbit import orbit_cameras
from ..render import render
from ..sh import sh_to_rgb
from ..splats import Splats

LAYOUTS = ("colmap", "colmap-text", "transforms", "middlebury")


def ring_cameras(splats: Splats, n: int, width: int, height: int, elevations: Sequence[float] = (15.0, 40.0),
                 fov_y_degrees: float = 45.0) -> list[Camera]:
    """``n`` cameras around the scene, spread over rings at ``elevations`` (degrees), named ``view_000.png``..."""
    per_ring = [n // len(elevations) + (k < n % len(elevations)) for k in range(len(elevations))]
    cams: list[Camera] = []
    for k, (count, elevation) in enumerate(zip(per_ring, elevations, strict=True)):
        if count:
            cams += orbit_cameras(splats, count, width, height, fov_y_degrees=fov_y_degrees,
                                  elevation_degrees=elevation, azimuth_degrees=180.0 * k / count)
    return [Camera(c.fx, c.fy, c.cx, c.cy, c.width, c.height, c.world_to_camera, f"view_{i:03d}.png")
            for i, c in enumerate(cams)]


def sparse_points(splats: Splats, n: int, noise: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(n, 3) "structure from motion" points: centres of splats drawn in proportion to their opacity (SfM finds
    what is seen), moved by Gaussian noise of ``noise`` times the scene's size, with their DC colours as uint8."""
    g = torch.Generator().manual_seed(seed)
    pick = torch.multinomial(splats.opacities.double().clamp_min(1e-6), n, replacement=True, generator=g)
    means = splats.means[pick].double()
    size = float((means.amax(0) - means.amin(0)).norm())
    xyz = means + torch.randn(means.shape, generator=g, dtype=torch.float64) * noise * size
    rgb = (sh_to_rgb(splats.sh[pick, 0]).clamp(0, 1) * 255).round().to(torch.uint8)
    return xyz.numpy(), rgb.numpy()


def write_dataset(splats: Splats, cameras: Sequence[Camera], folder: str | os.PathLike, layout: str = "colmap",
                  points: tuple[np.ndarray, np.ndarray] | None = None, background: Sequence[float] = (0, 0, 0),
                  alpha: bool = False) -> Path:
    """Render ``splats`` from ``cameras`` into ``folder`` as a dataset of ``layout``; returns the path to load.

    Args:
        layout: "colmap" (binary model in ``sparse/0``, images in ``images/``), "colmap-text" (the same as
            text), "transforms" (``transforms.json`` beside the images) or "middlebury" (``scene_par.txt``).
        points: sparse points (COLMAP layouts only), e.g. from :func:`sparse_points`.
        alpha: write RGBA photos (the render's alpha), composited by the reader over its background.
    """
    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {', '.join(LAYOUTS)}, got {layout!r}")
    folder = Path(folder)
    image_dir = folder / "images" if layout.startswith("colmap") else folder
    image_dir.mkdir(parents=True, exist_ok=True)
    for cam in cameras:
        with torch.no_grad():
            out = render(splats, cam, background=tuple(float(v) for v in background))
        rgb = out.rgb.clamp(0, 1)
        if alpha:  # straight (not premultiplied) colour, as PNG stores it
            a = out.alpha.clamp(0, 1)[..., None]
            rgb = torch.cat([torch.where(a > 0, (out.rgb - (1 - a) * torch.tensor(background)) / a.clamp_min(1e-6),
                                         0.0).clamp(0, 1), a], -1)
        save_image(rgb, image_dir / cam.name)
    if layout.startswith("colmap"):
        model = folder / "sparse" / "0"
        model.mkdir(parents=True, exist_ok=True)
        binary = layout == "colmap"
        write_colmap_cameras(cameras, model, binary=binary)
        if points is not None:
            write_colmap_points(*points, model, binary=binary)
        return folder
    if layout == "transforms":
        write_transforms_json(cameras, folder / "transforms.json")
        return folder / "transforms.json"
    write_middlebury_par(cameras, folder / "scene_par.txt")
    return folder
