"""Floater removal: splats that are invisible, absurdly large, or isolated in empty space.

Convention:
    - Three independent tests; a splat failing any of them is a floater:
        * faint: opacity < ``min_opacity`` (default 1/255: the renderer never blends such a splat, its alpha
          is below the 1/255 threshold everywhere, so removing it changes no pixel);
        * huge: largest standard deviation > ``max_size`` times the scene's robust extent (the diagonal of the
          2-98% quantile box of the centres, :func:`splatfield.orbit.robust_bounds`) for a splat centred in
          that box: a blob covering a quarter of the content; large splats of a far background lie outside
          the box and stay;
        * isolated: a speck (largest standard deviation at most ``speck_size`` times the scene's median) whose
          ``k``-th nearest centre is farther than ``isolation`` times the scene's median k-th neighbour
          distance *and* farther than ``reach`` times its own 3-sigma radius: small, in sparse space, and
          reaching none of its neighbours. Large sparse splats (a far background) are no specks and stay.
    - Scale-free: every threshold is relative to the scene, so a scene and its scaled copy lose the same
      splats. Neighbours come from a k-d tree (scipy's cKDTree) over the centres; memory is O(N k).
    - The defaults were chosen on generated scenes with known floaters (capture-like scenes of
      ``benchmarks/validation_scenes.py``, seeds 11, 12 and 14, and the example scene with injected floaters,
      seed 13: no false removal there), never on the shared evaluation scenes; ``benchmarks/bench_edit.py
      --floaters`` measures them on other seeds (docs/EDIT.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from scipy.spatial import cKDTree
from torch import Tensor

from ..orbit import robust_bounds
from ..splats import Splats
from .filters import delete


@dataclass(frozen=True)
class FloaterReport:
    """How many splats each test flags (a splat may fail several) and how many go in all."""

    faint: int
    huge: int
    isolated: int
    removed: int


def floater_tests(splats: Splats, min_opacity: float = 1.0 / 255.0, max_size: float = 0.25, k: int = 8,
                  isolation: float = 8.0, reach: float = 2.0, speck_size: float = 5.0) -> dict[str, Tensor]:
    """The three tests of the module's convention: name -> (N,) bool, true for a floater by that test."""
    if not 0 <= min_opacity <= 1:
        raise ValueError(f"min_opacity must be in [0, 1], got {min_opacity!r}")
    for name, value in (("max_size", max_size), ("isolation", isolation), ("reach", reach),
                        ("speck_size", speck_size)):
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    if k < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    n = len(splats)
    dev = splats.device
    faint = splats.opacities.detach() < min_opacity
    if n == 0:
        return {"faint": faint, "huge": faint.clone(), "isolated": faint.clone()}
    means = splats.means.detach().cpu().to(torch.float64).numpy()
    lo, hi = robust_bounds(means)
    extent = float(np.linalg.norm(hi - lo))
    size = splats.log_scales.detach().max(dim=1).values.exp().cpu().to(torch.float64).numpy()
    inside = ((means >= lo) & (means <= hi)).all(axis=1)
    huge = (size > max_size * extent) & inside
    isolated = np.zeros(n, dtype=bool)
    if n > k:
        dist, _ = cKDTree(means).query(means, k=k + 1, workers=torch.get_num_threads())
        kth = dist[:, k]  # column 0 is the splat itself
        typical = float(np.median(kth))
        speck = size <= speck_size * float(np.median(size))
        isolated = speck & (kth > isolation * typical) & (kth > reach * 3.0 * size)
    as_tensor = lambda a: torch.from_numpy(a).to(dev)  # noqa: E731
    return {"faint": faint, "huge": as_tensor(huge), "isolated": as_tensor(isolated)}


def floater_mask(splats: Splats, **criteria: float) -> Tensor:
    """(N,) bool: splats that fail any test of :func:`floater_tests` (keywords as there)."""
    tests = floater_tests(splats, **criteria)
    return tests["faint"] | tests["huge"] | tests["isolated"]


def remove_floaters(splats: Splats, **criteria: float) -> tuple[Splats, FloaterReport]:
    """The splats without floaters (keywords as :func:`floater_tests`), and what each test found."""
    tests = floater_tests(splats, **criteria)
    mask = tests["faint"] | tests["huge"] | tests["isolated"]
    report = FloaterReport(*(int(tests[t].sum()) for t in ("faint", "huge", "isolated")), int(mask.sum()))
    return delete(splats, mask), report
