"""Image quality metrics: PSNR, SSIM (graphdeco-compatible) and LPIPS (AlexNet, v0.1).

All take channel-last images of shape (..., H, W, 3) (also (H, W, 3)), floats in [0, 1], as the
renderer outputs them, and return one value per image: a tensor of shape ``a.shape[:-3]``.
"""

from __future__ import annotations

from .image import psnr, ssim
from .perceptual import LPIPS, LPIPSWeightsNotFound, lpips, lpips_network
from .report import image_metrics

__all__ = ["psnr", "ssim", "lpips", "image_metrics", "LPIPS", "LPIPSWeightsNotFound", "lpips_network"]
