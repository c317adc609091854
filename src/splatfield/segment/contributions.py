"""Per-Gaussian label votes from 2D label maps: the sum of alpha x T over the pixels of each label.

FlashSplat's observation: a pixel's colour is sum_i c_i alpha_i T_i, so a Gaussian's share of a pixel is
alpha_i T_i, and a Gaussian's vote for label l is that share summed over the pixels labelled l. One forward walk
of the renderer per view gives every (Gaussian, label) sum at once.

Convention:
    - Label maps are (H, W) integer images, one per camera, indexed [row, column] (pixel (x, y) is
      ``map[y, x]``, its centre at (x + 0.5, y + 0.5) as in the renderer). A map of another size is resized
      to the camera's with nearest-neighbour sampling (:func:`resize_nearest`). Pixels equal to ``ignore``
      vote for nothing (they still exist: nothing changes in what other pixels see).
    - The walk follows the renderer exactly (:mod:`splatfield.render`: its projection, culling, tile lists,
      alpha threshold 1/255, clamp 0.99 and early stop at T < 1e-4), so the votes of a Gaussian summed over
      all labels, on a map that labels every pixel, equal ``splatfield.render.contributions``.
    - Units: ``weights`` are in pixels (a Gaussian blended at alpha 1 with nothing in front on one pixel
      contributes 1); ``pixels`` counts the (pixel, Gaussian) blends.

Memory is bounded whatever the scene: each (tile, Gaussian) intersection gets one row per label present in
the tile (most tiles hold one or two labels), written by the one thread that owns the tile, and each
Gaussian's rows are summed in a fixed order afterwards (deterministic, no atomics). When the rows would
exceed :data:`MAX_ROWS`, the Gaussians are cut into depth ranges walked in passes, each tile's per-pixel
transmittance carried from one pass to the next (as the renderer's backward does).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch
from numba import njit, prange
from torch import Tensor

from ..camera import Camera
from ..render import _kernels as K
from ..render.rasterize import TileBins, plan_backward
from ..render.visibility import bin_view
from ..splats import Splats

MAX_ROWS = 1 << 21
"""(intersection, label) rows one pass may hold; 4 float64 columns each (64 MiB) with boundary sums."""

COL_WEIGHT, COL_PIXELS, COL_X, COL_Y = range(4)


def resize_nearest(label_map: np.ndarray, height: int, width: int) -> np.ndarray:
    """(h, w) -> (height, width) by nearest-neighbour sampling at pixel centres (labels are never blended).

    Output pixel (x, y) takes input pixel (floor((x + 0.5) w / width), floor((y + 0.5) h / height)), so an
    integer up- or down-scaling replicates or subsamples pixels exactly.
    """
    h, w = label_map.shape
    if (h, w) == (height, width):
        return label_map
    rows = np.minimum(((np.arange(height) + 0.5) * h / height).astype(np.int64), h - 1)
    cols = np.minimum(((np.arange(width) + 0.5) * w / width).astype(np.int64), w - 1)
    return label_map[rows[:, None], cols[None, :]]


def _as_map(label_map: Tensor | np.ndarray, camera: Camera, index: int) -> np.ndarray:
    arr = label_map.cpu().numpy() if isinstance(label_map, Tensor) else np.asarray(label_map)
    if arr.ndim != 2:
        raise ValueError(f"label map {index} has shape {arr.shape}; label maps are (H, W) integer images")
    if not (np.issubdtype(arr.dtype, np.integer) or arr.dtype == np.bool_):
        raise ValueError(f"label map {index} has dtype {arr.dtype}; label maps hold integers")
    return resize_nearest(arr.astype(np.int64), camera.height, camera.width)


@njit(parallel=True, cache=True)
def _tile_labels(dense, width, height):
    """The distinct labels of each tile: (n_tiles + 1,) offsets into (n,) global label indices, and per
    pixel its label's index among its tile's labels (-1 for ignored pixels)."""
    tiles_x = (width + K.TILE - 1) // K.TILE
    n_tiles = tiles_x * ((height + K.TILE - 1) // K.TILE)
    counts = np.zeros(n_tiles + 1, np.int64)
    found = np.full((n_tiles, K.TILE * K.TILE), -1, np.int64)
    local = np.full((height, width), -1, np.int32)
    for tile in prange(n_tiles):
        bx = (tile % tiles_x) * K.TILE
        by = (tile // tiles_x) * K.TILE
        n = 0
        for py in range(by, min(by + K.TILE, height)):
            for px in range(bx, min(bx + K.TILE, width)):
                g = dense[py, px]
                if g < 0:
                    continue
                q = 0
                while q < n and found[tile, q] != g:
                    q += 1
                if q == n:
                    found[tile, n] = g
                    n += 1
                local[py, px] = q
        counts[tile + 1] = n
    offsets = np.cumsum(counts)
    labels = np.empty(offsets[-1], np.int64)
    for tile in prange(n_tiles):
        for q in range(offsets[tile + 1] - offsets[tile]):
            labels[offsets[tile] + q] = found[tile, q]
    return offsets, labels, local


@njit(parallel=True, cache=True)
def _row_layout(rects, starts, label_offsets, width):
    """Where each intersection's rows start: (n_isect,) in the Gaussian-major order of ``bin_tiles`` (rank, then
    tile row, then tile column), each intersection holding one row per label of its tile; and (M + 1,) the
    start of each rank's rows."""
    m = rects.shape[0]
    tiles_x = (width + K.TILE - 1) // K.TILE
    slot_rows = np.empty(starts[m], np.int64)
    per_rank = np.zeros(m + 1, np.int64)
    for k in prange(m):
        if rects[k, 1] <= rects[k, 0]:
            continue
        j = starts[k]
        run = 0
        for ty in range(rects[k, 2] // K.TILE, (rects[k, 3] - 1) // K.TILE + 1):
            for tx in range(rects[k, 0] // K.TILE, (rects[k, 1] - 1) // K.TILE + 1):
                t = ty * tiles_x + tx
                slot_rows[j] = run
                run += label_offsets[t + 1] - label_offsets[t]
                j += 1
        per_rank[k + 1] = run
    rank_rows = np.cumsum(per_rank)
    for k in prange(m):
        for j in range(starts[k], starts[k + 1]):
            slot_rows[j] += rank_rows[k]
    return slot_rows, rank_rows


@njit(parallel=True, cache=True)
def _label_pass(packed, rects, offsets, ids, starts, width, height, stride, local, label_offsets, label_ids,
                slot_rows, rank_rows, r0, r1, rows, cursor, state_t, order, out):
    """Walk each tile's Gaussians of ranks [r0, r1) front to back, adding alpha T (and 1, and alpha T times the
    pixel centre) to the row of the (Gaussian, tile, pixel's label); then sum each rank's rows into
    ``out[order[k], label]``. ``cursor`` / ``state_t`` carry each tile's position and per-pixel T between
    passes (T < 0 marks a pixel that stopped); they may be empty for a single pass."""
    tiles_x = (width + K.TILE - 1) // K.TILE
    n_tiles = tiles_x * ((height + K.TILE - 1) // K.TILE)
    n_cols = rows.shape[1]
    base = rank_rows[r0]
    for s in prange(rank_rows[r1] - base):
        for c in range(n_cols):
            rows[s, c] = 0.0
    carry = cursor.shape[0] > 0
    for i in prange(n_tiles):
        tile = K._scattered_tile(i, n_tiles, stride)
        if label_offsets[tile + 1] == label_offsets[tile]:
            continue  # every pixel ignored: no votes here
        start, end = offsets[tile], offsets[tile + 1]
        pos = cursor[tile] if carry else 0
        if pos >= end - start:
            continue
        bx = (tile % tiles_x) * K.TILE
        by = (tile // tiles_x) * K.TILE
        ex = min(bx + K.TILE, width)
        ey = min(by + K.TILE, height)
        trans = np.ones(K.TILE * K.TILE)
        done = np.zeros(K.TILE * K.TILE, np.bool_)
        n_done = K.TILE * K.TILE - (ex - bx) * (ey - by)  # pixels outside the image count as done
        for py in range(by, ey):
            for px in range(bx, ex):
                li = (py - by) * K.TILE + (px - bx)
                if carry and pos > 0:
                    trans[li] = state_t[tile * K.TILE * K.TILE + li]
                if local[py, px] < 0 or trans[li] < 0.0:
                    done[li] = True  # an ignored pixel votes for nothing: no need to walk it
                    n_done += 1
        j = start + pos
        while j < end and ids[j] < r1 and n_done < K.TILE * K.TILE:
            k = ids[j]
            row0 = slot_rows[K.gaussian_major_slot(rects, starts, k, tile, tiles_x)] - base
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
                        trans[li] = -1.0
                        continue
                    w = alpha * t
                    r = row0 + local[py, px]
                    rows[r, 0] += w
                    rows[r, 1] += 1.0
                    if n_cols > 2:
                        rows[r, 2] += w * (px + 0.5)
                        rows[r, 3] += w * (py + 0.5)
                    trans[li] = t_next
            j += 1
        if carry:
            cursor[tile] = j - start if n_done < K.TILE * K.TILE else end - start
            for li in range(K.TILE * K.TILE):
                state_t[tile * K.TILE * K.TILE + li] = trans[li]
    for k in prange(r0, r1):
        if rects[k, 1] <= rects[k, 0]:
            continue
        dst = order[k]
        j = starts[k]
        for ty in range(rects[k, 2] // K.TILE, (rects[k, 3] - 1) // K.TILE + 1):
            for tx in range(rects[k, 0] // K.TILE, (rects[k, 1] - 1) // K.TILE + 1):
                t = ty * tiles_x + tx
                r = slot_rows[j] - base
                for q in range(label_offsets[t + 1] - label_offsets[t]):
                    g = label_ids[label_offsets[t] + q]
                    for c in range(n_cols):
                        out[dst, g, c] += rows[r + q, c]
                j += 1


def view_label_sums(bins: TileBins, dense: np.ndarray, n_labels: int, n_rows: int, boundary: bool = False,
                    max_rows: int | None = None) -> np.ndarray:
    """(n_rows, n_labels, C) float64 per-Gaussian sums of one view: C = 2 (alpha T, pixel count) or, with
    ``boundary``, 4 (also alpha T times the pixel centre's x and y).

    Args:
        bins: the view's setup (:func:`~splatfield.render.visibility.bin_view`).
        dense: (H, W) int64 label index per pixel in [0, n_labels), -1 for ignored pixels.
        n_rows: rows of the result (the scene's Gaussians; ``bins.order`` indexes them).
        max_rows: (intersection, label) rows per pass, default :data:`MAX_ROWS`.
    """
    n_cols = 4 if boundary else 2
    out = np.zeros((n_rows, n_labels, n_cols))
    if len(bins.order) == 0:
        return out
    label_offsets, label_ids, local = _tile_labels(dense, bins.width, bins.height)
    slot_rows, rank_rows = _row_layout(bins.rects, bins.starts, label_offsets, bins.width)
    plan = plan_backward(rank_rows, bins.n_tiles, MAX_ROWS if max_rows is None else max_rows)
    rows = np.empty((max(plan.buffer_rows, 1), n_cols))
    several = plan.n_passes > 1
    cursor = np.zeros(bins.n_tiles if several else 0, np.int64)
    state_t = np.empty(bins.n_tiles * K.TILE * K.TILE if several else 0)
    for p in range(plan.n_passes):
        _label_pass(bins.packed, bins.rects, bins.offsets, bins.ids, bins.starts, bins.width, bins.height,
                    bins.stride, local, label_offsets, label_ids, slot_rows, rank_rows, int(plan.bounds[p]),
                    int(plan.bounds[p + 1]), rows, cursor, state_t, bins.order, out)
    return out


@dataclass(frozen=True)
class LabelContributions:
    """Per-Gaussian votes for each label, summed over views.

    Attributes:
        labels: (L,) int64 the label values, ascending: column l of every table is label ``labels[l]``.
        weights: (N, L) float64 sum of alpha x T over the pixels carrying each label (all views).
        pixels: (N, L) int64 number of (pixel, Gaussian) blends per label.
        views: (N, L) int32 number of views in which the label took the largest share of the Gaussian's
            weight in that view (SAGD's multi-view votes).
        seen: (N,) int32 number of views in which the Gaussian got any weight from a labelled pixel.
        offsets: (N, L, 3) float64 or None: for boundary refinement, the sum over views and over each label's
            pixels of alpha x T times the pixel's offset from the Gaussian's projected centre, as a world-space
            vector at the Gaussian's depth; ``offsets[:, l] / weights[:, l, None]`` is where label l lies
            relative to the Gaussian's centre.
    """

    labels: np.ndarray
    weights: Tensor
    pixels: Tensor
    views: Tensor
    seen: Tensor
    offsets: Tensor | None = None

    @property
    def total(self) -> Tensor:
        """(N,) float64 weight over all labels."""
        return self.weights.sum(1)

    def column(self, label: int) -> int | None:
        """The column of label value ``label``, None if no map holds it."""
        i = int(np.searchsorted(self.labels, label))
        return i if i < len(self.labels) and self.labels[i] == label else None


def _view_offsets(sums: np.ndarray, bins: TileBins, camera: Camera) -> np.ndarray:
    """(N, L, 3) this view's term of :attr:`LabelContributions.offsets`: per Gaussian and label, the sum over
    the label's pixels of alpha T times the pixel's offset from the projected centre, taken into the world at the
    Gaussian's depth (a pixel offset (du, dv) at view depth z is the camera-frame vector (du z / fx, dv z / fy, 0))."""
    n, n_labels = sums.shape[:2]
    out = np.zeros((n, n_labels, 3))
    rows = bins.order
    s = sums[rows]
    centre = bins.packed[:, [K.P_MX, K.P_MY]]
    z = bins.packed[:, K.P_Z]
    du = s[..., COL_X] - s[..., COL_WEIGHT] * centre[:, None, 0]
    dv = s[..., COL_Y] - s[..., COL_WEIGHT] * centre[:, None, 1]
    d_cam = np.stack([du * (z / camera.fx)[:, None], dv * (z / camera.fy)[:, None], np.zeros_like(du)], -1)
    out[rows] = d_cam @ camera.rotation  # R^T applied to row vectors
    return out


def contributions(
    splats: Splats,
    cameras: Sequence[Camera],
    label_maps: Sequence[Tensor | np.ndarray | None],
    ignore: int | None = None,
    boundary: bool = False,
    on_view: Callable[[int], None] | None = None,
) -> LabelContributions:
    """Sum alpha x T per Gaussian and label over every pixel of every labelled view (see the module docstring).

    Args:
        splats: N Gaussians (any device; the walk runs on the CPU).
        cameras: the views.
        label_maps: one (H, W) integer image per camera (None: the view is not labelled); resized with
            nearest-neighbour sampling when not at the camera's size.
        ignore: label value of pixels that vote for nothing (e.g. 255 for "unsure"), or None.
        boundary: also gather the ``offsets`` that :func:`~splatfield.segment.lift.refine_boundaries` needs
            ((N, L, 3) float64 more memory).
        on_view: called with each view's index once it is done (progress).
    """
    if len(cameras) != len(label_maps):
        raise ValueError(f"got {len(cameras)} cameras and {len(label_maps)} label maps; need one map per camera")
    maps = [None if m is None else _as_map(m, c, i) for i, (m, c) in enumerate(zip(label_maps, cameras, strict=True))]
    present = [m[m != ignore] if ignore is not None else m.ravel() for m in maps if m is not None]
    labels = np.unique(np.concatenate(present)) if present else np.zeros(0, np.int64)
    n, n_labels = len(splats), len(labels)
    weights = np.zeros((n, n_labels))
    pixels = np.zeros((n, n_labels), np.int64)
    views = np.zeros((n, n_labels), np.int32)
    seen = np.zeros(n, np.int32)
    offsets = np.zeros((n, n_labels, 3)) if boundary else None
    cpu = splats.detach().to("cpu")
    for i, (camera, m) in enumerate(zip(cameras, maps, strict=True)):
        if m is not None and n_labels:
            dense = np.searchsorted(labels, m)
            if ignore is not None:
                dense[m == ignore] = -1
            bins = bin_view(cpu, camera)
            sums = view_label_sums(bins, dense, n_labels, n, boundary)
            w = sums[..., COL_WEIGHT]
            weights += w
            pixels += sums[..., COL_PIXELS].astype(np.int64)
            hit = np.flatnonzero(w.sum(1) > 0)
            seen[hit] += 1
            views[hit, w[hit].argmax(1)] += 1
            if offsets is not None:
                offsets += _view_offsets(sums, bins, camera)
        if on_view is not None:
            on_view(i)
    device = splats.device
    return LabelContributions(
        labels.astype(np.int64), torch.from_numpy(weights).to(device), torch.from_numpy(pixels).to(device),
        torch.from_numpy(views).to(device), torch.from_numpy(seen).to(device),
        None if offsets is None else torch.from_numpy(offsets).to(device),
    )
