"""One thread budget for torch and numba, taken from ``OMP_NUM_THREADS``."""

from __future__ import annotations

import os

import numba
import torch


def share_thread_budget() -> None:
    """Apply ``OMP_NUM_THREADS`` to numba's kernels too, and keep torch at it.

    numba's OpenMP threading layer shares libgomp with torch, and starting its pool sets the process-wide
    OpenMP thread count to every core, so ``OMP_NUM_THREADS=1`` would silently become 2+ threads for torch
    after the first parallel kernel (measured: two 1-thread trainings on 2 cores then oversubscribe them).
    Starting numba's pool here, then setting torch's count, keeps the user's budget. Does nothing when
    ``OMP_NUM_THREADS`` is unset or ``NUMBA_NUM_THREADS`` is set (the user chose numba's count).
    """
    value = os.environ.get("OMP_NUM_THREADS", "")
    if not value.isdigit() or int(value) < 1 or "NUMBA_NUM_THREADS" in os.environ:
        return
    n = min(int(value), numba.config.NUMBA_NUM_THREADS)
    numba.set_num_threads(n)  # starts numba's pool first...
    torch.set_num_threads(n)  # ...so torch's count is set after the pool reset it


# Every entry into splatfield imports this module first (splatfield/__init__.py), so the budget holds from the start.
share_thread_budget()
