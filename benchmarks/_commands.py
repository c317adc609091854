"""Timed commands, and the resumable per-scene loop, of the benchmarks that report each number beside the command
that made it."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections.abc import Callable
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


def measure_scenes(files: dict[str, Path], saved: Path, resume: bool,
                   measure: Callable[[str, Path, dict | None], dict]) -> list[dict]:
    """``measure(name, path, previous)`` for every scene of ``files`` in order, ``previous`` being the scene's
    result in ``saved`` when ``resume`` (else None); after every scene, the results so far and, when resuming,
    the saved results of every scene not measured yet are written to ``saved`` (temp file, then rename), so that
    a run cut short, or one over some of the scenes, loses nothing and goes on with ``resume``. Returns what
    was written last."""
    done = {r["scene"]: r for r in json.loads(saved.read_text())} if resume and saved.exists() else {}
    order = [*done, *(name for name in files if name not in done)]  # the saved order, new scenes last
    measured: dict[str, dict] = {}
    results: list[dict] = []
    for name, path in files.items():
        print(f"{name} ...", file=sys.stderr, flush=True)
        measured[name] = measure(name, path, done.get(name))
        results = [measured.get(k) or done[k] for k in order if k in measured or k in done]
        saved.parent.mkdir(parents=True, exist_ok=True)
        tmp = saved.with_suffix(".tmp")
        tmp.write_text(json.dumps(results, indent=1))
        tmp.replace(saved)
    return results
