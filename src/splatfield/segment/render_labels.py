"""Label images of a labelled scene: per pixel, the label whose Gaussians contribute the most alpha x T.

Convention:
    - The walk is the renderer's (:mod:`splatfield.render`), so a pixel's label weights sum, with the final
      transmittance, to 1: sum_l W_l + T = 1.
    - The background (what the renderer composites with weight T) competes as its own label, together with
      the Gaussians of unknown label (< 0): a pixel is -1 where ``T + W_unknown`` is at least every W_l, so
      faint haze over nothing stays background, as a 2D mask would have it.
    - The result is (H, W) int64 indexed [row, column], at the camera's size.
"""

from __future__ import annotations

import numpy as np
import torch
from numba import njit, prange
from torch import Tensor

from ..camera import Camera
from ..render import _kernels as K
from ..render.visibility import bin_view
from ..splats import Splats
from .lift import UNKNOWN


@njit(parallel=True, cache=True)
def _label_image(packed, rects, offsets, ids, width, height, stride, rank_label, n_labels):
    """(H, W) index of the winning label (n_labels: the background) and (H, W) its weight."""
    tiles_x = (width + K.TILE - 1) // K.TILE
    n_tiles = tiles_x * ((height + K.TILE - 1) // K.TILE)
    image = np.empty((height, width), np.int64)
    share = np.empty((height, width))
    for i in prange(n_tiles):
        tile = K._scattered_tile(i, n_tiles, stride)
        bx = (tile % tiles_x) * K.TILE
        by = (tile // tiles_x) * K.TILE
        ex = min(bx + K.TILE, width)
        ey = min(by + K.TILE, height)
        n_pix = (ex - bx) * (ey - by)
        trans = np.ones(K.TILE * K.TILE)
        acc = np.zeros((K.TILE * K.TILE, n_labels + 1))
        done = np.zeros(K.TILE * K.TILE, np.bool_)
        n_done = 0
        for j in range(offsets[tile], offsets[tile + 1]):
            k = ids[j]
            lab = rank_label[k]
            mx, my = packed[k, K.P_MX], packed[k, K.P_MY]
            ca, cb, cc, o = packed[k, K.P_A], packed[k, K.P_B], packed[k, K.P_C], packed[k, K.P_O]
            floor_p = packed[k, K.P_FLOOR]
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
                    alpha, _ = K._alpha(ca, cb, cc, o, floor_p, mx - (px + 0.5), dy)
                    if alpha == 0.0:
                        continue
                    t = trans[li]
                    t_next = t * (1.0 - alpha)
                    if t_next < K.MIN_T:
                        done[li] = True
                        n_done += 1
                        continue
                    acc[li, lab] += alpha * t
                    trans[li] = t_next
            if n_done == n_pix:
                break
        for py in range(by, ey):
            for px in range(bx, ex):
                li = (py - by) * K.TILE + (px - bx)
                best = n_labels
                best_w = acc[li, n_labels] + trans[li]
                for q in range(n_labels):
                    if acc[li, q] > best_w:
                        best = q
                        best_w = acc[li, q]
                image[py, px] = best
                share[py, px] = best_w
    return image, share


def render_labels(splats: Splats, camera: Camera, labels: Tensor | np.ndarray | None = None,
                  return_share: bool = False) -> Tensor | tuple[Tensor, Tensor]:
    """(H, W) int64 label image of ``splats`` seen from ``camera`` (-1: background; see the module docstring).

    Args:
        labels: (N,) integer label per splat; default ``splats.extras["label"]``. Negative means unknown.
        return_share: also return (H, W) float64 the winner's weight (its share of the pixel, in [0, 1]).
    """
    if labels is None:
        if "label" not in splats.extras:
            raise ValueError(f"render_labels needs labels: pass them or set splats.extras['label'] "
                             f"(extras: {sorted(splats.extras) or 'none'})")
        labels = splats.extras["label"]
    lab = labels.detach().cpu().numpy() if isinstance(labels, Tensor) else np.asarray(labels)
    if lab.shape != (len(splats),) or not np.issubdtype(lab.dtype, np.integer):
        raise ValueError(f"labels must be ({len(splats)},) integers, got {lab.dtype} {lab.shape}")
    values = np.unique(lab[lab >= 0])
    dense = np.where(lab >= 0, np.searchsorted(values, lab), len(values)).astype(np.int64)
    bins = bin_view(splats, camera)
    index, share = _label_image(bins.packed, bins.rects, bins.offsets, bins.ids, camera.width, camera.height,
                                bins.stride, dense[bins.order], len(values))
    image = np.append(values.astype(np.int64), UNKNOWN)[index]
    out = torch.from_numpy(image)
    return (out, torch.from_numpy(share)) if return_share else out
