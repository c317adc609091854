"""What a trained model file records about how it was made, so that a reader can make it again.

A training run writes ``provenance.json`` when it starts (kept across resumptions) and the final model
file carries it, completed, under the ``"provenance"`` key of its metadata (next to ``"train_config"``):

* ``command``: the process's argv (``splatfield vae train ...`` or a script) and working directory;
* ``seeds``: the run seed (initialisation, reparameterisation), the seed of the training data stream and
  of the validation set: with the config they fix every Gaussian the model saw;
* ``initial_weights_sha256``: SHA-256 of the weights the first step started from (after ``init``),
  and for ``init`` the file it named and that file's SHA-256: a later stage is tied to the exact model
  it continued;
* ``pool``: the SHA-256 of every scene in ``pool_paths``;
* ``code``: the git commit of the source tree and whether it had uncommitted changes; ``versions`` of
  Python, torch, numpy and numba; ``host`` (machine, CPU count, torch threads, device);
* ``started_utc`` and, in the final file, ``finished_utc``, ``steps`` and ``train_seconds``.
"""

from __future__ import annotations

import hashlib
import os
import platform
import subprocess
import sys
from datetime import datetime, timezone
from pathlib import Path

import torch

_SOURCE_DIR = Path(__file__).resolve().parent


def file_sha256(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes (read in 1 MiB blocks)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def weights_sha256(state_dict: dict[str, torch.Tensor]) -> str:
    """Hex SHA-256 of a state dict: every tensor's name, dtype, shape and bytes, in name order."""
    h = hashlib.sha256()
    for name in sorted(state_dict):
        t = state_dict[name].detach().cpu().contiguous()
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(_SOURCE_DIR), *args], capture_output=True, text=True, timeout=10,
                             check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip()


def code_state() -> dict:
    """``{"git_commit": ..., "uncommitted_changes": ...}`` of the source tree (None where git is unavailable)."""
    commit = _git("rev-parse", "HEAD")
    status = _git("status", "--porcelain", "--untracked-files=no") if commit else None
    return {"git_commit": commit, "uncommitted_changes": None if status is None else bool(status)}


def _utc_now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def start_record(seeds: dict[str, int], initial_weights: dict[str, torch.Tensor], init: str | None,
                 init_path: str | Path | None, pool_paths: list[str], device: torch.device) -> dict:
    """The provenance of a run at its first step (see the module doc)."""
    import numba
    import numpy

    return {
        "command": {"argv": list(sys.argv), "cwd": os.getcwd()},
        "seeds": dict(seeds),
        "initial_weights_sha256": weights_sha256(initial_weights),
        "init": None if init is None else {"name": init, "path": str(init_path),
                                           "sha256": file_sha256(init_path)},  # type: ignore[arg-type]
        "pool": [{"path": p, "sha256": file_sha256(p)} for p in pool_paths],
        "code": code_state(),
        "versions": {"python": platform.python_version(), "torch": torch.__version__, "numpy": numpy.__version__,
                     "numba": numba.__version__},
        "host": {"machine": platform.machine(), "cpus": os.cpu_count(), "torch_threads": torch.get_num_threads(),
                 "device": str(device)},
        "started_utc": _utc_now(),
    }


def finish_record(start: dict, steps: int, train_seconds: float) -> dict:
    """``start`` completed at the end of training."""
    return {**start, "finished_utc": _utc_now(), "steps": steps, "train_seconds": round(train_seconds, 1)}


__all__ = ["code_state", "file_sha256", "finish_record", "start_record", "weights_sha256"]
