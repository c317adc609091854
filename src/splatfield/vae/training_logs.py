"""The training logs of shipped models, kept in the repository, and the docs/TRAINING.md tables derived from them.

:func:`keep_logs` copies a finished run's ``config.json``, ``provenance.json`` (the completed record the model
file carries), ``log.csv`` and ``val.csv`` into ``pretrained/logs/<name>/<stage>/`` (PROTOCOL.md section 7);
:func:`training_tables` rebuilds, from those files alone, the two tables of docs/TRAINING.md: samples and wall
time per model (stage by stage), and the validation metrics of each model's last stage. Stages are ordered by
name, so name them to sort in training order (``stage1``, ``stage2``).
"""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

from .._atomic import atomic_write
from ..errors import SplatfieldError
from .model_file import PRETRAINED_DIR, SHIPPED_NAMES

LOGS_DIR = PRETRAINED_DIR / "logs"
LOG_FILES = ("config.json", "provenance.json", "log.csv", "val.csv")
_STAGE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
# (val.csv column, table header, format) of the validation table; absent columns print "-"
VAL_COLUMNS = (
    ("w2", "field W2", "{:.4f}"),
    ("log_scale_mae", "sorted log-scale MAE", "{:.3f}"),
    ("cov_rel_err", "covariance rel. error", "{:.3f}"),
    ("opacity_mae", "opacity MAE", "{:.4f}"),
    ("rgb_mae", "DC colour MAE", "{:.4f}"),
    ("sh_rest_rmse", "SH bands 1-3 RMSE", "{:.4f}"),
    ("sh_r2_dc", "SH R^2 DC", "{:.3f}"),
    ("sh_r2_rest", "SH R^2 bands 1-3", "{:.3f}"),
)


class TrainingLogError(SplatfieldError, ValueError):
    """A run cannot be kept as a shipped model's log (unfinished, files missing, bad name), or a kept log is
    incomplete."""


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def keep_logs(run_dir: str | Path, name: str, stage: str, root: str | Path = LOGS_DIR) -> Path:
    """Copy the logs of the finished run ``run_dir`` into ``root/name/stage/`` -> that folder.

    Raises:
        TrainingLogError: ``name`` is not a shipped model name, ``stage`` is not a plain folder name, or the
            run is unfinished (no ``model.safetensors``) or lacks one of its log files.
    """
    from .train import MODEL_FILE, load_model

    run = Path(run_dir)
    if name not in SHIPPED_NAMES:
        raise TrainingLogError(f"{name!r} is not a shipped model name ({', '.join(SHIPPED_NAMES)})")
    if not _STAGE.match(stage):
        raise TrainingLogError(f"stage must be a plain folder name such as 'stage1', got {stage!r}")
    missing = [f for f in (MODEL_FILE, *LOG_FILES) if not (run / f).is_file()]
    if missing:
        raise TrainingLogError(f"{run} is not a finished run: missing {', '.join(missing)}")
    # The folder's provenance.json is the record of the start; the model file carries it completed.
    provenance = load_model(run / MODEL_FILE)[1].get("provenance")
    if provenance is None:
        raise TrainingLogError(f"{run / MODEL_FILE} carries no provenance (trained before it was recorded)")
    dest = Path(root) / name / stage
    dest.mkdir(parents=True, exist_ok=True)
    contents = {f: (run / f).read_bytes() for f in LOG_FILES}
    contents["provenance.json"] = json.dumps(provenance, indent=1).encode()
    for fname, data in contents.items():
        with atomic_write(dest / fname) as out:
            out.write(data)
    return dest


def stage_summary(stage_dir: str | Path) -> dict:
    """``{"stage", "steps", "samples", "minutes", "val"}`` of one kept stage: the last logged step, steps times
    the batch size, the last ``elapsed_s`` in minutes, and the last row of ``val.csv`` (floats)."""
    d = Path(stage_dir)
    missing = [f for f in LOG_FILES if not (d / f).is_file()]
    if missing:
        raise TrainingLogError(f"{d} lacks {', '.join(missing)}")
    config = json.loads((d / "config.json").read_text())
    log, val = _rows(d / "log.csv"), _rows(d / "val.csv")
    if not log or not val:
        raise TrainingLogError(f"{d}: log.csv or val.csv has no rows")
    steps = int(log[-1]["step"])
    return {"stage": d.name, "steps": steps, "samples": steps * int(config["batch_size"]),
            "minutes": float(log[-1]["elapsed_s"]) / 60.0,
            "val": {k: float(v) for k, v in val[-1].items() if v not in ("", None)}}


def _cell(values: dict[str, float], key: str, fmt: str) -> str:
    v = values.get(key)
    return "-" if v is None or v != v else fmt.format(v)  # v != v: NaN (a band without spread)


def training_tables(root: str | Path = LOGS_DIR) -> str:
    """The docs/TRAINING.md tables (markdown) derived from the kept logs under ``root``."""
    root = Path(root)
    models = {n: sorted(p for p in (root / n).iterdir() if p.is_dir()) for n in SHIPPED_NAMES if (root / n).is_dir()}
    models = {n: stages for n, stages in models.items() if stages}
    if not models:
        raise TrainingLogError(f"no kept training logs under {root}")
    summaries = {n: [stage_summary(s) for s in stages] for n, stages in models.items()}
    lines = ["| name | stages | samples | wall time (from `log.csv`) |", "|---|---|---:|---|"]
    for name, stages in summaries.items():
        minutes = [s["minutes"] for s in stages]
        wall = " + ".join(f"{m:.1f}" for m in minutes) + (f" = {sum(minutes):.1f}" if len(minutes) > 1 else "")
        lines.append(f"| `{name}` | {', '.join(s['stage'] for s in stages)} | "
                     f"{sum(s['samples'] for s in stages):,} | {wall} min |")
    lines += ["", "| model | " + " | ".join(h for _, h, _ in VAL_COLUMNS) + " |",
              "|---|" + "---:|" * len(VAL_COLUMNS)]
    for name, stages in summaries.items():
        val = stages[-1]["val"]
        lines.append(f"| `{name}` | " + " | ".join(_cell(val, k, fmt) for k, _, fmt in VAL_COLUMNS) + " |")
    return "\n".join(lines) + "\n"


__all__ = ["LOGS_DIR", "LOG_FILES", "TrainingLogError", "keep_logs", "stage_summary", "training_tables"]
