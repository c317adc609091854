"""A finished fit's evaluation and report: ``eval.json``, ``report.md``, ``curves.png`` (loss and PSNR against the
step) and ``test_views.png`` (each test photo beside its render and their error map)."""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .._atomic import atomic_write
from ..imageio import contact_sheet, error_map, save_image
from ..plots import line_plot
from ..splats import Splats
from .config import FitConfig
from .dataset import Dataset
from .evaluate import EvalResult, render_views, score_views
from .images import ViewImages
from .init import WorldFrame

MAX_SHOWN_VIEWS = 8
MAX_TRAIN_SCORED = 30  # training views scored at the end (evenly spaced): the training PSNR, not a test


def _read_log(path: Path) -> list[dict[str, str]]:
    if not path.is_file():
        return []
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def _column(rows: list[dict[str, str]], key: str) -> list[float]:
    return [float(r[key]) if r.get(key) not in (None, "") else math.nan for r in rows]


def _curves(rows: list[dict[str, str]]) -> np.ndarray:
    steps = _column(rows, "step")
    loss = line_plot(steps, {"loss": _column(rows, "loss")}, title="training loss", xlabel="step", ylabel="loss")
    series = {"training view PSNR": _column(rows, "psnr")}
    if any(math.isfinite(v) for v in _column(rows, "test_psnr")):
        series["test PSNR"] = _column(rows, "test_psnr")
    psnr = line_plot(steps, series, title="PSNR", xlabel="step", ylabel="dB")
    return np.concatenate([loss, psnr], 1)


def _side_by_side(result: EvalResult) -> np.ndarray:
    tiles, labels = [], []
    shown = np.linspace(0, len(result.views) - 1, min(len(result.views), MAX_SHOWN_VIEWS)).round().astype(int)
    for k in dict.fromkeys(shown.tolist()):
        photo, rgb = result.images[k]
        v = result.views[k]
        tiles += [photo, rgb, error_map(rgb, photo)]
        labels += [f"photo {v.name}", f"render {v.psnr:.2f} dB", "error (|diff|, 0.25 = white)"]
    return contact_sheet(tiles, labels, columns=3)


def _time_shares(rows: list[dict[str, str]]) -> dict[str, float]:
    """Mean seconds per step of each phase, over the logged steps at full resolution (level 0)."""
    full = [r for r in rows if r.get("level") == "0"] or rows
    return {k: float(np.mean(_column(full, k))) if full else math.nan for k in ("forward_s", "backward_s", "optim_s")}


def _fmt(v: float | None, digits: int) -> str:
    return "n/a" if v is None else f"{v:.{digits}f}"


def write_outputs(out: Path, dataset: Dataset, images: ViewImages, frame: WorldFrame, splats: Splats,
                  train: Sequence[int], test: Sequence[int], background: Sequence[float], config: FitConfig,
                  strategy: str, wall_s: float) -> dict:
    """Evaluate the fitted ``splats`` (fitting frame) on the test and training views and write the report files;
    returns what ``eval.json`` holds."""
    names = [c.name for c in dataset.cameras]
    results: dict[str, EvalResult] = {}
    if len(train) > MAX_TRAIN_SCORED:
        train_scored = [train[int(k)] for k in np.linspace(0, len(train) - 1, MAX_TRAIN_SCORED).round()]
    else:
        train_scored = list(train)
    for split, views in (("test", test), ("train", train_scored)):
        if views:
            pairs = render_views(splats, images, frame, views, background)
            results[split] = score_views(pairs, [names[i] for i in views], split, keep_images=split == "test")
    rows = _read_log(out / "log.csv")
    shares = _time_shares(rows)
    summary = {"iterations": config.iterations, "wall_s": round(wall_s, 2), "n_splats": len(splats),
               "time_per_step_s": {k: round(v, 5) for k, v in shares.items()},
               **{split: r.to_dict() for split, r in results.items()}}
    with atomic_write(out / "eval.json", "w") as f:
        json.dump(summary, f, indent=1)
    if rows:
        save_image(_curves(rows), out / "curves.png")
    if "test" in results:
        save_image(_side_by_side(results["test"]), out / "test_views.png")

    w, h = images.cameras[train[0]].width, images.cameras[train[0]].height
    lines = [
        "# Fit report", "",
        f"Dataset: `{dataset.root}` ({dataset.source}, {len(dataset)} views: {len(train)} training, "
        f"{len(test)} held out); training resolution {w}x{h}.", "",
        f"Strategy {strategy}, {config.iterations} steps, {len(splats):,} splats at the end; wall time {wall_s:.0f} s "
        f"({wall_s / max(config.iterations, 1):.3f} s per step on average).", "",
        "| split | views | PSNR (dB) | SSIM | LPIPS |", "|---|---|---|---|---|",
    ]
    for split, r in results.items():
        shown = f"{len(r.views)} of {len(train)}" if split == "train" and len(r.views) < len(train) else len(r.views)
        lines.append(f"| {split} | {shown} | {_fmt(r.psnr, 2)} | {_fmt(r.ssim, 4)} | {_fmt(r.lpips, 4)} |")
    lines += ["", "Time per step at full training resolution (mean of the logged steps): "
              f"render and loss {shares['forward_s']:.3f} s, backward {shares['backward_s']:.3f} s, "
              f"optimiser and densification {shares['optim_s']:.3f} s.", ""]
    if rows:
        lines += ["![loss and PSNR](curves.png)", ""]
    if "test" in results:
        lines += ["Test views (photo, render, error):", "", "![test views](test_views.png)", "",
                  "| view | PSNR (dB) | SSIM | LPIPS |", "|---|---|---|---|"]
        lines += [f"| {v.name} | {v.psnr:.2f} | {v.ssim:.4f} | {_fmt(v.lpips, 4)} |" for v in results["test"].views]
        lines.append("")
    lines += ["Config:", "", "```json", json.dumps(config.to_dict(), indent=1), "```", ""]
    with atomic_write(out / "report.md", "w") as f:
        f.write("\n".join(lines))
    return summary
