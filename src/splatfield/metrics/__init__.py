"""Image quality metrics: PSNR, SSIM (graphdeco-compatible) and LPIPS (AlexNet, v0.1).

All take channel-last images of shape (..., H, W, 3) (also (H, W, 3)), floats in [0, 1], as the
renderer outputs them, and return one value per image: a tensor of shape ``a.shape[:-3]``.
"""

from __future__ import annotations

from typing import Any

from .image import psnr, ssim
from .perceptual import LPIPS, LPIPSWeightsNotFound, lpips, lpips_network


def image_metrics(a: Any, b: Any) -> dict[str, float]:
    """PSNR, SSIM and LPIPS of ``a`` against ``b``, each averaged over the images of a batch.

    Per-image values are averaged, as the 3DGS evaluation does (so PSNR is the mean of per-image PSNRs,
    ``inf`` if any pair is identical).

    Args:
        a, b: (..., H, W, 3) images in [0, 1].

    Returns:
        ``{"psnr": dB, "ssim": ..., "lpips": ...}`` as Python floats.
    """
    return {
        "psnr": float(psnr(a, b).detach().mean()),
        "ssim": float(ssim(a, b).detach().mean()),
        "lpips": float(lpips(a, b).detach().mean()),
    }


__all__ = ["psnr", "ssim", "lpips", "image_metrics", "LPIPS", "LPIPSWeightsNotFound", "lpips_network"]
