"""Kept training logs of shipped models and the docs/TRAINING.md tables re-derived from them."""

from __future__ import annotations

import csv
import json

import pytest

from splatfield.vae.train import TrainConfig, load_model, train
from splatfield.vae.training_logs import LOG_FILES, TrainingLogError, keep_logs, training_tables

TINY = dict(model="param", sh_degree=1, latent_dim=4, param_width=16, val_size=8, ckpt_every=2, log_every=1,
            warmup_steps=1, loss="none")


def _last(path, column):
    with path.open(newline="") as f:
        return list(csv.DictReader(f))[-1][column]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    first = TrainConfig(**TINY, batch_size=8, steps=4, val_every=2)
    second = TrainConfig(**TINY, batch_size=4, steps=3, val_every=3, init=str(root / "stage1"))
    train(first, root / "stage1", progress=False)
    train(second, root / "stage2", progress=False)
    return root


def test_keep_copies_the_logs_and_the_completed_provenance(runs, tmp_path):
    dest = keep_logs(runs / "stage1", "param-sh3", "stage1", root=tmp_path)
    assert dest == tmp_path / "param-sh3" / "stage1"
    assert sorted(p.name for p in dest.iterdir()) == sorted(LOG_FILES)
    for name in ("config.json", "log.csv", "val.csv"):
        assert (dest / name).read_bytes() == (runs / "stage1" / name).read_bytes()
    # the model file's record, with the end of training, not the folder's start record
    kept = json.loads((dest / "provenance.json").read_text())
    assert kept == load_model(runs / "stage1" / "model.safetensors")[1]["provenance"]
    assert kept["steps"] == 4 and "finished_utc" in kept


def test_tables_are_derived_from_the_kept_csvs(runs, tmp_path):
    keep_logs(runs / "stage1", "param-sh3", "stage1", root=tmp_path)
    keep_logs(runs / "stage2", "param-sh3", "stage2", root=tmp_path)
    keep_logs(runs / "stage1", "param-sh0", "stage1", root=tmp_path)
    text = training_tables(tmp_path)
    minutes = [float(_last(runs / s / "log.csv", "elapsed_s")) / 60 for s in ("stage1", "stage2")]
    # samples: 4 steps of 8 plus 3 of 4; wall time: each stage's last elapsed_s, and their sum
    assert (f"| `param-sh3` | stage1, stage2 | 44 | {minutes[0]:.1f} + {minutes[1]:.1f} = {sum(minutes):.1f} min |"
            in text)
    assert f"| `param-sh0` | stage1 | 32 | {minutes[0]:.1f} min |" in text
    # the validation row is the last stage's last val.csv row
    row = next(line for line in text.splitlines() if line.startswith("| `param-sh3` |") and "min" not in line)
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1] == f"{float(_last(runs / 'stage2' / 'val.csv', 'w2')):.4f}"
    assert cells[6] == f"{float(_last(runs / 'stage2' / 'val.csv', 'sh_rest_rmse')):.4f}"


@pytest.mark.parametrize("name, stage, match", [
    ("my-model", "stage1", "not a shipped model name"),
    ("param-sh3", "../up", "plain folder name"),
])
def test_bad_names_are_refused(runs, tmp_path, name, stage, match):
    with pytest.raises(TrainingLogError, match=match):
        keep_logs(runs / "stage1", name, stage, root=tmp_path)


def test_unfinished_run_is_refused(runs, tmp_path):
    with pytest.raises(TrainingLogError, match="not a finished run: missing model.safetensors"):
        keep_logs(tmp_path, "param-sh3", "stage1", root=tmp_path / "logs")


def test_no_logs_is_an_error(tmp_path):
    with pytest.raises(TrainingLogError, match="no kept training logs"):
        training_tables(tmp_path)
