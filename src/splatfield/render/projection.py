"""Differentiable projection of 3D Gaussians to screen-space ellipses (numba kernels, CPU).

Follows graphdeco-inria's ``diff-gaussian-rasterization`` (``forward.cu: preprocessCUDA``) except for the
pixel convention, which is gsplat's: pixel ``(i, j)`` has its centre at ``(i + 0.5, j + 0.5)`` and a mean
projects to ``(fx * x / z + cx, fy * y / z + cy)``. The two conventions agree for ``cx = W / 2``, where
graphdeco's ``ndc2Pix`` gives ``fx * x / z + W / 2 - 0.5`` with pixel centres at integers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from ..camera import Camera
from ..splats import Splats
from . import _project_kernels as PK

TILE_SIZE = PK.TILE
NEAR_PLANE = PK.NEAR
EPS2D = PK.EPS2D


@dataclass
class Projected:
    """Screen-space Gaussians, one row per input splat (rows with ``radii == 0`` are culled and 0).

    Float tensors are float64 whatever the splats' dtype (the CPU kernels' working precision).

    Attributes:
        means2d: (N, 2) pixel coordinates of the projected centres.
        conics: (N, 3) upper triangle (a, b, c) of the inverse dilated 2D covariance.
        opacities: (N,) opacities (times the antialiasing compensation when enabled).
        colors: (N, 3) colours from SH, clamped at 0.
        depths: (N,) view-space z.
        radii: (N,) int32 3-sigma radii in pixels (graphdeco's rule), 0 where culled.
    """

    means2d: Tensor
    conics: Tensor
    opacities: Tensor
    colors: Tensor
    depths: Tensor
    radii: Tensor


def _np(t: Tensor) -> np.ndarray:
    return t.detach().contiguous().numpy()


class _ProjectCPU(torch.autograd.Function):
    """Outputs float64 (the kernels' working precision) so that no conversion sits between the
    projection and rasterisation kernels; gradients reach the inputs in their own dtype."""

    @staticmethod
    def forward(ctx, means, quats, log_scales, logits, sh, camera_args):
        arrays = tuple(_np(t) for t in (means, quats, log_scales, logits, sh))
        outs = PK.project_forward(*arrays, *camera_args)
        ctx.arrays, ctx.camera_args, ctx.radii = arrays, camera_args, outs[-1]
        tensors = tuple(torch.from_numpy(o) for o in outs)
        ctx.mark_non_differentiable(tensors[-1])
        return tensors

    @staticmethod
    def backward(ctx, g_means2d, g_conics, g_opac, g_colors, g_depths, _g_radii):
        grads = PK.project_backward(
            *ctx.arrays, *ctx.camera_args, ctx.radii,
            *(_np(g.to(torch.float64)) for g in (g_means2d, g_conics, g_opac, g_colors, g_depths)),
        )
        return (*(torch.from_numpy(g) for g in grads), None)


def project_gaussians(
    splats: Splats, camera: Camera, sh_degree: int | None = None, antialiased: bool = False
) -> Projected:
    """Project splats into ``camera`` (see the module docstring for conventions), differentiably.

    Culling, as the reference: view z <= 0.2, zero determinant of the dilated 2D covariance, and a
    3-sigma square (radius ``ceil(3 sqrt(lambda_max))``) that touches no 16x16 tile of the image.
    J's x/z and y/z are clamped to 1.3 tan(fov / 2) (the projected mean itself is not clamped).

    Args:
        splats: N Gaussians on the CPU, float32 or float64.
        camera: the view.
        sh_degree: SH degree to evaluate (default: all of ``splats.sh``).
        antialiased: multiply opacities by sqrt(det(S2D) / det(S2D + 0.3 I)).
    """
    degree = splats.sh_degree if sh_degree is None else sh_degree
    w2c = np.ascontiguousarray(camera.world_to_camera[:3], dtype=np.float64)
    camera_args = (
        (degree + 1) ** 2, w2c, np.ascontiguousarray(camera.center, dtype=np.float64),
        np.array([camera.fx, camera.fy, camera.cx, camera.cy]), camera.width, camera.height, bool(antialiased),
    )
    outs = _ProjectCPU.apply(splats.means, splats.quats, splats.log_scales, splats.opacity_logits, splats.sh,
                             camera_args)
    return Projected(*outs)
