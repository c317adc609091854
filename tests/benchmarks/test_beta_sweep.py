"""benchmarks/beta_sweep.py end to end at its --quick size: trains, scores on V, reports, and skips done work."""

from __future__ import annotations

import csv
import math
import sys
from pathlib import Path

import pytest

from splatfield.vae.selection import RunScore, select_shipped

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import beta_sweep  # noqa: E402


@pytest.mark.slow
def test_quick_sweep_reports_every_run_and_redoes_nothing(tmp_path, capsys):
    argv = ["--quick", "--sh-degree", "0", "--betas", "1e-4,1e-2", "--steps", "4,8", "--out", str(tmp_path / "runs"),
            "--val-dir", str(tmp_path / "no-fitted-scenes")]
    beta_sweep.main(argv)
    first = capsys.readouterr().out
    assert first.splitlines()[0] == "python benchmarks/beta_sweep.py " + " ".join(argv)
    assert first.count("training from scratch") == 8 and "skipped fit/temple" in first

    with (tmp_path / "runs" / "beta_sweep_sh0.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert sorted((r["model"], float(r["beta"]), int(r["steps"])) for r in rows) == sorted(
        (m, b, s) for m in ("param", "sfvae") for b in (1e-4, 1e-2) for s in (4, 8))
    # the shipped flag is the selection rule applied to each model's rows
    for model in ("param", "sfvae"):
        mine = [r for r in rows if r["model"] == model]
        chosen = select_shipped([RunScore(r["run"], float(r["fidelity_db"]), float(r["loss_01_db"]),
                                          float(r["loss_03_db"])) for r in mine])
        assert [r["run"] for r in mine if r["shipped"] == "1"] == [chosen.run.name]
    report = (tmp_path / "runs" / "beta_sweep_sh0.md").read_text()
    assert " ".join(argv) in report and "4 vs 8" in report  # the command, and the doubling test of each pair
    assert (tmp_path / "runs" / "beta_sweep_sh0.png").stat().st_size > 0
    for r in rows:
        assert (tmp_path / "runs" / "beta_sweep" / r["run"] / "val.csv").is_file()

    beta_sweep.main(argv)
    again = capsys.readouterr().out
    assert again.count("finished, skipped") == 8 and again.count("already scored on this V") == 8
    assert "training from" not in again and "scoring on V" not in again


def test_quiet_minutes_ignore_the_intervals_slowed_by_other_work():
    # 1 s per step, except that steps 20-60 shared the machine and took 3 s each
    log, elapsed = [], 0.0
    for step in range(10, 101, 10):
        elapsed += 10 * (3.0 if 20 < step <= 60 else 1.0)
        log.append({"step": str(step), "elapsed_s": str(elapsed)})
    assert float(log[-1]["elapsed_s"]) == 180.0  # the wall time counts the slow intervals
    assert beta_sweep.quiet_minutes(log, 100) == pytest.approx(100 / 60)
    assert math.isnan(beta_sweep.quiet_minutes(log[:1], 100))
