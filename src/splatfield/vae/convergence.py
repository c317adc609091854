"""The doubling rule of docs/PROTOCOL.md section 3: is a recipe trained to convergence at S steps?

The learning-rate schedule (warm-up, cosine to 0) depends on the total steps, so "the validation loss stopped
falling" is tested by training the same recipe again with 2S steps. The recipe is *converged at S* when the
2S run improves

* its V score (mean PSNR over V's scenes, dB) by less than ``max_gain_db`` (0.2 dB), **and**
* its validation loss (last row of ``val.csv``, column ``loss``) by less than ``max_loss_drop`` (2%) of
  the S run's,

both strict. A 2S run that is worse counts as no improvement. If either improvement reaches its threshold,
the recipe needs more steps: the next test is 2S against 4S.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

from ..errors import SplatfieldError

MAX_GAIN_DB = 0.2
MAX_LOSS_DROP = 0.02


class ConvergenceError(SplatfieldError, ValueError):
    """The doubling rule got unusable inputs (non-finite scores, a non-positive loss, no val.csv rows)."""


@dataclass(frozen=True)
class Doubling:
    """Outcome of one doubling test: the gains of the 2S run over the S run and the verdict."""

    score_gain_db: float      # V score at 2S minus at S
    loss_drop: float          # (loss at S - loss at 2S) / loss at S
    converged: bool

    @property
    def note(self) -> str:
        verdict = "converged" if self.converged else "not converged: train 2S against 4S"
        return (f"{verdict} (2S gains {self.score_gain_db:+.3f} dB on V, validation loss "
                f"{-100 * self.loss_drop:+.2f}%)")


def doubling_converged(score_s: float, score_2s: float, loss_s: float, loss_2s: float,
                       max_gain_db: float = MAX_GAIN_DB, max_loss_drop: float = MAX_LOSS_DROP) -> Doubling:
    """Apply the doubling rule to the V scores (dB) and last validation losses of the S and 2S runs.

    Raises:
        ConvergenceError: a value is not finite, or ``loss_s`` is not positive (the relative drop is then
            meaningless; every loss the trainer writes is a sum of non-negative terms).
    """
    values = {"score_s": score_s, "score_2s": score_2s, "loss_s": loss_s, "loss_2s": loss_2s}
    bad = [k for k, v in values.items() if not math.isfinite(v)]
    if bad:
        raise ConvergenceError(f"doubling rule needs finite values, got {', '.join(f'{k}={values[k]}' for k in bad)}")
    if loss_s <= 0:
        raise ConvergenceError(f"validation loss at S must be positive, got {loss_s}")
    gain = score_2s - score_s
    drop = (loss_s - loss_2s) / loss_s
    return Doubling(gain, drop, gain < max_gain_db and drop < max_loss_drop)


def last_val_loss(run_dir: str | Path) -> float:
    """The ``loss`` of the last row of ``run_dir/val.csv`` (the validation loss the rule compares)."""
    path = Path(run_dir) / "val.csv"
    if not path.is_file():
        raise ConvergenceError(f"{path} not found: the run has not validated yet")
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows or "loss" not in rows[-1]:
        raise ConvergenceError(f"{path} has no rows with a 'loss' column")
    return float(rows[-1]["loss"])


__all__ = ["MAX_GAIN_DB", "MAX_LOSS_DROP", "ConvergenceError", "Doubling", "doubling_converged", "last_val_loss"]
