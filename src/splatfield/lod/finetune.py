"""Self-distillation: a decimated scene refined through the differentiable renderer so that its renders match
the original's, with no photos.

The targets are renders of the original from the codec's fine-tuning views
(:func:`splatfield.compress.finetune.training_cameras`: orbits at three elevations, staggered from the views
``compare`` measures with, plus any given cameras). Every field of the decimated Gaussians is learnt with Adam
on the L1 error of one random view per step, at a tenth of graphdeco-inria's initial learning rates (the
position's relative to the scene's extent): a short run starts from a good scene, and at the full rates Adam's
first steps move every value by a whole step (on a validation scene at 49 dB, 100 steps cost 4 dB; at a
tenth, 150 steps gained 0.3 dB there, 0.7 dB at 41 dB and 1.3 dB at 33 dB).

A scene that decimation already left nearly lossless (60-80 dB) can still come out worse (Adam's noise is
larger than what is left to gain), so the result is kept only if its mean L1 error over every training view
is below the input's; otherwise the input is returned. That check uses the training views only.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
import torch
from torch import Tensor

from ..camera import Camera
from ..compress.finetune import training_cameras
from ..orbit import robust_bounds
from ..splats import FIELD_NAMES, Splats

# graphdeco-inria's initial learning rates: positions (times the scene's extent), SH DC and rest, opacity
# logits, log-scales, quaternions; self-distillation runs at RATE_FACTOR of them
LEARNING_RATES = {"means": 1.6e-4, "sh_dc": 2.5e-3, "sh_rest": 2.5e-3 / 20, "opacity_logits": 0.05,
                  "log_scales": 5e-3, "quats": 1e-3}
RATE_FACTOR = 0.1
LOGIT_LIMIT = 16.0  # opacities of exactly 1 (logit +inf) have no gradient: they start at sigmoid(16)


def self_distill(splats: Splats, original: Splats, steps: int, cameras: Sequence[Camera] = (),
                 targets: list[Tensor] | None = None, views: Sequence[Camera] | None = None, seed: int = 0,
                 lr_scale: float = 1.0, on_step: Callable[[int, float], None] | None = None) -> Splats:
    """``splats`` after ``steps`` Adam steps matching the renders of ``original``.

    Args:
        splats: the scene to refine (e.g. a decimated ``original``); extras are kept unchanged.
        original: the scene whose renders are the targets.
        cameras: extra training views beside the orbit ones.
        targets: the original's renders of the training views (computed when None).
        views: the training views; default ``training_cameras(original, cameras)``.
        lr_scale: multiplies every learning rate (RATE_FACTOR x graphdeco-inria's).
        on_step: called with (step, loss) after each step.

    Returns the refined splats (float32 on the CPU), or ``splats`` unchanged when ``steps`` is 0, the loss
    stops being finite, or the refined splats match the targets no better than ``splats`` (mean L1 error over
    every training view).
    """
    if steps < 0:
        raise ValueError(f"fine-tuning steps must be >= 0, got {steps}")
    if steps == 0 or len(splats) == 0:
        return splats
    from ..render import render

    cams = list(views) if views is not None else training_cameras(original, cameras)
    if targets is None:
        with torch.no_grad():
            targets = [render(original, c).rgb.clamp(0, 1) for c in cams]
    if len(targets) != len(cams):
        raise ValueError(f"got {len(targets)} target renders for {len(cams)} training views")
    s = splats.detach().to("cpu", torch.float32)
    lo, hi = robust_bounds(original.means)
    extent = max(float(np.linalg.norm(hi - lo)), 1e-6)
    params = {
        "means": s.means.clone(), "quats": s.quats.clone(), "log_scales": s.log_scales.clone(),
        "opacity_logits": s.opacity_logits.clamp(-LOGIT_LIMIT, LOGIT_LIMIT), "sh_dc": s.sh[:, :1].clone(),
        "sh_rest": s.sh[:, 1:].clone(),
    }
    for p in params.values():
        p.requires_grad_(True)
    rates = {**LEARNING_RATES, "means": LEARNING_RATES["means"] * extent}
    opt = torch.optim.Adam([{"params": [p], "lr": rates[k] * RATE_FACTOR * lr_scale} for k, p in params.items()],
                           eps=1e-15)
    g = torch.Generator().manual_seed(seed)

    def current() -> Splats:
        return Splats(means=params["means"], quats=params["quats"], log_scales=params["log_scales"],
                      opacity_logits=params["opacity_logits"], sh=torch.cat([params["sh_dc"], params["sh_rest"]], 1))

    for step in range(steps):
        v = int(torch.randint(len(cams), (1,), generator=g))
        loss = (render(current(), cams[v]).rgb - targets[v]).abs().mean()
        if not math.isfinite(float(loss.detach())):
            return splats
        opt.zero_grad()
        loss.backward()
        opt.step()
        if on_step is not None:
            on_step(step, float(loss.detach()))
    with torch.no_grad():
        out = current().detach()
    if not all(torch.isfinite(getattr(out, f)).all() for f in FIELD_NAMES):
        return splats
    if _mean_error(out, cams, targets) >= _mean_error(s, cams, targets):
        return splats
    return out.replace(extras=dict(splats.extras)) if splats.extras else out


def _mean_error(splats: Splats, cams: Sequence[Camera], targets: Sequence[Tensor]) -> float:
    """Mean L1 error of ``splats``' renders against ``targets`` over all of ``cams``."""
    from ..render import render

    with torch.no_grad():
        errors = [float((render(splats, c).rgb - t).abs().mean()) for c, t in zip(cams, targets, strict=True)]
    return sum(errors) / len(errors)
