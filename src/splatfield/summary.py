"""Scene statistics for `splatfield info`."""

from __future__ import annotations

import os
from typing import Any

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
    return _summary(splats.sh_degree, format, splats.means.detach().cpu(), splats.opacity_logits.detach().cpu(),
                    splats.log_scales.detach().cpu())


def summarize_file(path: str | os.PathLike, format: str | None = None, chunk_size: int = 1 << 18,
                   **read_options: Any) -> dict:
    """:func:`summarize` of a scene file; PLY, compressed PLY and SPZ files are read a chunk at a time, keeping
    only the columns the summary needs (28 bytes per splat), so scenes larger than memory are summarised too."""
    from .io import detect_format, file_info, load
    from .io.streaming import STREAMING_FORMATS, iter_chunks

    fmt = format or detect_format(path)
    if fmt not in STREAMING_FORMATS:
        return summarize(load(path, fmt, **read_options), fmt)
    header = file_info(path, fmt)
    # filled in place: concatenating chunks would hold the columns twice at the end
    means, logits, log_scales = torch.empty(header.count, 3), torch.empty(header.count), torch.empty(header.count, 3)
    done = 0
    for chunk in iter_chunks(path, chunk_size, format=fmt, **read_options):
        stop = done + len(chunk)
        means[done:stop], logits[done:stop], log_scales[done:stop] = \
            chunk.means, chunk.opacity_logits, chunk.log_scales
        done = stop
    return _summary(header.sh_degree, fmt, means, logits, log_scales)


def _summary(sh_degree: int, format: str | None, means: torch.Tensor, opacity_logits: torch.Tensor,
             log_scales: torch.Tensor) -> dict:
    n = len(means)
    info: dict = {"count": n, "sh_degree": sh_degree, "format": format}
    if n == 0:
        return info
    lo, hi = robust_bounds(means)
    info["bounds"] = {
        "min": means.min(0).values.tolist(), "max": means.max(0).values.tolist(),
        "robust_min": lo.tolist(), "robust_max": hi.tolist(),
        "robust_extent": float(np.linalg.norm(hi - lo)),
    }
    opac = torch.sigmoid(opacity_logits)
    info["opacity"] = _stats(opac)
    info["opacity"]["fraction_below_1_255"] = float((opac < 1 / 255).float().mean())
    info["opacity"]["fraction_exactly_1"] = float((opac == 1).float().mean())
    info["scale"] = _stats(torch.exp(log_scales.max(-1).values))
    info["log_flatness"] = _stats(log_scales.min(-1).values - log_scales.max(-1).values)
    return info
