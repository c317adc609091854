"""Where fitting starts: the normalised world frame, and the first Gaussians (from sparse points, or sampled in the
cameras' visual hull).

Convention:
    - Fitting runs in a normalised frame, x_n = (x - centre) / scale, with the camera centres' mean at the
      origin and the farthest camera at distance 1 (3DGS's camera "radius"), so that learning rates and the
      renderer's near plane (z = 0.2) mean the same for every capture. Only a translation and a uniform
      scale: rotations and SH colours are unchanged; :meth:`WorldFrame.splats_to_world` maps back.
    - The first Gaussians are isotropic (identity rotation), their size the mean distance to the three
      nearest neighbours times ``scale_factor``, their colour the SH DC of the point's colour.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from ..camera import Camera
from ..render.projection import NEAR_PLANE
from ..sh import rgb_to_sh
from ..splats import Splats
from .images import ViewImages, silhouette


@dataclass(frozen=True)
class WorldFrame:
    """The similarity x_n = (x - centre) / scale between the dataset's world frame and the fitting frame."""

    centre: np.ndarray
    scale: float

    @classmethod
    def of_cameras(cls, cameras: Sequence[Camera]) -> WorldFrame:
        centres = np.stack([c.center for c in cameras])
        centre = centres.mean(0)
        radius = float(np.linalg.norm(centres - centre, axis=1).max())
        return cls(centre, radius if radius > 1e-12 else 1.0)

    def camera(self, cam: Camera) -> Camera:
        """``cam`` in the fitting frame: x_cam / scale = R x_n + (R centre + t) / scale (images unchanged)."""
        w2c = cam.world_to_camera.copy()
        w2c[:3, 3] = (cam.rotation @ self.centre + cam.translation) / self.scale
        return Camera(cam.fx, cam.fy, cam.cx, cam.cy, cam.width, cam.height, w2c, cam.name)

    def points(self, xyz: np.ndarray) -> np.ndarray:
        return (np.asarray(xyz, dtype=np.float64) - self.centre) / self.scale

    def splats_from_world(self, splats: Splats) -> Splats:
        centre = torch.as_tensor(self.centre, dtype=splats.dtype, device=splats.device)
        return splats.replace(means=(splats.means - centre) / self.scale,
                              log_scales=splats.log_scales - math.log(self.scale))

    def splats_to_world(self, splats: Splats) -> Splats:
        means = splats.means * self.scale + torch.as_tensor(self.centre, dtype=splats.dtype, device=splats.device)
        return splats.replace(means=means, log_scales=splats.log_scales + math.log(self.scale))


def knn_log_scales(means: np.ndarray, k: int = 3) -> np.ndarray:
    """(N,) log of each point's mean distance to its ``k`` nearest other points (a tiny floor for duplicates)."""
    from scipy.spatial import cKDTree

    n = len(means)
    if n < 2:
        return np.zeros(n)
    k = min(k, n - 1)
    dist, _ = cKDTree(means).query(means, k=k + 1)
    mean = dist[:, 1:].mean(1)
    floor = max(float(np.median(mean)) * 1e-3, 1e-9)
    return np.log(np.maximum(mean, floor))


def look_at_centre(cameras: Sequence[Camera]) -> np.ndarray:
    """The point nearest every camera's optical axis in the least-squares sense, pulled slightly towards a
    point one unit in front of the cameras so that parallel axes (a forward-facing capture) stay defined."""
    a = np.zeros((3, 3))
    b = np.zeros(3)
    fronts = []
    for c in cameras:
        d = c.rotation[2]  # the optical axis in world coordinates
        p = np.eye(3) - np.outer(d, d)
        a += p
        b += p @ c.center
        fronts.append(c.center + d)
    ridge = 1e-3 * np.trace(a) / 3
    return np.linalg.solve(a + ridge * np.eye(3), b + ridge * np.mean(fronts, 0))


def _project(cam: Camera, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixel column, row (int) and whether each point is in front of the near plane and inside the image."""
    x = pts @ cam.rotation.T + cam.translation
    z = x[:, 2]
    safe = np.where(z > NEAR_PLANE, z, 1.0)
    u = np.floor(cam.fx * x[:, 0] / safe + cam.cx).astype(np.int64)
    v = np.floor(cam.fy * x[:, 1] / safe + cam.cy).astype(np.int64)
    inside = (z > NEAR_PLANE) & (u >= 0) & (u < cam.width) & (v >= 0) & (v < cam.height)
    return np.clip(u, 0, cam.width - 1), np.clip(v, 0, cam.height - 1), inside


def _carve(pts: np.ndarray, cameras: Sequence[Camera], masks: Sequence[np.ndarray] | None) -> np.ndarray:
    """(N,) bool: the points of the visual hull. With silhouettes, a point must be inside at least half of
    the views and on the foreground of all but a tenth of those it is inside (bad masks are forgiven); without,
    it must be inside at least half of the view frustums."""
    inside_count = np.zeros(len(pts), np.int64)
    fg_count = np.zeros(len(pts), np.int64)
    for k, cam in enumerate(cameras):
        u, v, inside = _project(cam, pts)
        inside_count += inside
        if masks is not None:
            fg_count += inside & masks[k][v, u]
    keep = inside_count >= max(1, math.ceil(0.5 * len(cameras)))
    if masks is not None:
        keep &= fg_count >= inside_count - np.floor(0.1 * inside_count)
    return keep


def _grid(lo: np.ndarray, hi: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Centres of an n^3 grid over the box [lo, hi], and the cell size."""
    cell = (hi - lo) / n
    axes = [lo[d] + (np.arange(n) + 0.5) * cell[d] for d in range(3)]
    g = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    return g, cell


def visual_hull_points(cameras: Sequence[Camera], n: int, generator: torch.Generator,
                       masks: Sequence[np.ndarray] | None = None, resolution: int = 64,
                       box: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """``n`` points sampled uniformly in the visual hull of ``cameras`` (see :func:`_carve`), carved twice: over
    ``box`` (default: a box of the cameras' size about the point they look at), then finer over the box of what
    survived.

    Args:
        cameras: views in the fitting frame.
        masks: per view an (H, W) bool foreground at the camera's resolution, or None (frustums only).
        box: (lo, hi) corners of the region to sample.
    """
    if box is None:
        centres = np.stack([c.center for c in cameras])
        centre = look_at_centre(cameras)
        half = max(float(np.linalg.norm(centres - centre, axis=1).max()), 1e-6)
        lo, hi = centre - half, centre + half
    else:
        lo, hi = (np.asarray(v, dtype=np.float64) for v in box)
    kept = np.zeros((0, 3))
    for _ in range(2):
        pts, cell = _grid(lo, hi, resolution)
        keep = _carve(pts, cameras, masks)
        if not keep.any():
            break
        kept, kept_cell = pts[keep], cell
        lo, hi = kept.min(0) - cell, kept.max(0) + cell
    if len(kept) == 0:  # nothing is seen by half of the views: sample the whole box
        kept, kept_cell = _grid(lo, hi, 8)
    pick = torch.randint(len(kept), (n,), generator=generator).numpy()
    jitter = torch.rand(n, 3, generator=generator, dtype=torch.float64).numpy() - 0.5
    return kept[pick] + jitter * kept_cell


def points_box(xyz: np.ndarray, quantile: float = 0.02, pad: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """The robust bounds of sparse points (``quantile`` .. 1 - ``quantile`` per axis), grown by ``pad`` of their
    size on every side: where SfM found the scene, without its stray points."""
    lo, hi = np.quantile(xyz, quantile, axis=0), np.quantile(xyz, 1 - quantile, axis=0)
    grow = pad * np.maximum(hi - lo, 1e-9)
    return lo - grow, hi + grow


def shell_points(cameras: Sequence[Camera], n: int, radius: float, generator: torch.Generator) -> np.ndarray:
    """(<= n, 3) points on the sphere of ``radius`` about the origin that at least one camera sees: a start for
    the far background (walls, sky) that sparse points rarely reach. Directions are uniform; up to 8 n are
    drawn and the first n seen are kept."""
    dirs = torch.randn(8 * n, 3, generator=generator, dtype=torch.float64).numpy()
    pts = radius * dirs / np.maximum(np.linalg.norm(dirs, axis=1, keepdims=True), 1e-12)
    seen = np.zeros(len(pts), dtype=bool)
    for cam in cameras:
        seen |= _project(cam, pts)[2]
    return pts[seen][:n]


def photo_colours(pts: np.ndarray, images: ViewImages, views: Sequence[int], cameras: Sequence[Camera],
                  background: Sequence[float]) -> np.ndarray:
    """(N, 3) mean colour of the photos where each point projects (no occlusion test): a start for the
    colours of points that have none. Points seen by no view get grey."""
    total = np.zeros((len(pts), 3))
    count = np.zeros(len(pts))
    for i, cam in zip(views, cameras, strict=True):
        img = images.target(i, background, 0).numpy()
        u, v, inside = _project(cam, pts)
        total += np.where(inside[:, None], img[v, u], 0.0)
        count += inside
    return np.where(count[:, None] > 0, total / np.maximum(count, 1)[:, None], 0.5)


def silhouette_masks(images: ViewImages, views: Sequence[int], background: Sequence[float],
                     dilation: int = 2) -> list[np.ndarray]:
    """Per view the foreground (:func:`~splatfield.fit.images.silhouette`) grown by ``dilation`` pixels, so
    that carving keeps thin parts and edges."""
    out = []
    for i in views:
        m = silhouette(images, i, background).float()[None, None]
        if dilation > 0:
            m = F.max_pool2d(m, 2 * dilation + 1, stride=1, padding=dilation)
        out.append(m[0, 0].numpy() > 0.5)
    return out


def initial_splats(means: np.ndarray, colours: np.ndarray, sh_degree: int, opacity: float,
                   scale_factor: float) -> dict[str, Tensor]:
    """The fitting parameters of isotropic Gaussians at ``means`` (float32 tensors, see the module docstring).

    Args:
        colours: (N, 3) in [0, 1].
    """
    n = len(means)
    log_scale = knn_log_scales(means) + math.log(scale_factor)
    sh_rest = torch.zeros(n, (sh_degree + 1) ** 2 - 1, 3)
    quats = torch.zeros(n, 4)
    quats[:, 0] = 1
    return {
        "means": torch.as_tensor(means, dtype=torch.float32),
        "quats": quats,
        "log_scales": torch.as_tensor(np.repeat(log_scale[:, None], 3, 1), dtype=torch.float32),
        "opacity_logits": torch.full((n,), math.log(opacity / (1 - opacity))),
        "sh_dc": rgb_to_sh(torch.as_tensor(colours, dtype=torch.float32).clamp(0, 1))[:, None],
        "sh_rest": sh_rest,
    }
