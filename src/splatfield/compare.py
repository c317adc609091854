"""Render two scenes from the same cameras and measure how alike they look."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import torch

from .camera import Camera
from .splats import Splats

PSNR_CAP_DB = 100.0  # identical renders would give +inf, which JSON cannot carry


@dataclass
class Comparison:
    """Per-view and mean PSNR / SSIM / LPIPS of scene B's renders against scene A's."""

    psnr: float
    ssim: float
    lpips: float
    views: list[dict] = field(default_factory=list)
    renders_a: list[torch.Tensor] = field(default_factory=list, repr=False)
    renders_b: list[torch.Tensor] = field(default_factory=list, repr=False)

    def to_dict(self) -> dict:
        return {"psnr": self.psnr, "ssim": self.ssim, "lpips": self.lpips, "views": self.views}


def compare_scenes(
    a: Splats,
    b: Splats,
    cameras: Sequence[Camera],
    background: Sequence[float] = (0.0, 0.0, 0.0),
    keep_renders: bool = False,
    on_view: Callable[[int], None] | None = None,
) -> Comparison:
    """Render ``a`` and ``b`` from every camera and compare the images.

    Both scenes are rendered by the same renderer with their full SH and the same background;
    PSNR is averaged over views in dB (the convention of 3DGS papers) and capped at
    ``PSNR_CAP_DB`` for identical images. ``on_view(i)`` is called after each view (progress).
    """
    from . import metrics
    from .render import render

    if not cameras:
        raise ValueError("compare_scenes needs at least one camera")
    views, ra, rb = [], [], []
    for i, cam in enumerate(cameras):
        with torch.no_grad():
            img_a = render(a, cam, background=background).rgb.clamp(0, 1)
            img_b = render(b, cam, background=background).rgb.clamp(0, 1)
        p = float(metrics.psnr(img_b, img_a))
        views.append({
            "name": cam.name or f"view_{i:03d}",
            "psnr": min(p, PSNR_CAP_DB) if not math.isnan(p) else p,
            "ssim": float(metrics.ssim(img_b, img_a)),
            "lpips": float(metrics.lpips(img_b, img_a)),
        })
        if keep_renders:
            ra.append(img_a)
            rb.append(img_b)
        if on_view is not None:
            on_view(i)

    def mean(key: str) -> float:
        return sum(v[key] for v in views) / len(views)

    return Comparison(mean("psnr"), mean("ssim"), mean("lpips"), views, ra, rb)
