"""Selections drawn on a view: a rectangle, a polygon or a pixel mask in a camera's image.

Convention:
    - Image coordinates are the renderer's (:mod:`splatfield.render`): u to the right, v down, in pixels from
      the image's top-left corner; pixel (i, j) covers [i, i + 1) x [j, j + 1), its centre at (i + 0.5, j + 0.5).
      A mask is (H, W) bool, indexed [v, u].
    - By centre (default): a splat is selected when its projected centre falls in the region and the view
      does not cull it (behind the near plane z <= 0.2, or outside the image's tiles). Rectangles are
      half-open, [u0, u1) x [v0, v1); polygons use the even-odd rule on the exact centre; a mask is read at
      the pixel holding the centre.
    - By footprint (``footprint=True``): selected when the renderer would draw the splat (alpha >= 1/255) on
      at least one pixel of the region; a rectangle or polygon covers the pixels whose centres it contains.
    - ``min_transmittance``: keep only the visible surface, the splats whose centre pixel sees them with
      transmittance above the threshold (:func:`~splatfield.render.centre_transmittance`); None selects
      through the whole depth.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import Tensor

from ..camera import Camera
from ..render import centre_transmittance, footprint_hits, project_gaussians
from ..splats import Splats


def _projected_centres(splats: Splats, camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2) float64 pixel coordinates of the centres and (N,) bool: not culled by the view."""
    with torch.no_grad():
        proj = project_gaussians(splats.detach().to("cpu"), camera, sh_degree=0)
    return proj.means2d.numpy(), proj.radii.numpy() > 0


def _finish(splats: Splats, camera: Camera, mask: np.ndarray, min_transmittance: float | None) -> Tensor:
    out = torch.from_numpy(np.ascontiguousarray(mask)).to(splats.device)
    if min_transmittance is not None:
        if not 0 <= min_transmittance < 1:
            raise ValueError(f"min_transmittance must be in [0, 1), got {min_transmittance!r}")
        out &= centre_transmittance(splats, camera) > min_transmittance
    return out


def _polygon_contains(vertices: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(P,) bool: even-odd rule for ``points`` (P, 2) in the polygon ``vertices`` (M, 2)."""
    inside = np.zeros(len(points), dtype=bool)
    u, v = points[:, 0], points[:, 1]
    for (ua, va), (ub, vb) in zip(vertices, np.roll(vertices, -1, axis=0), strict=True):
        crosses = (va > v) != (vb > v)
        with np.errstate(divide="ignore", invalid="ignore"):
            u_cross = ua + (v - va) * (ub - ua) / (vb - va)
        inside ^= crosses & (u < u_cross)
    return inside


def _pixel_centres(camera: Camera) -> np.ndarray:
    """(H * W, 2) pixel centres, row-major."""
    vv, uu = np.mgrid[0:camera.height, 0:camera.width]
    return np.stack([uu.ravel() + 0.5, vv.ravel() + 0.5], axis=1)


def in_image_mask(splats: Splats, camera: Camera, mask: Tensor | np.ndarray, footprint: bool = False,
                  min_transmittance: float | None = None) -> Tensor:
    """Splats selected by the (H, W) bool ``mask`` drawn on ``camera``'s image (see the module's convention)."""
    pixels = np.asarray(mask.cpu().numpy() if isinstance(mask, Tensor) else mask)
    if pixels.shape != (camera.height, camera.width) or pixels.dtype != np.bool_:
        raise ValueError(f"mask must be bool of shape ({camera.height}, {camera.width}), got {pixels.dtype} "
                         f"{pixels.shape}")
    if footprint:
        return _finish(splats, camera, footprint_hits(splats, camera, pixels).cpu().numpy(), min_transmittance)
    uv, in_view = _projected_centres(splats, camera)
    u, v = np.floor(uv[:, 0]), np.floor(uv[:, 1])
    inside = in_view & (u >= 0) & (u < camera.width) & (v >= 0) & (v < camera.height)
    selected = np.zeros(len(splats), dtype=bool)
    selected[inside] = pixels[v[inside].astype(np.int64), u[inside].astype(np.int64)]
    return _finish(splats, camera, selected, min_transmittance)


def in_rectangle(splats: Splats, camera: Camera, rect: Sequence[float], footprint: bool = False,
                 min_transmittance: float | None = None) -> Tensor:
    """Splats selected by the rectangle ``rect`` = (u0, v0, u1, v1) in ``camera``'s image."""
    u0, v0, u1, v1 = _rect(rect)
    if footprint:
        centres = _pixel_centres(camera)
        inside = ((centres[:, 0] >= u0) & (centres[:, 0] < u1) & (centres[:, 1] >= v0) & (centres[:, 1] < v1))
        return in_image_mask(splats, camera, inside.reshape(camera.height, camera.width), True, min_transmittance)
    uv, in_view = _projected_centres(splats, camera)
    selected = in_view & (uv[:, 0] >= u0) & (uv[:, 0] < u1) & (uv[:, 1] >= v0) & (uv[:, 1] < v1)
    return _finish(splats, camera, selected, min_transmittance)


def in_polygon(splats: Splats, camera: Camera, vertices: Sequence[Sequence[float]] | np.ndarray | Tensor,
               footprint: bool = False, min_transmittance: float | None = None) -> Tensor:
    """Splats selected by the polygon ``vertices`` (M >= 3, 2) (u, v) in ``camera``'s image (even-odd rule)."""
    poly = np.asarray(vertices.cpu().numpy() if isinstance(vertices, Tensor) else vertices, dtype=np.float64)
    if poly.ndim != 2 or poly.shape[1] != 2 or len(poly) < 3 or not np.isfinite(poly).all():
        raise ValueError(f"a polygon needs at least 3 finite (u, v) vertices, got shape {poly.shape}")
    if footprint:
        inside = _polygon_contains(poly, _pixel_centres(camera))
        return in_image_mask(splats, camera, inside.reshape(camera.height, camera.width), True, min_transmittance)
    uv, in_view = _projected_centres(splats, camera)
    selected = np.zeros(len(splats), dtype=bool)
    selected[in_view] = _polygon_contains(poly, uv[in_view])
    return _finish(splats, camera, selected, min_transmittance)


def _rect(rect: Sequence[float]) -> tuple[float, float, float, float]:
    values = np.asarray(rect, dtype=np.float64)
    if values.shape != (4,) or not np.isfinite(values).all():
        raise ValueError(f"a rectangle is four finite numbers (u0, v0, u1, v1), got {rect!r}")
    u0, v0, u1, v1 = values.tolist()
    if u0 > u1 or v0 > v1:
        raise ValueError(f"rectangle corners must satisfy u0 <= u1 and v0 <= v1, got {rect!r}")
    return u0, v0, u1, v1
