"""CUDA backend: gsplat's ``rasterization`` called with splatfield's conventions."""

from __future__ import annotations

import importlib.util

import torch
from torch import Tensor

from ..camera import Camera
from ..splats import Splats
from .projection import EPS2D, NEAR_PLANE, TILE_SIZE


def gsplat_available() -> bool:
    """Whether the ``gsplat`` package can be imported (it is not imported here)."""
    return importlib.util.find_spec("gsplat") is not None


def render_gsplat(
    splats: Splats, camera: Camera, background: Tensor, sh_degree: int, antialiased: bool
) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor | None]:
    """Render with gsplat on the splats' CUDA device.

    gsplat's depth mode "D" is the same alpha-weighted sum of view-space z as the CPU backend.
    Differences left to gsplat: it bounds each Gaussian by an opacity-aware 3.33-sigma box instead of
    the reference's 3-sigma square, which changes only contributions below the 1/255 alpha floor.

    Returns:
        rgb (H, W, 3), alpha (H, W), depth (H, W), radii (N,) int32 (0 where culled), and gsplat's (1, N, 2)
        projected means (None for zero splats), whose gradient densification reads.
    """
    device = splats.device
    if len(splats) == 0:  # gsplat's kernels are not written for zero Gaussians
        h, w = camera.height, camera.width
        bg = background.to(device=device, dtype=splats.dtype)
        zeros = torch.zeros(h, w, dtype=splats.dtype, device=device)
        return (bg.expand(h, w, 3).clone(), zeros, zeros.clone(), torch.zeros(0, dtype=torch.int32, device=device),
                None)
    from gsplat import rasterization

    dtype = torch.float32  # gsplat's kernels are float32-only
    viewmat = torch.as_tensor(camera.world_to_camera, dtype=dtype, device=device)[None]
    ks = torch.as_tensor(camera.intrinsics, dtype=dtype, device=device)[None]
    colors, alphas, meta = rasterization(
        means=splats.means.to(dtype),
        quats=splats.quats.to(dtype),
        scales=splats.log_scales.to(dtype).exp(),
        opacities=torch.sigmoid(splats.opacity_logits.to(dtype)),
        colors=splats.sh.to(dtype),
        viewmats=viewmat,
        Ks=ks,
        width=camera.width,
        height=camera.height,
        near_plane=NEAR_PLANE,
        radius_clip=0.0,
        eps2d=EPS2D,
        sh_degree=sh_degree,
        packed=False,
        tile_size=TILE_SIZE,
        backgrounds=background.to(device=device, dtype=dtype)[None],
        render_mode="RGB+D",
        rasterize_mode="antialiased" if antialiased else "classic",
    )
    radii = meta["radii"][0]
    if radii.ndim == 2:  # gsplat >= 1.5 reports (x, y) radii
        radii = radii.amax(-1)
    out_dtype = splats.dtype
    return (colors[0, ..., :3].to(out_dtype), alphas[0, ..., 0].to(out_dtype), colors[0, ..., 3].to(out_dtype),
            radii.to(torch.int32), meta["means2d"])
