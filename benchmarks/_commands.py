"""Timed commands for the benchmarks that report each number beside the command that made it."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_timed(cmd: list[str], shown: str) -> tuple[str, float]:
    """Run ``cmd`` in the repository root; its stdout and wall seconds. A failure raises with ``shown`` (the
    command as the report prints it) and the end of its stderr."""
    t = time.perf_counter()
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    dt = time.perf_counter() - t
    if res.returncode != 0:
        raise RuntimeError(f"`{shown}` failed: {res.stderr.strip()[-500:]}")
    return res.stdout, dt


def splatfield_timed(args: list[str]) -> tuple[str, float]:
    """``splatfield ARGS`` as a subprocess of this Python (start-up included in the seconds)."""
    return run_timed([sys.executable, "-m", "splatfield.cli", *args], "splatfield " + " ".join(args))
