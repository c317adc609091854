"""One thread budget for torch and numba, taken from ``OMP_NUM_THREADS``, and idle OpenMP threads that sleep.

torch and numba's kernels share libgomp, whose idle threads spin by default. On a machine whose cores other
processes also use, a spinning thread holds a core that the thread it waits for needs: measured on 2 shared
cores (load 7), one fitting step (50k splats, 320x240) took 1.55 s with spinning and 0.36 s with
``OMP_WAIT_POLICY=PASSIVE``. libgomp reads the policy when it loads, so it is set here, before torch and numba
are imported (unless the user set it, or imported torch before splatfield).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numba  # noqa: E402  (after the policy: libgomp reads it when torch / numba load it)
import torch  # noqa: E402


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
