"""Reproducibility metadata of trained model files: command, config, seeds, hash of the starting weights."""

from __future__ import annotations

import json
import sys

import torch

from splatfield.vae.provenance import file_sha256, weights_sha256
from splatfield.vae.train import TrainConfig, load_model, train

TINY = dict(model="param", sh_degree=1, latent_dim=4, param_width=16, batch_size=8, val_size=8, val_every=2,
            ckpt_every=2, log_every=1, warmup_steps=1, steps=3, loss="none")


def test_model_file_records_how_it_was_made(tmp_path, monkeypatch):
    monkeypatch.setattr(sys, "argv", ["splatfield", "vae", "train", "--out", "stage1"])
    first = train(TrainConfig(**TINY, seed=4), tmp_path / "stage1", progress=False)
    model, meta = load_model(first)
    prov = meta["provenance"]
    assert prov["command"]["argv"] == ["splatfield", "vae", "train", "--out", "stage1"]
    assert meta["train_config"] == TrainConfig(**TINY, seed=4).to_dict()
    assert prov["seeds"] == {"seed": 4, "data_seed": 5, "val_seed": 1234}
    assert prov["init"] is None and prov["steps"] == 3
    # the starting weights are the seed's initialisation: rebuilt here, they hash the same
    torch.manual_seed(4)
    assert prov["initial_weights_sha256"] == weights_sha256(TrainConfig(**TINY, seed=4).build_model().state_dict())
    assert prov["initial_weights_sha256"] != weights_sha256(model.state_dict())  # it trained
    assert {"python", "torch", "numpy", "numba"} <= set(prov["versions"])
    assert "git_commit" in prov["code"] and prov["started_utc"] <= prov["finished_utc"]

    # a second stage names the file it started from, with that file's hash and weights
    second = train(TrainConfig(**TINY, seed=5, init=str(first)), tmp_path / "stage2", progress=False)
    prov2 = load_model(second)[1]["provenance"]
    assert prov2["init"] == {"name": str(first), "path": str(first), "sha256": file_sha256(first)}
    assert prov2["initial_weights_sha256"] == weights_sha256(model.state_dict())


def test_provenance_survives_a_resumption(tmp_path):
    cfg = TrainConfig(**TINY)
    train(cfg, tmp_path / "run", progress=False, stop_after=2)
    started = json.loads((tmp_path / "run" / "provenance.json").read_text())
    final = train(cfg, tmp_path / "run", progress=False)
    prov = load_model(final)[1]["provenance"]
    assert prov["initial_weights_sha256"] == started["initial_weights_sha256"]
    assert prov["started_utc"] == started["started_utc"] and prov["steps"] == 3
