"""Differentiable CPU tile rasteriser of screen-space Gaussians (numba kernels + torch autograd)."""

from __future__ import annotations

from dataclasses import dataclass

import numba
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


class _RasterizeCPU(torch.autograd.Function):
    @staticmethod
    def forward(ctx, means2d, conics, opacities, colors, depths, background, radii, width, height):
        visible = np.flatnonzero(_np(radii, np.int32) > 0)
        order = visible[np.argsort(_np(depths)[visible], kind="stable")]
        packed, rects = K.setup_gaussians(
            _np(means2d), _np(conics), _np(opacities), _np(colors), _np(depths), _np(radii, np.int32), order,
            width, height,
        )
        bg = _np(background)
        offsets, ids = K.bin_tiles(rects, width, height)
        stride = K.tile_stride(len(offsets) - 1)
        rgb, depth, t_final, n_last, tile_blends = K.rasterize_forward(
            packed, rects, offsets, ids, width, height, bg, stride
        )
        ctx.n_rows = means2d.shape[0]
        ctx.in_dtype = torch.empty(0, dtype=means2d.dtype).numpy().dtype
        ctx.stride = stride
        ctx.kernel_inputs = (packed, rects, offsets, ids, width, height, bg, t_final, n_last)
        ctx.order = order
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
        partial = K.rasterize_backward(
            *ctx.kernel_inputs, _np(grad_rgb), _np(grad_alpha), _np(grad_depth), numba.get_num_threads(),
            ctx.stride,
        )
        grads = np.zeros((ctx.n_rows, K.N_GRAD))
        grads[ctx.order] = partial.sum(0)
        g = torch.from_numpy(grads.astype(ctx.in_dtype, copy=False))
        grad_bg = None
        if ctx.needs_input_grad[5]:
            t_final = ctx.kernel_inputs[7]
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
