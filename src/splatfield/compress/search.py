"""``--target-psnr``: the smallest file at a fidelity, by a search over the codec's one quality knob.

Every probe quantises the scene at a quality, decodes it (the encoder's exact prediction of the decoded file)
and measures it the way ``splatfield compare`` does: the mean over the same views of the per-view PSNR of
the decoded scene's renders against the original's (clamped to [0, 1], capped at 100 dB), and, where a
bound is set, the mean LPIPS. PSNR rises by about 6 dB per unit of quality; the search brackets the target by
secant steps from a first guess, then bisects the bracket down to ``tolerance`` quality units (0.05: about 0.3 dB,
a 1-2% change in size) and returns the lowest quality that passed.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import torch
from torch import Tensor

from ..camera import Camera
from ..compare import PSNR_CAP_DB
from ..splats import Splats

PLATEAU_DB = 0.25  # an unreachable target settles for the lowest quality this close to the best PSNR seen
DB_PER_QUALITY = 6.0  # a unit of quality halves every step: about 6 dB where errors are quadratic


@dataclass
class Probe:
    """One measured quality: ``psnr`` (mean over views), ``lpips`` (None when not measured), whether it met
    the target, whether the scene measured was fine-tuned, the pruning offset it was quantised with, and
    whether it was a screening probe (half the views, PSNR only: the pruning offset's choice); fine-tuned probes
    also carry their streams' ``bytes``."""

    quality: float
    psnr: float
    lpips: float | None
    passed: bool
    finetuned: bool = False
    prune_offset: float = 0.0
    screening: bool = False
    bytes: int | None = None


@dataclass
class Fidelity:
    """Renders of a scene and the metrics of a decoded version against it (as `compare` computes them)."""

    cameras: list[Camera]
    reference: list[Tensor]
    probes: list[Probe] = field(default_factory=list)


def render_all(splats: Splats, cameras: Sequence[Camera]) -> list[Tensor]:
    """Renders clamped to [0, 1] (what `compare` measures), one per camera."""
    from ..render import render

    with torch.no_grad():
        return [render(splats, cam).rgb.clamp(0, 1) for cam in cameras]


def mean_psnr(images: Sequence[Tensor], reference: Sequence[Tensor]) -> float:
    """Mean over views of the per-view PSNR, each capped at PSNR_CAP_DB (compare's aggregate)."""
    from .. import metrics

    return sum(min(float(metrics.psnr(a, b)), PSNR_CAP_DB) for a, b in zip(images, reference, strict=True)) \
        / len(reference)


def mean_lpips(images: Sequence[Tensor], reference: Sequence[Tensor]) -> float:
    from .. import metrics

    return sum(float(metrics.lpips(a, b)) for a, b in zip(images, reference, strict=True)) / len(reference)


def search_quality(decode_at: Callable[[float], Splats], fidelity: Fidelity, target_psnr: float,
                   max_lpips: float | None = None, start: float = 0.0, tolerance: float = 0.05,
                   lowest: float = -8.0, highest: float = 8.0, max_probes: int = 12,
                   known: tuple[float, float, list[Tensor]] | None = None,
                   on_probe: Callable[[Probe], None] | None = None) -> tuple[float, list[Tensor]]:
    """The lowest quality in [lowest, highest] whose decoded scene meets the target, and its renders.

    Args:
        decode_at: quality -> the decoded scene at that quality.
        fidelity: the views and the original's renders; every probe is appended to ``fidelity.probes``.
        target_psnr: mean PSNR (dB) to reach. max_lpips: and mean LPIPS to stay under, if given.
        start: first quality tried.
        known: (a failing quality, a passing one above it, the passing one's renders) already measured: the
            search bisects between them (``start`` is not used).

    Returns:
        (quality, renders of the scene at that quality). When no quality meets the target (a scene whose
        fidelity levels off below it), the lowest probed quality within PLATEAU_DB of the best PSNR measured,
        and its renders: higher qualities would only add bytes (the caller reports the fidelity reached).
    """
    best: tuple[float, list[Tensor]] | None = None  # the lowest passing quality so far
    lo, hi = lowest, highest  # lo: known (or assumed) to fail, hi: known (or assumed) to pass
    lo_known = hi_known = False
    q = min(max(start, lowest), highest)
    if known is not None:
        lo, hi, images = known
        lo_known = hi_known = True
        best = (hi, images)
        q = (lo + hi) / 2
        if hi - lo <= tolerance:
            return best
    fallback: tuple[float, list[Tensor]] | None = None
    for _ in range(max_probes):
        images = render_all(decode_at(q), fidelity.cameras)
        psnr = mean_psnr(images, fidelity.reference)
        lp = None
        ok = psnr >= target_psnr
        if ok and max_lpips is not None:
            lp = mean_lpips(images, fidelity.reference)
            ok = lp <= max_lpips
        probe = Probe(q, psnr, lp, ok)
        fidelity.probes.append(probe)
        if on_probe is not None:
            on_probe(probe)
        if q == highest:
            fallback = (q, images)
        if ok:
            if best is None or q < best[0]:
                best = (q, images)
            hi, hi_known = q, True
        else:
            lo, lo_known = q, True
        if hi_known and lo_known and hi - lo <= tolerance:
            break
        if ok and q <= lowest or not ok and q >= highest:
            break
        if hi_known and lo_known:
            q = (lo + hi) / 2
            continue
        # not bracketed yet: a secant step towards the target, at least a quarter unit and at most three; a
        # probe that reached the PSNR but not the LPIPS bound steps up by half a unit
        gap = abs(target_psnr - psnr) / DB_PER_QUALITY if math.isfinite(psnr) else 1.0
        if not ok and psnr >= target_psnr:
            gap = 0.5
        step = min(max(1.2 * gap, 0.25), 3.0)
        q = min(max(q - step if ok else q + step, lowest), highest)
    if best is not None:
        return best
    if fallback is None:
        fallback = (highest, render_all(decode_at(highest), fidelity.cameras))
        fidelity.probes.append(Probe(highest, mean_psnr(fallback[1], fidelity.reference), None, False))
    top = max(p.psnr for p in fidelity.probes)
    q = min(p.quality for p in fidelity.probes if p.psnr >= top - PLATEAU_DB)
    return (q, render_all(decode_at(q), fidelity.cameras)) if q != fallback[0] else fallback
