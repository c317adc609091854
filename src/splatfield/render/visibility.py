"""What a view sees of each Gaussian: the pixels it is drawn on, and the transmittance in front of its centre.

Both follow the CPU renderer's rules exactly (its projection, culling, tile lists, alpha threshold 1/255,
alpha clamp 0.99 and early stop at transmittance 1e-4), so they agree with :func:`~splatfield.render.render`:
a Gaussian's footprint is the set of pixels where the renderer would blend it if nothing stood in front,
and the transmittance at its centre is the T it would be blended with at the pixel holding its projected
centre.
"""

from __future__ import annotations

import numpy as np
import torch
from numba import njit, prange
from torch import Tensor

from ..camera import Camera
from ..splats import Splats
from . import _kernels as K
from .projection import project_gaussians
from .rasterize import TileBins, bin_gaussians


def bin_view(splats: Splats, camera: Camera) -> TileBins:
    """The renderer's setup of one view (projection, culling, front-to-back order, tile lists); colours 0."""
    with torch.no_grad():
        proj = project_gaussians(splats.detach().to("cpu"), camera, sh_degree=0)
    return bin_gaussians(proj.means2d.numpy(), proj.conics.numpy(), proj.opacities.numpy(),
                         np.zeros((len(proj.radii), 3)), proj.depths.numpy(), proj.radii.numpy(), camera.width,
                         camera.height)


@njit(parallel=True, cache=True)
def _footprint_hits(packed, rects, pixels, row_prefix):
    """(M,) bool: whether Gaussian of rank k would be blended on any pixel where ``pixels`` is true."""
    m = packed.shape[0]
    hits = np.zeros(m, np.bool_)
    for k in prange(m):
        x0, x1, y0, y1 = rects[k, 0], rects[k, 1], rects[k, 2], rects[k, 3]
        if x0 >= x1:
            continue
        mx, my = packed[k, K.P_MX], packed[k, K.P_MY]
        for py in range(y0, y1):
            dy = my - (py + 0.5)
            lo, hi = K._row_span(packed, k, dy, x0, x1)
            if hi <= lo or row_prefix[py, hi] == row_prefix[py, lo]:
                continue
            for px in range(lo, hi):
                if pixels[py, px]:
                    alpha, _ = K._alpha(packed[k, K.P_A], packed[k, K.P_B], packed[k, K.P_C], packed[k, K.P_O],
                                        packed[k, K.P_FLOOR], mx - (px + 0.5), dy)
                    if alpha > 0.0:
                        hits[k] = True
                        break
            if hits[k]:
                break
    return hits


def footprint_hits(splats: Splats, camera: Camera, pixels: Tensor | np.ndarray) -> Tensor:
    """(N,) bool: Gaussians the renderer would draw (alpha >= 1/255) on at least one pixel of ``pixels``.

    Occlusion is ignored (see :func:`centre_transmittance` for it); culled Gaussians hit nothing.

    Args:
        pixels: (H, W) bool image of ``camera``'s size.
    """
    mask = np.ascontiguousarray(pixels.cpu().numpy() if isinstance(pixels, Tensor) else pixels, dtype=np.bool_)
    if mask.shape != (camera.height, camera.width):
        raise ValueError(f"pixel mask has shape {mask.shape}, expected ({camera.height}, {camera.width})")
    bins = bin_view(splats, camera)
    order, packed, rects = bins.order, bins.packed, bins.rects
    row_prefix = np.zeros((mask.shape[0], mask.shape[1] + 1), np.int64)
    np.cumsum(mask, axis=1, out=row_prefix[:, 1:])
    hits = np.zeros(len(splats), np.bool_)
    hits[order] = _footprint_hits(packed, rects, mask, row_prefix)
    return torch.from_numpy(hits).to(splats.device)


@njit(parallel=True, cache=True)
def _centre_transmittance(packed, rects, offsets, ids, width, height, q_offsets, q_ranks, q_pixels):
    """Per query (a rank and a pixel of that rank's centre tile, grouped by tile, ranks ascending), the
    transmittance at that pixel just before that rank is blended, 0 once the pixel has stopped."""
    tiles_x = (width + K.TILE - 1) // K.TILE
    n_tiles = q_offsets.shape[0] - 1
    out = np.zeros(q_ranks.shape[0])
    for tile in prange(n_tiles):
        q, q_end = q_offsets[tile], q_offsets[tile + 1]
        if q == q_end:
            continue
        bx = (tile % tiles_x) * K.TILE
        by = (tile // tiles_x) * K.TILE
        ex = min(bx + K.TILE, width)
        ey = min(by + K.TILE, height)
        trans = np.ones(K.TILE * K.TILE)
        done = np.zeros(K.TILE * K.TILE, np.bool_)
        for j in range(offsets[tile], offsets[tile + 1]):
            k = ids[j]
            while q < q_end and q_ranks[q] <= k:
                li = q_pixels[q]
                out[q] = 0.0 if done[li] else trans[li]
                q += 1
            if q == q_end:
                break
            mx, my = packed[k, K.P_MX], packed[k, K.P_MY]
            x0 = max(rects[k, 0], bx)
            x1 = min(rects[k, 1], ex)
            for py in range(max(rects[k, 2], by), min(rects[k, 3], ey)):
                dy = my - (py + 0.5)
                row = (py - by) * K.TILE - bx
                lo, hi = K._row_span(packed, k, dy, x0, x1)
                for px in range(lo, hi):
                    li = row + px
                    if done[li]:
                        continue
                    alpha, _ = K._alpha(packed[k, K.P_A], packed[k, K.P_B], packed[k, K.P_C], packed[k, K.P_O],
                                        packed[k, K.P_FLOOR], mx - (px + 0.5), dy)
                    if alpha == 0.0:
                        continue
                    t_next = trans[li] * (1.0 - alpha)
                    if t_next < K.MIN_T:
                        done[li] = True
                    else:
                        trans[li] = t_next
        while q < q_end:
            li = q_pixels[q]
            out[q] = 0.0 if done[li] else trans[li]
            q += 1
    return out


def centre_transmittance(splats: Splats, camera: Camera) -> Tensor:
    """(N,) float64: the transmittance in front of each Gaussian at the pixel holding its projected centre.

    1 for a Gaussian nothing covers there, near 0 behind an opaque surface, 0 where compositing stopped
    before it (T < 1e-4) and for Gaussians the view culls or whose centre falls outside the image.
    """
    bins = bin_view(splats, camera)
    order, packed, rects, offsets, ids = bins.order, bins.packed, bins.rects, bins.offsets, bins.ids
    w, h = camera.width, camera.height
    px = np.floor(packed[:, K.P_MX])
    py = np.floor(packed[:, K.P_MY])
    inside = (px >= 0) & (px < w) & (py >= 0) & (py < h)
    ranks = np.flatnonzero(inside)
    px, py = px[ranks].astype(np.int64), py[ranks].astype(np.int64)
    tiles_x = (w + K.TILE - 1) // K.TILE
    tile = (py // K.TILE) * tiles_x + px // K.TILE
    by_tile = np.argsort(tile, kind="stable")  # ranks stay ascending within a tile
    q_offsets = np.zeros(len(offsets), np.int64)
    np.cumsum(np.bincount(tile, minlength=len(offsets) - 1), out=q_offsets[1:])
    local = (py % K.TILE) * K.TILE + px % K.TILE
    values = _centre_transmittance(packed, rects, offsets, ids, w, h, q_offsets, ranks[by_tile].astype(np.int64),
                                   local[by_tile].astype(np.int64))
    out = np.zeros(len(splats))
    out[order[ranks[by_tile]]] = values
    return torch.from_numpy(out).to(splats.device)
