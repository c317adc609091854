"""All three metrics of an image pair at once, as the 3DGS evaluation reports them."""

from __future__ import annotations

from typing import Any

from .image import psnr, ssim
from .perceptual import lpips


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
