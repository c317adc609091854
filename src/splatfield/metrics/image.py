"""PSNR and SSIM for channel-last images, compatible with the 3DGS (graphdeco-inria) evaluation.

Images are float tensors (or arrays) of shape (..., H, W, C) with values in [0, 1], as the renderer
outputs them; every leading dimension is a batch dimension and the result has shape ``a.shape[:-3]``
(a 0-dim tensor for a single image). Both metrics are differentiable.
"""

from __future__ import annotations

import math
from typing import Any

import torch
import torch.nn.functional as F

_SSIM_WINDOW = 11
_SSIM_SIGMA = 1.5
_SSIM_K1 = 0.01
_SSIM_K2 = 0.03


def as_image_pair(a: Any, b: Any, channels: int | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Both images as floating tensors of one dtype and device, after checking their shapes agree.

    Args:
        a, b: (..., H, W, C) tensors or arrays.
        channels: the required C, or None for any.
    """
    a, b = torch.as_tensor(a), torch.as_tensor(b)
    if a.shape != b.shape:
        raise ValueError(f"images differ in shape: {tuple(a.shape)} vs {tuple(b.shape)}")
    if a.ndim < 3:
        raise ValueError(f"expected channel-last images (..., H, W, C), got shape {tuple(a.shape)}")
    if channels is not None and a.shape[-1] != channels:
        raise ValueError(f"expected {channels} channels in the last dimension, got shape {tuple(a.shape)}")
    if a.shape[-3] == 0 or a.shape[-2] == 0:
        raise ValueError(f"empty image, shape {tuple(a.shape)}")
    dtype = torch.promote_types(a.dtype, b.dtype)
    if not dtype.is_floating_point:
        # integer images are ambiguous (0-255 or 0-1?): make the caller say which
        raise TypeError(f"expected floating-point images in [0, 1], got {a.dtype} and {b.dtype}")
    return a.to(dtype), b.to(device=a.device, dtype=dtype)


def psnr(a: Any, b: Any, data_range: float = 1.0) -> torch.Tensor:
    """Peak signal-to-noise ratio in dB, ``10 log10(data_range^2 / MSE)`` per image.

    The MSE is taken over all pixels and channels of each image (as graphdeco's ``utils/image_utils.psnr``).
    Identical images have MSE 0 and give ``inf``; averaging a batch that contains one then gives ``inf``
    too, which is the honest answer (filter with ``torch.isfinite`` if that is not wanted).

    Args:
        a, b: (..., H, W, C) images in [0, data_range].

    Returns:
        (...) tensor of PSNR values.
    """
    a, b = as_image_pair(a, b)
    mse = (a - b).square().mean(dim=(-3, -2, -1))
    # log10(0) = -inf, so identical images give +inf without a special case
    return 20 * math.log10(data_range) - 10 * torch.log10(mse)


def _gaussian_window(size: int, sigma: float, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """(size,) normalised 1-D Gaussian centred on the middle tap."""
    x = torch.arange(size, dtype=torch.float64) - size // 2
    g = torch.exp(-(x**2) / (2 * sigma**2))
    return (g / g.sum()).to(dtype=dtype, device=device)


def ssim(a: Any, b: Any, data_range: float = 1.0) -> torch.Tensor:
    """Structural similarity (Wang et al. 2004) with the conventions of the 3DGS evaluation.

    An 11x11 Gaussian window (sigma 1.5), K1 = 0.01, K2 = 0.03, each channel filtered separately, and
    the SSIM map averaged over all pixels and channels. Filtering is 'same' size with zero padding
    (the image is treated as 0 outside), exactly as graphdeco-inria's ``utils/loss_utils.ssim`` which the
    3DGS paper and most papers after it report. This differs slightly, near the borders only, from the
    valid-filtering SSIM of torchmetrics / pytorch-msssim / skimage (``gaussian_weights=True``), which
    ignores the 5-pixel border: expect differences in the third decimal on small images.

    Args:
        a, b: (..., H, W, C) images in [0, data_range].

    Returns:
        (...) tensor of SSIM values (1 for identical images).
    """
    a, b = as_image_pair(a, b)
    lead, (h, w, c) = a.shape[:-3], a.shape[-3:]
    # (N*C, 1, H, W) planes, with the five filtered quantities stacked as a batch for one pass
    x = a.reshape(-1, h, w, c).permute(0, 3, 1, 2).reshape(-1, 1, h, w)
    y = b.reshape(-1, h, w, c).permute(0, 3, 1, 2).reshape(-1, 1, h, w)
    n = x.shape[0]
    # planes as the channels of one grouped (depthwise) convolution: several times faster on CPU than a
    # batch of single-channel planes
    stack = torch.cat([x, y, x * x, y * y, x * y], dim=0).view(1, 5 * n, h, w)
    g = _gaussian_window(_SSIM_WINDOW, _SSIM_SIGMA, a.dtype, a.device)
    pad = _SSIM_WINDOW // 2
    # the 2-D window is separable; two 1-D zero-padded passes equal the 2-D zero-padded convolution
    stack = F.conv2d(stack, g.view(1, 1, 1, -1).expand(5 * n, 1, 1, -1), padding=(0, pad), groups=5 * n)
    stack = F.conv2d(stack, g.view(1, 1, -1, 1).expand(5 * n, 1, -1, 1), padding=(pad, 0), groups=5 * n)
    mu_x, mu_y, e_xx, e_yy, e_xy = stack.view(5 * n, 1, h, w).split(n, dim=0)
    var_x = e_xx - mu_x * mu_x
    var_y = e_yy - mu_y * mu_y
    cov = e_xy - mu_x * mu_y
    c1 = (_SSIM_K1 * data_range) ** 2
    c2 = (_SSIM_K2 * data_range) ** 2
    ssim_map = ((2 * mu_x * mu_y + c1) * (2 * cov + c2)) / ((mu_x**2 + mu_y**2 + c1) * (var_x + var_y + c2))
    return ssim_map.reshape(-1, c * h * w).mean(dim=1).reshape(lead)
