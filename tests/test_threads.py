"""OMP_NUM_THREADS is one budget for torch and numba, also after numba's thread pool has started."""

from __future__ import annotations

import os
import subprocess
import sys

PROBE = """
import torch, numba
import splatfield as sf
from splatfield.example import random_splats
sf.field.sample(random_splats(500, 1, seed=0))  # a parallel numba kernel: starts numba's pool
print(torch.get_num_threads(), numba.get_num_threads())
"""


def _probe(**env: str) -> list[int]:
    clean = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "NUMBA_NUM_THREADS")}
    out = subprocess.run([sys.executable, "-c", PROBE], env={**clean, **env}, check=True, capture_output=True,
                         text=True)
    return [int(v) for v in out.stdout.split()]


def test_omp_num_threads_holds_for_torch_and_numba():
    assert _probe(OMP_NUM_THREADS="1") == [1, 1]



def test_idle_openmp_threads_sleep_unless_the_user_chose():
    probe = "import os, splatfield; print(os.environ['OMP_WAIT_POLICY'])"
    clean = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    run = lambda env: subprocess.run([sys.executable, "-c", probe], env=env, check=True, capture_output=True,  # noqa: E731
                                     text=True).stdout.strip()
    assert run(clean) == "PASSIVE"
    assert run({**clean, "OMP_WAIT_POLICY": "ACTIVE"}) == "ACTIVE"
