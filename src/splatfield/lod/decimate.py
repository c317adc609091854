"""``decimate``: a scene of exactly n splats that renders like the original.

1. Every splat's significance: the sum of alpha x transmittance over the pixels of 24 orbit views at three
   elevations (:mod:`splatfield.compress.significance`, at 320x240: a quarter of the pixels at little loss). It
   is what each splat contributes to the images, occlusion included, which no view-independent weight knows.
2. Three candidates, each removing its share d of the splats to go (:data:`DELETION_SHARES`) by deleting the
   least significant, and the rest by merging. Before either, splats contributing less than
   :data:`NEGLIGIBLE` of the mean significance are deleted, least first (at most as many as the count asks
   to remove): merging them would move their neighbours for nothing. The merging is pairwise, cheapest first
   (:func:`splatfield.lod.pairwise.merge_pairwise`), with the significance as the cost's mass and as the
   moment-matching shares, until n remain. d = 0 merges all the rest; d = 1 is pruning by significance.
3. The candidate whose renders are closest to the original's (mean squared error) on every third
   significance view is kept: where the scene has splats that vanish without a trace (hidden, redundant),
   deleting them beats merging, elsewhere merging wins; no one share does best on every validation scene
   (docs/LOD.md).
4. Optionally ``finetune_steps`` of self-distillation against the original's renders
   (:func:`splatfield.lod.finetune.self_distill`).

Method ``"kd"`` instead cuts Hierarchical 3DGS's median-split tree (:mod:`splatfield.lod.kdtree`) at n
nodes; on the validation scenes it scores below the pairwise merging (docs/LOD.md), which is the default.
"""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Callable, Sequence

import numpy as np
import torch

from ..camera import Camera
from ..compress.significance import global_significance, significance_cameras
from ..render import render
from ..splats import Splats
from .finetune import self_distill
from .kdtree import build_kd_tree
from .pairwise import merge_pairwise

METHODS = ("pairwise", "kd")
SIGNIFICANCE_VIEWS = 24
SIGNIFICANCE_SIZE = (320, 240)
NEGLIGIBLE = 0.03  # of the mean significance; chosen on the validation scenes (docs/LOD.md)
DELETION_SHARES = (0.0, 0.5, 1.0)  # of the removal done by deletion; the candidates, chosen on the validation scenes
SELECTION_STRIDE = 3  # the candidates are compared on every third significance view

ProgressCallback = Callable[[str, int, int], None]


def target_count(spec: str | int | float, total: int) -> int:
    """The splat count that ``spec`` asks for out of ``total``: an int (or its text, "50000") or a percentage
    ("25%", rounded to the nearest count), as splat-transform's ``--decimate n|n%``.

    Raises:
        ValueError: not a count or a percentage, or outside 0..total.
    """
    text = str(spec).strip()
    match = re.fullmatch(r"(\d+(?:\.\d*)?|\.\d+)\s*%", text)
    if match:
        percent = float(match.group(1))
        if percent > 100:
            raise ValueError(f"a decimation percentage must be in 0..100, got {text}")
        return int(round(percent / 100 * total))
    if not re.fullmatch(r"\d+", text):
        raise ValueError(f"expected a splat count or a percentage such as 50000 or 25%, got {spec!r}")
    n = int(text)
    if n > total:
        raise ValueError(f"cannot decimate {total} splats to {n}: the count must be at most {total}")
    return n


def significance_views(splats: Splats, cameras: Sequence[Camera] = ()) -> list[Camera]:
    """The views decimation weighs: :data:`SIGNIFICANCE_VIEWS` orbit views at :data:`SIGNIFICANCE_SIZE`, then
    ``cameras``."""
    return significance_cameras(splats, SIGNIFICANCE_VIEWS, *SIGNIFICANCE_SIZE, cameras)


def significance(splats: Splats, cameras: Sequence[Camera] = (),
                 on_view: Callable[[int], None] | None = None) -> np.ndarray:
    """(N,) every splat's summed alpha x transmittance over the significance views (and ``cameras``)."""
    return global_significance(splats, significance_views(splats, cameras), on_view)


def decimate(splats: Splats, n: int, finetune_steps: int = 0, method: str = "pairwise",
             cameras: Sequence[Camera] = (), seed: int = 0, on_progress: ProgressCallback | None = None) -> Splats:
    """A scene of exactly ``n`` Gaussians standing for ``splats`` (see the module docstring).

    Args:
        splats: N Gaussians; extras are dropped (a merged Gaussian has no value for a label or a mask).
        n: the count, 0..N (:func:`target_count` turns "25%" into one); N returns ``splats`` unchanged.
        finetune_steps: steps of self-distillation after merging (0: none).
        method: "pairwise" (progressive merging, the default) or "kd" (a cut of the median-split tree).
        cameras: views to weigh beside the orbit ones (significance and fine-tuning).
        seed: the fine-tuning's choice of views.
        on_progress: called with (stage, done, total) as the work goes: stages "significance", "merging",
            "fine-tuning".

    Raises:
        ValueError: ``n`` outside 0..N, an unknown method or negative steps.
        SplatValidationError: NaN / Inf in ``splats``.
    """
    if method not in METHODS:
        raise ValueError(f"unknown decimation method {method!r}; choose one of {', '.join(METHODS)}")
    if not isinstance(n, (int, np.integer)) or isinstance(n, bool) or not 0 <= n <= len(splats):
        raise ValueError(f"cannot decimate {len(splats)} splats to {n!r}: the count must be in 0..{len(splats)}")
    if finetune_steps < 0:
        raise ValueError(f"fine-tuning steps must be >= 0, got {finetune_steps}")
    splats.validate()
    if n == len(splats):
        return splats
    if n == 0:
        return Splats.empty(splats.sh_degree, splats.device, splats.dtype)
    progress = on_progress or (lambda stage, done, total: None)
    source = splats.detach().to("cpu").without_extras()
    n_views = SIGNIFICANCE_VIEWS + len(cameras)
    progress("significance", 0, n_views)
    cams = significance_views(source, cameras)
    sig = global_significance(source, cams, lambda i: progress("significance", i + 1, n_views))
    views = cams[::SELECTION_STRIDE]
    with torch.no_grad():
        references = [render(source, c).rgb.clamp(0, 1) for c in views]

    def error(candidate: Splats) -> float:
        with torch.no_grad():
            return sum(float(((render(candidate, c).rgb.clamp(0, 1) - r) ** 2).mean())
                       for c, r in zip(views, references, strict=True))

    best, best_error, tried = source, math.inf, set()
    for i, share in enumerate(DELETION_SHARES):
        keep = _deleted(sig, len(source) - n, share)
        if keep.tobytes() in tried:  # the negligible splats alone reached this share
            continue
        tried.add(keep.tobytes())
        merging = functools.partial(progress, f"merging ({i + 1} of {len(DELETION_SHARES)})")
        candidate = _merged(source[torch.from_numpy(keep)], sig[keep], n, method, merging)
        e = error(candidate)
        if e < best_error:
            best, best_error = candidate, e
    out = best
    if finetune_steps:
        progress("fine-tuning", 0, finetune_steps)
        out = self_distill(out, source, finetune_steps, cameras, seed=seed,
                           on_step=lambda step, _: progress("fine-tuning", step + 1, finetune_steps))
    return out.to(splats.device, splats.dtype)


def _merged(kept: Splats, kept_sig: np.ndarray, n: int, method: str,
            on_progress: Callable[[int, int], None]) -> Splats:
    """``kept`` merged down to ``n`` Gaussians by ``method``, the significance as mass."""
    if len(kept) == n:
        return kept
    if method == "pairwise":
        tree = merge_pairwise(kept, target=n, mass=kept_sig, on_progress=on_progress)
        return tree.splats(tree.roots, dtype=kept.dtype)
    tree = build_kd_tree(kept, mass=kept_sig)
    on_progress(len(kept) - n, len(kept) - n)
    return tree.splats(tree.frontier(n), dtype=kept.dtype)


def _deleted(sig: np.ndarray, removable: int, share: float) -> np.ndarray:
    """(N,) keep-mask of one candidate: the negligible splats (:func:`_without_negligible`) deleted, then more of
    the least significant until ``share`` of ``removable`` are."""
    keep = _without_negligible(sig, removable)
    more = int(round(share * removable)) - int((~keep).sum())
    if more > 0:
        order = np.argsort(sig, kind="stable")
        keep[order[keep[order]][:more]] = False
    return keep


def _without_negligible(sig: np.ndarray, removable: int, fraction: float = NEGLIGIBLE) -> np.ndarray:
    """(N,) keep-mask without the splats below ``fraction`` x the mean significance, least first, at most
    ``removable`` of them."""
    low = np.flatnonzero(sig < fraction * sig.mean()) if len(sig) else np.zeros(0, dtype=np.int64)
    low = low[np.argsort(sig[low], kind="stable")][:removable]
    keep = np.ones(len(sig), dtype=bool)
    keep[low] = False
    return keep
