"""Scene statistics for `splatfield info`."""

from __future__ import annotations

import numpy as np
import torch

from .orbit import robust_bounds
from .splats import Splats


def _stats(t: torch.Tensor) -> dict[str, float]:
    a = t.detach().cpu().double()
    finite = a[torch.isfinite(a)]
    if finite.numel() == 0:
        return {"min": float("nan"), "median": float("nan"), "mean": float("nan"), "max": float("nan")}
    q = torch.quantile(finite[:: max(1, finite.numel() // 1_000_000)], torch.tensor([0.0, 0.5, 1.0], dtype=a.dtype))
    return {"min": float(q[0]), "median": float(q[1]), "mean": float(finite.mean()), "max": float(q[2])}


def summarize(splats: Splats, format: str | None = None) -> dict:
    """A JSON-ready summary: count, SH degree, format, bounds, opacity and scale statistics."""
    n = len(splats)
    info: dict = {"count": n, "sh_degree": splats.sh_degree, "format": format}
    if n == 0:
        return info
    means = splats.means.detach().cpu()
    lo, hi = robust_bounds(means)
    info["bounds"] = {
        "min": means.min(0).values.tolist(), "max": means.max(0).values.tolist(),
        "robust_min": lo.tolist(), "robust_max": hi.tolist(),
        "robust_extent": float(np.linalg.norm(hi - lo)),
    }
    opac = splats.opacities.detach()
    info["opacity"] = _stats(opac)
    info["opacity"]["fraction_below_1_255"] = float((opac < 1 / 255).float().mean())
    info["opacity"]["fraction_exactly_1"] = float((opac == 1).float().mean())
    info["scale"] = _stats(splats.scales.detach().max(-1).values)
    ls = splats.log_scales.detach()
    info["log_flatness"] = _stats(ls.min(-1).values - ls.max(-1).values)
    return info
