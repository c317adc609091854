"""Unusable model files and configs that do not fit end a command with one error line and status 1."""

from __future__ import annotations

import json
import os

import pytest
import torch
from safetensors.torch import save_file

from splatfield import vae
from splatfield.cli import main
from splatfield.vae.train import TrainConfig, save_model

TINY = dict(latent_dim=4, n_points=96, encoder_widths=[8, 8], decoder_width=8, batch_size=8, val_size=4,
            warmup_steps=1, steps=1, loss="chamfer")


def one_error_line(capsys, argv: list[str]) -> str:
    """Run the CLI; it must exit 1 with exactly one line on stderr (no traceback). Returns that line."""
    capsys.readouterr()
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    return lines[0]


@pytest.fixture
def latents(tmp_path):
    path = tmp_path / "x.npz"
    vae.Latents(torch.zeros(2, 3), torch.zeros(2), torch.zeros(2, 4), 0, "tiny@000000000000").save(path)
    return path


def test_decode_with_a_corrupt_model(latents, tmp_path, capsys):
    # a long folder name: the line must not be wrapped at the console's width
    folder = tmp_path / ("a-folder-with-a-long-name-" * 4)
    folder.mkdir()
    bad = folder / "bad.safetensors"
    bad.write_bytes(os.urandom(2000))
    line = one_error_line(capsys, ["decode", str(latents), str(tmp_path / "out.ply"), "--model", str(bad)])
    assert line == f"error: {bad} is not a readable safetensors file (truncated or corrupt?): " \
                   "Error while deserializing header: header too large"
    assert not (tmp_path / "out.ply").exists()


def test_decode_with_a_foreign_safetensors_file(latents, tmp_path, capsys):
    foreign = tmp_path / "foreign.safetensors"
    save_file({"wte": torch.zeros(4, 2)}, foreign)
    line = one_error_line(capsys, ["decode", str(latents), str(tmp_path / "out.ply"), "--model", str(foreign)])
    assert line == f"error: {foreign} is not a splatfield VAE model file: it has no 'splatfield_vae' metadata"


def test_train_with_an_init_model_of_another_architecture(tmp_path, capsys):
    init = tmp_path / "init.safetensors"
    save_model(TrainConfig(**TINY).build_model(), init, step=0)
    config = tmp_path / "run.json"
    config.write_text(json.dumps({**TINY, "decoder_width": 16}))
    line = one_error_line(capsys, ["vae", "train", "--out", str(tmp_path / "run"), "--config", str(config),
                                   "--set", f"init={json.dumps(str(init))}"])
    assert line == (f"error: init model {str(init)!r} has another architecture: differs in decoder_width "
                    "(decoder_width: 16 in the config, 8 in the model)")
    assert not (tmp_path / "run" / "latest.json").exists()


def test_resume_with_another_config(tmp_path, capsys):
    config = tmp_path / "run.json"
    config.write_text(json.dumps(TINY))
    out = tmp_path / "run"
    assert main(["vae", "train", "--out", str(out), "--config", str(config)]) == 0
    line = one_error_line(capsys, ["vae", "train", "--out", str(out), "--config", str(config), "--lr", "0.5",
                                   "--batch-size", "4"])
    assert line == f"error: cannot resume {out}: config differs in batch_size, lr (resume=False, or --no-resume, " \
                   "starts it over)"
