"""The selection rule of docs/PROTOCOL.md section 5: which run of a beta sweep is shipped.

Among the runs of one model and SH degree, the shipped run is the one with the highest validation fidelity
(mean PSNR at sigma 0 over V) **among those that lose less than** ``max_loss_01`` dB at latent noise sigma
0.1 **and** less than ``max_loss_03`` dB at sigma 0.3 (both strict, as the protocol's "less than"). If no
run qualifies, the most robust run is shipped and flagged: the smallest loss at sigma 0.3, then at 0.1,
then the highest fidelity. The rule looks at nothing else (not at the other model, not at E), so the same
call picks both models' points.

A run whose scores are not finite (a failed evaluation) never qualifies and is chosen as the most robust
only when no run has finite scores; then the rule refuses (:class:`SelectionError`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from ..errors import SplatfieldError

# The latent-noise bars of docs/LATENT.md, applied on V (PROTOCOL.md section 5).
MAX_LOSS_01_DB = 1.5
MAX_LOSS_03_DB = 6.0


class SelectionError(SplatfieldError, ValueError):
    """The selection rule cannot choose: no runs, or none with finite scores, or a bad threshold."""


@dataclass(frozen=True)
class RunScore:
    """V scores of one sweep run: ``fidelity`` (dB at sigma 0) and the PSNR lost at sigma 0.1 and 0.3 (dB)."""

    name: str
    fidelity: float
    loss_01: float
    loss_03: float

    @property
    def finite(self) -> bool:
        return all(math.isfinite(v) for v in (self.fidelity, self.loss_01, self.loss_03))


@dataclass(frozen=True)
class Selection:
    """The shipped run; ``qualified`` False means no run met the bars and this is the most robust one."""

    run: RunScore
    qualified: bool
    qualifying: tuple[str, ...]  # names of every run that met the bars, best fidelity first

    @property
    def note(self) -> str:
        """One line for a report: why this run was chosen."""
        if self.qualified:
            return (f"{self.run.name}: highest V fidelity ({self.run.fidelity:.2f} dB) of the "
                    f"{len(self.qualifying)} run(s) under the latent-noise bars")
        return (f"{self.run.name}: NO run met the latent-noise bars; the most robust is shipped (loses "
                f"{self.run.loss_01:.2f} dB at sigma 0.1 and {self.run.loss_03:.2f} dB at 0.3)")


def meets_bars(run: RunScore, max_loss_01: float = MAX_LOSS_01_DB, max_loss_03: float = MAX_LOSS_03_DB) -> bool:
    """Whether ``run`` loses strictly less than both bars (non-finite scores never do)."""
    return run.finite and run.loss_01 < max_loss_01 and run.loss_03 < max_loss_03


def select_shipped(runs: Sequence[RunScore], max_loss_01: float = MAX_LOSS_01_DB,
                   max_loss_03: float = MAX_LOSS_03_DB) -> Selection:
    """The run to ship of one model's sweep, by the rule in the module doc.

    Raises:
        SelectionError: ``runs`` is empty, no run has finite scores, a threshold is not finite, or two runs
            share a name (the choice would not say which one it is).
    """
    if not runs:
        raise SelectionError("select_shipped needs at least one run")
    if not (math.isfinite(max_loss_01) and math.isfinite(max_loss_03)):
        raise SelectionError(f"thresholds must be finite, got {max_loss_01!r} and {max_loss_03!r}")
    names = [r.name for r in runs]
    if len(set(names)) != len(names):
        raise SelectionError(f"run names must be unique, got {sorted(n for n in set(names) if names.count(n) > 1)}")
    finite = [r for r in runs if r.finite]
    if not finite:
        raise SelectionError(f"no run has finite scores: {', '.join(names)}")
    # Sorted by name first so that exact ties go to the same run whatever the input order.
    ordered = sorted(finite, key=lambda r: r.name)
    qualifying = sorted((r for r in ordered if meets_bars(r, max_loss_01, max_loss_03)), key=lambda r: -r.fidelity)
    if qualifying:
        return Selection(qualifying[0], True, tuple(r.name for r in qualifying))
    robust = min(ordered, key=lambda r: (r.loss_03, r.loss_01, -r.fidelity))
    return Selection(robust, False, ())


__all__ = ["MAX_LOSS_01_DB", "MAX_LOSS_03_DB", "RunScore", "Selection", "SelectionError", "meets_bars",
           "select_shipped"]
