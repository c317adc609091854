"""Fitting: a known scene is recovered from its own renders, and a fit killed at any moment resumes to the same
scene bit for bit."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from _fit_scenes import small_dataset, two_splat_dataset

from splatfield.errors import ConfigMismatchError
from splatfield.fit import FitConfig, evaluate, fit, load_dataset

REPO = Path(__file__).resolve().parents[2]


def test_two_splats_fit_to_their_own_renders_converge(tmp_path):
    truth, root = two_splat_dataset(tmp_path / "data")
    ds = load_dataset(root)
    # no densification: the two sparse points must become the two Gaussians
    config = FitConfig(iterations=800, strategy="default", refine_start=10**6, sh_degree=0, coarse_levels=0,
                       test_every=5, lr_means=1.6e-3, init_shell=0)
    losses = []
    fitted = fit(ds, config, progress=False, on_step=lambda s: losses.append(s.loss))
    assert len(fitted) == 2
    assert sum(losses[-20:]) < 0.05 * sum(losses[:20])
    order = torch.cdist(truth.means, fitted.means).argmin(1)
    torch.testing.assert_close(fitted.means[order], truth.means, atol=0.01, rtol=0)
    held_out = evaluate(fitted, ds, config)
    assert [v.name for v in held_out.views] == ["view_000.png", "view_005.png"]
    assert held_out.psnr > 40


def test_sparse_points_start_with_a_far_shell_the_cameras_see(tmp_path):
    _, root = two_splat_dataset(tmp_path / "data")
    ds = load_dataset(root)
    config = FitConfig(iterations=1, strategy="default", refine_start=10**6, sh_degree=0, coarse_levels=0,
                       init_shell=50, shell_radius=3.0)
    fitted = fit(ds, config, progress=False)
    assert 2 < len(fitted) <= 2 + 50
    centre = torch.as_tensor(np.stack([c.center for c in ds.cameras]).mean(0), dtype=fitted.means.dtype)
    points = torch.as_tensor(ds.points, dtype=fitted.means.dtype)
    # the shell lies beyond every sparse point and every camera, seen from the cameras' centre
    assert float((fitted.means - centre).norm(dim=1).sort().values[2]) > 1.5 * float(
        torch.cat([points - centre, torch.as_tensor(np.stack([c.center for c in ds.cameras]), dtype=points.dtype)
                   - centre]).norm(dim=1).max())
    assert len(fit(ds, FitConfig(**{**config.to_dict(), "init_shell": 0}), progress=False)) == 2


CONFIG = dict(iterations=60, max_splats=400, init_splats=300, refine_start=10, refine_every=10, sh_interval=20,
              sh_degree=1, checkpoint_every=20, log_every=5, coarse_levels=1, coarse_until=0.3, test_every=4)

KILLER = """
import os, signal, sys
import splatfield
from splatfield.fit import FitConfig, fit, load_dataset
config = FitConfig(**{config})
def on_step(stats):
    if stats.step == {kill_at}:
        os.kill(os.getpid(), signal.SIGKILL)
fit(load_dataset(sys.argv[1]), config, sys.argv[2], progress=False, on_step=on_step)
"""


def _tensors(splats) -> dict[str, torch.Tensor]:
    return {k: getattr(splats, k) for k in ("means", "quats", "log_scales", "opacity_logits", "sh")}


def _rows(path: Path) -> list[dict[str, str]]:
    timing = ("forward_s", "backward_s", "optim_s", "elapsed_s")
    with path.open(newline="") as f:
        return [{k: v for k, v in r.items() if k not in timing} for r in csv.DictReader(f)]


@pytest.fixture(scope="module")
def dataset_root(tmp_path_factory):
    _, root = small_dataset(tmp_path_factory.mktemp("data"), layout="colmap")
    return root


@pytest.mark.parametrize(("strategy", "exposure"), [("default", False), ("mcmc", False), ("default", True)])
def test_resume_after_sigkill_equals_an_uninterrupted_fit(tmp_path, dataset_root, strategy, exposure):
    settings = {**CONFIG, "strategy": strategy, "exposure": exposure}
    config = FitConfig(**settings)
    ds = load_dataset(dataset_root)
    whole = fit(ds, config, tmp_path / "whole", progress=False)

    script = KILLER.format(config=repr(settings), kill_at=47)
    env = {**os.environ, "PYTHONPATH": str(REPO / "src")}
    run = subprocess.run([sys.executable, "-c", script, str(dataset_root), str(tmp_path / "killed")], env=env,
                         capture_output=True, text=True)
    assert run.returncode == -9, run.stderr
    latest = json.loads((tmp_path / "killed" / "latest.json").read_text())
    assert latest["step"] == 40
    assert len(_rows(tmp_path / "killed" / "log.csv")) > 8  # rows of steps 41-45 were written, not committed

    resumed = fit(ds, config, tmp_path / "killed", progress=False, resume=True)
    for name, value in _tensors(whole).items():
        assert torch.equal(value, _tensors(resumed)[name]), name
    assert _rows(tmp_path / "killed" / "log.csv") == _rows(tmp_path / "whole" / "log.csv")
    report = json.loads((tmp_path / "killed" / "eval.json").read_text())
    assert report["test"]["psnr"] == json.loads((tmp_path / "whole" / "eval.json").read_text())["test"]["psnr"]
    assert (tmp_path / "killed" / "report.md").is_file() and (tmp_path / "killed" / "test_views.png").is_file()


def test_resume_needs_the_same_config(tmp_path, dataset_root):
    ds = load_dataset(dataset_root)
    fit(ds, FitConfig(**CONFIG), tmp_path, progress=False, stop_after=20)
    with pytest.raises(ConfigMismatchError, match="differs in iterations"):
        fit(ds, FitConfig(**{**CONFIG, "iterations": 80}), tmp_path, progress=False, resume=True)
    # runtime fields may change
    fit(ds, FitConfig(**{**CONFIG, "checkpoint_every": 7}), tmp_path, progress=False, resume=True, stop_after=21)
    assert json.loads((tmp_path / "latest.json").read_text())["step"] == 21


def test_mcmc_fit_keeps_the_budget_and_logs_it(tmp_path, dataset_root):
    ds = load_dataset(dataset_root)
    config = FitConfig(**{**CONFIG, "strategy": "mcmc", "max_splats": 230, "init": "random", "init_splats": 200})
    counts = []
    fitted = fit(ds, config, tmp_path, progress=False, on_step=lambda s: counts.append(s.n_splats))
    assert counts[0] == 200 and max(counts) == 230 == len(fitted)
    rows = _rows(tmp_path / "log.csv")
    assert int(rows[-1]["n_splats"]) == 230 and sum(int(r["added"]) for r in rows) > 0
    # from sparse points, the far shell stays inside the budget too
    counts.clear()
    fit(ds, FitConfig(**{**config.to_dict(), "init": "points", "iterations": 2}), progress=False,
        on_step=lambda s: counts.append(s.n_splats))
    assert max(counts) <= 230
