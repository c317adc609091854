"""Per-Gaussian contributions to a view: the sum over pixels of (weight x) alpha_i x T_i.

The colour gradient of the rasteriser is exactly this sum: a pixel's colour is sum_i c_i alpha_i T_i + T bg,
so d(sum_p w_p rgb_p) / d c_i = sum_p w_p alpha_i(p) T_i(p), where T_i is the transmittance in front of
Gaussian i. One backward pass of the compiled rasteriser therefore gives every Gaussian's contribution
(LightGaussian's "global significance" summed over views; FlashSplat's label votes with weighted pixels).
"""

from __future__ import annotations

import torch
from torch import Tensor

from ..camera import Camera
from ..splats import Splats
from .projection import project_gaussians
from .rasterize import rasterize_gaussians


def contributions(splats: Splats, camera: Camera, pixel_weights: Tensor | None = None) -> Tensor:
    """Sum over the pixels of ``camera``'s image of ``pixel_weights * alpha_i * T_i``, per Gaussian.

    Args:
        splats: N Gaussians on the CPU.
        camera: the view (its full image).
        pixel_weights: (H, W) weight of each pixel; None weighs every pixel 1 (the Gaussian's share of the
            image's accumulated opacity: the values then sum to ``render(...).alpha.sum()``).

    Returns:
        (N,) float64, zero for Gaussians the view culls or never blends.
    """
    h, w = camera.height, camera.width
    weights = torch.ones(h, w, dtype=torch.float64) if pixel_weights is None else pixel_weights.to(torch.float64)
    if weights.shape != (h, w):
        raise ValueError(f"pixel_weights has shape {tuple(weights.shape)}, expected ({h}, {w})")
    with torch.no_grad():
        proj = project_gaussians(splats.detach(), camera, sh_degree=0)
    colors = torch.zeros(len(splats), 3, dtype=torch.float64, requires_grad=True)
    out = rasterize_gaussians(proj.means2d, proj.conics, proj.opacities, colors, proj.depths, proj.radii,
                              w, h, torch.zeros(3, dtype=torch.float64))
    (out.rgb[..., 0] * weights).sum().backward()
    assert colors.grad is not None
    return colors.grad[:, 0]
