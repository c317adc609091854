"""Differentiable CPU tile rasteriser of screen-space Gaussians (numba kernels + torch autograd)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from . import _kernels as K


@dataclass
class RasterOutput:
    """Images of :func:`rasterize_gaussians`.

    Attributes:
        rgb: (H, W, 3) composited colour, background included.
        alpha: (H, W) accumulated opacity, 1 - final transmittance.
        depth: (H, W) alpha-weighted view-space z, sum_i w_i z_i (not normalised by alpha).
        n_blends: number of (pixel, Gaussian) pairs alpha-blended.
    """

    rgb: Tensor
    alpha: Tensor
    depth: Tensor
    n_blends: int


def _np(t: Tensor, dtype: type = np.float64) -> np.ndarray:
    return np.ascontiguousarray(t.detach().numpy(), dtype=dtype)


@dataclass(frozen=True)
class TileBins:
    """The rasteriser's per-view setup: Gaussians packed front to back and listed per 16x16 tile.

    Every kernel that walks a pixel's Gaussians (the forward and backward passes, visibility, label
    contributions) starts from this, so all of them make the same culling, ordering and alpha decisions.

    Attributes:
        order: (M,) input row of each rank (visible Gaussians sorted front to back by depth).
        packed: (M, PACK) per-rank rows (see ``_kernels``); rects: (M, 4) int32 pixel boxes.
        offsets: (n_tiles + 1,) start of each tile's list in ``ids``; ids: (n_isect,) int32 ranks, ascending
            within a tile; starts: (M + 1,) start of each rank's run in the Gaussian-major intersection order.
        width, height: image size.
    """

    order: np.ndarray
    packed: np.ndarray
    rects: np.ndarray
    offsets: np.ndarray
    ids: np.ndarray
    starts: np.ndarray
    width: int
    height: int

    @property
    def n_tiles(self) -> int:
        return len(self.offsets) - 1

    @property
    def stride(self) -> int:
        """The scattered tile visiting step of the parallel kernels (:func:`~._kernels.tile_stride`)."""
        return K.tile_stride(self.n_tiles)


def bin_gaussians(means2d: np.ndarray, conics: np.ndarray, opacities: np.ndarray, colors: np.ndarray,
                  depths: np.ndarray, radii: np.ndarray, width: int, height: int) -> TileBins:
    """Sort the visible Gaussians (``radii > 0``) front to back, pack them and bin them into tiles.

    Args: float64 arrays (M, 2), (M, 3), (M,), (M, 3), (M,) and int32 radii (M,), as :class:`~.projection.Projected`.
    """
    visible = np.flatnonzero(radii > 0)
    order = visible[np.argsort(depths[visible], kind="stable")]
    packed, rects = K.setup_gaussians(means2d, conics, opacities, colors, depths, radii, order, width, height)
    offsets, ids, starts = K.bin_tiles(rects, width, height)
    return TileBins(order, packed, rects, offsets, ids, starts, width, height)


BACKWARD_MAX_ROWS = 1 << 20
"""Gradient rows (one per tile-Gaussian intersection, ``N_GRAD`` float64 = 80 bytes each) that one
backward pass may hold: 80 MiB. Scenes with more intersections take several passes."""

_ROW_BYTES = K.N_GRAD * 8
_STATE_BYTES_PER_TILE = K.TILE * K.TILE * 5 * 8 + 4  # T and B (4) per pixel, float64, + an int32 cursor


@dataclass(frozen=True)
class BackwardPlan:
    """How :func:`rasterize_gaussians`' backward splits its work, and the scratch memory that takes.

    Attributes:
        bounds: (n_passes + 1,) rank boundaries; pass p covers ranks [bounds[p], bounds[p + 1]) and the
            passes run from the last (deepest) to the first.
        buffer_rows: rows of the gradient buffer, the most intersections any one pass covers.
        n_tiles: tiles of the image.
        n_intersections: (tile, Gaussian) pairs of the image, all passes together.
    """

    bounds: np.ndarray
    buffer_rows: int
    n_tiles: int
    n_intersections: int

    @property
    def n_passes(self) -> int:
        return len(self.bounds) - 1

    @property
    def scratch_nbytes(self) -> int:
        """Bytes the backward allocates besides its (N, N_GRAD) result: the gradient rows, plus the
        per-tile state carried between passes when there are several."""
        state = self.n_tiles * _STATE_BYTES_PER_TILE if self.n_passes > 1 else 0
        return self.buffer_rows * _ROW_BYTES + state


def plan_backward(starts: np.ndarray, n_tiles: int, max_rows: int | None = None) -> BackwardPlan:
    """Cut the ranks into passes of at most ``max_rows`` intersections each (default
    :data:`BACKWARD_MAX_ROWS`); a Gaussian is never split, so a pass may reach ``n_tiles`` rows.

    Args:
        starts: (M + 1,) the Gaussian-major intersection offsets from ``bin_tiles``.
        n_tiles: tiles of the image.
    """
    cap = BACKWARD_MAX_ROWS if max_rows is None else max_rows
    if cap < 1:
        raise ValueError(f"max_rows must be >= 1, got {cap}")
    m = len(starts) - 1
    bounds = [0]
    while bounds[-1] < m:
        lo = bounds[-1]
        # the furthest rank boundary with starts[hi] - starts[lo] <= cap, at least one Gaussian
        hi = int(np.searchsorted(starts, starts[lo] + cap, side="right")) - 1
        bounds.append(min(max(hi, lo + 1), m))
    b = np.asarray(bounds, np.int64)
    rows = int(np.diff(starts[b]).max()) if m else 0
    return BackwardPlan(b, rows, n_tiles, int(starts[-1]))


def backward_scratch_bound(n_tiles: int, max_rows: int | None = None) -> int:
    """The most scratch bytes (:attr:`BackwardPlan.scratch_nbytes`) the backward can need for an image
    of ``n_tiles`` tiles: it depends on neither the number of Gaussians nor the number of threads."""
    cap = BACKWARD_MAX_ROWS if max_rows is None else max_rows
    return max(cap, n_tiles) * _ROW_BYTES + n_tiles * _STATE_BYTES_PER_TILE


def _backward_buffers(plan: BackwardPlan) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Every scratch array of the backward (the kernels allocate nothing larger than a tile): the
    gradient rows, and the tile cursor and T / B state (empty for a single pass, which needs none)."""
    rows = np.empty((plan.buffer_rows, K.N_GRAD))
    n_state = plan.n_tiles if plan.n_passes > 1 else 0
    cursor = np.full(n_state, -1, np.int32)
    state_t = np.empty(n_state * K.TILE * K.TILE)
    state_b = np.empty((n_state * K.TILE * K.TILE, 4))
    return rows, cursor, state_t, state_b


def _rasterize_backward(kernel_inputs: tuple, starts: np.ndarray, order: np.ndarray, n_rows: int, stride: int,
                        g_rgb: np.ndarray, g_alpha: np.ndarray, g_depth: np.ndarray) -> np.ndarray:
    """(n_rows, N_GRAD) float64 gradients of the packed inputs, pass by pass (see :func:`plan_backward`)."""
    packed, rects, offsets, ids, width, height, bg, t_final, n_last = kernel_inputs
    plan = plan_backward(starts, len(offsets) - 1)
    rows, cursor, state_t, state_b = _backward_buffers(plan)
    out = np.zeros((n_rows, K.N_GRAD))
    for p in range(plan.n_passes - 1, -1, -1):
        K.rasterize_backward_pass(
            packed, rects, offsets, ids, starts, width, height, bg, t_final, n_last, g_rgb, g_alpha, g_depth,
            stride, int(plan.bounds[p]), int(plan.bounds[p + 1]), rows, cursor, state_t, state_b, order, out,
        )
    return out


class _RasterizeCPU(torch.autograd.Function):
    @staticmethod
    def forward(ctx, means2d, conics, opacities, colors, depths, background, radii, width, height):
        bins = bin_gaussians(_np(means2d), _np(conics), _np(opacities), _np(colors), _np(depths),
                             _np(radii, np.int32), width, height)
        order, packed, rects, offsets, ids, starts = (bins.order, bins.packed, bins.rects, bins.offsets, bins.ids,
                                                      bins.starts)
        bg = _np(background)
        stride = bins.stride
        rgb, depth, t_final, n_last, tile_blends = K.rasterize_forward(
            packed, rects, offsets, ids, width, height, bg, stride
        )
        ctx.n_rows = means2d.shape[0]
        ctx.in_dtype = torch.empty(0, dtype=means2d.dtype).numpy().dtype
        ctx.stride = stride
        ctx.size = (width, height)
        ctx.bg = bg
        # as saved tensors (sharing the arrays' memory), autograd frees them as soon as this backward has
        # run, before the projection's backward allocates its gradients; ctx attributes would live on
        # as long as the graph does (up to 0.4 GB for 3M splats)
        ctx.save_for_backward(*(torch.from_numpy(a) for a in (packed, rects, offsets, ids, t_final, n_last, order,
                                                               starts)))
        n_blends = torch.tensor(int(tile_blends.sum()))
        ctx.mark_non_differentiable(n_blends)
        ctx.dtype = background.dtype
        out_dtype = torch.empty(0, dtype=background.dtype).numpy().dtype
        # numpy casts: torch's thread pool would wake up (and compete with numba's) for each one
        return (torch.from_numpy(rgb.astype(out_dtype, copy=False)),
                torch.from_numpy((1.0 - t_final).astype(out_dtype, copy=False)),
                torch.from_numpy(depth.astype(out_dtype, copy=False)), n_blends)

    @staticmethod
    def backward(ctx, grad_rgb, grad_alpha, grad_depth, _grad_n):
        packed, rects, offsets, ids, t_final, n_last, order, starts = (t.numpy() for t in ctx.saved_tensors)
        kernel_inputs = (packed, rects, offsets, ids, *ctx.size, ctx.bg, t_final, n_last)
        grads = _rasterize_backward(kernel_inputs, starts, order, ctx.n_rows, ctx.stride,
                                    _np(grad_rgb), _np(grad_alpha), _np(grad_depth))
        g = torch.from_numpy(grads.astype(ctx.in_dtype, copy=False))
        grad_bg = None
        if ctx.needs_input_grad[5]:
            grad_bg = torch.from_numpy(np.einsum("hw,hwc->c", t_final, _np(grad_rgb))).to(ctx.dtype)
        return (g[:, 0:2], g[:, 2:5], g[:, 5], g[:, 6:9], g[:, 9], grad_bg, None, None, None)


def rasterize_gaussians(
    means2d: Tensor,
    conics: Tensor,
    opacities: Tensor,
    colors: Tensor,
    depths: Tensor,
    radii: Tensor,
    width: int,
    height: int,
    background: Tensor,
) -> RasterOutput:
    """Composite screen-space Gaussians front to back over 16x16 tiles (graphdeco's rules).

    Per pixel with centre p (pixel (x, y) has its centre at (x + 0.5, y + 0.5)) and d = mean - p:
    power = -0.5 (a dx^2 + c dy^2) - b dx dy, skipped if > 0; alpha = min(0.99, o exp(power)),
    skipped if < 1/255; compositing stops (without blending) once T (1 - alpha) < 1e-4.
    A Gaussian reaches only the tiles its ``radii`` square overlaps.

    Differentiable w.r.t. every float input (the gradient of alpha is zero where it is clamped at
    0.99). CPU tensors, float32 or float64; the images take ``background``'s dtype.

    Args:
        means2d: (M, 2) pixel coordinates.
        conics: (M, 3) upper triangle (a, b, c) of the inverse 2D covariance.
        opacities: (M,) in [0, 1].
        colors: (M, 3).
        depths: (M,) sort keys and depth channel values (view-space z).
        radii: (M,) integer radii in pixels of the square used for tile culling; rows with radius 0
            are skipped (they get zero gradients).
        width, height: image size.
        background: (3,) colour added with weight T.
    """
    rgb, alpha, depth, n_blends = _RasterizeCPU.apply(
        means2d, conics, opacities, colors, depths, background, radii, width, height
    )
    return RasterOutput(rgb, alpha, depth, int(n_blends))
