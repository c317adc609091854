"""A fit's checkpoints: one safetensors file per committed step, named by ``latest.json``.

A checkpoint holds the state between two whole steps (parameters, Adam moments, strategy state, the random
generator and the view order); it is written to a temporary file renamed into place, and counts once
``latest.json`` (replaced atomically, last) names it. A process killed at any moment, SIGKILL included,
leaves the previous checkpoint in charge, and the resumed fit repeats the lost steps exactly.
"""

from __future__ import annotations

import json
from pathlib import Path

from torch import Tensor

from .._atomic import atomic_write
from .._runlog import CsvLog
from ..errors import SplatfieldError

CHECKPOINT_DIR = "checkpoints"
LATEST_FILE = "latest.json"
META_KEY = "splatfield_fit"


class CheckpointError(SplatfieldError):
    """A fit's checkpoint cannot be read (truncated, corrupt, or not written by splatfield's fit)."""


def save_checkpoint(out_dir: Path, step: int, tensors: dict[str, Tensor], meta: dict, keep: int,
                    logs: list[CsvLog]) -> Path:
    """Commit the state after ``step`` steps; keeps the newest ``keep`` checkpoints (0: all)."""
    from safetensors.torch import save as st_save

    root = out_dir / CHECKPOINT_DIR
    root.mkdir(parents=True, exist_ok=True)
    path = root / f"step-{step:07d}.safetensors"
    data = st_save({k: v.contiguous() for k, v in tensors.items()}, metadata={META_KEY: json.dumps(meta)})
    with atomic_write(path) as f:
        f.write(data)
    for log in logs:  # the log rows up to this step must be on disk before the commit vouches for them
        log.sync()
    with atomic_write(out_dir / LATEST_FILE, "w") as f:
        json.dump({"step": step, "file": f"{CHECKPOINT_DIR}/{path.name}"}, f)
    # files of later steps are leftovers of a killed run whose commit never came
    done = sorted(p for p in root.glob("step-*.safetensors") if p.name <= path.name)
    stale = [p for p in root.glob("step-*.safetensors") if p.name > path.name]
    for p in stale + (done[:-keep] if keep > 0 else []):
        p.unlink(missing_ok=True)
    return path


def load_checkpoint(out_dir: Path) -> tuple[int, dict[str, Tensor], dict] | None:
    """(step, tensors, metadata) of the committed checkpoint in ``out_dir``, or None when there is none."""
    from safetensors import SafetensorError, safe_open

    latest = out_dir / LATEST_FILE
    if not latest.is_file():
        return None
    try:
        entry = json.loads(latest.read_text())
        path = out_dir / entry["file"]
        with safe_open(str(path), framework="pt") as f:
            tensors = {k: f.get_tensor(k) for k in f.keys()}
            meta = json.loads((f.metadata() or {})[META_KEY])
        return int(entry["step"]), tensors, meta
    except FileNotFoundError as e:
        raise CheckpointError(f"{latest} names a checkpoint that is missing ({e.filename})") from None
    except (SafetensorError, json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
        raise CheckpointError(f"{out_dir}: the committed checkpoint cannot be read ({type(e).__name__}: {e})") \
            from None
