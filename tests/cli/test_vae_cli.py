"""The codec commands end to end, with a tiny model trained through `splatfield vae train`."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

import splatfield as sf
from splatfield.cli import main
from splatfield.example import random_splats

TINY = ["--set", "n_points=96", "--set", "decoder_width=32", "--set", "encoder_widths=[16,32,32]",
        "--set", "val_size=32", "--set", "val_every=2", "--set", "ckpt_every=2", "--set", "warmup_steps=1"]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("vae") / "run"
    assert main(["vae", "train", "--out", str(out), "--model", "sfvae", "--loss", "chamfer", "--steps", "4",
                 "--batch-size", "32", "--seed", "3", *TINY]) == 0
    return out


@pytest.fixture(scope="module")
def scene(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("scene") / "scene.ply"
    sf.save(random_splats(300, 0, seed=1), path)
    return path


def test_train_writes_run_and_logs(run_dir):
    assert (run_dir / "model.safetensors").exists() and (run_dir / "config.json").exists()
    cfg = json.loads((run_dir / "config.json").read_text())
    assert cfg["n_points"] == 96 and cfg["encoder_widths"] == [16, 32, 32] and cfg["seed"] == 3
    assert len((run_dir / "log.csv").read_text().splitlines()) >= 2
    assert len((run_dir / "val.csv").read_text().splitlines()) == 3  # header + steps 2 and 4


def test_train_rejects_unknown_fields(tmp_path):
    assert main(["vae", "train", "--out", str(tmp_path / "r"), "--set", "no_such_field=1"]) == 2
    assert main(["vae", "train", "--out", str(tmp_path / "r"), "--set", "missing-equals"]) == 2


def test_encode_decode_reconstruct(run_dir, scene, tmp_path):
    lat = tmp_path / "scene.npz"
    assert main(["encode", str(scene), str(lat), "--model", str(run_dir)]) == 0
    latents = sf.vae.Latents.load(lat)
    assert latents.z.shape == (300, 32) and torch.isfinite(latents.z).all()
    dec = tmp_path / "decoded.ply"
    assert main(["decode", str(lat), str(dec), "--model", str(run_dir)]) == 0
    rec = tmp_path / "recon.ply"
    assert main(["reconstruct", str(scene), str(rec), "--model", str(run_dir)]) == 0
    a, b = sf.load(dec), sf.load(rec)
    assert len(a) == len(b) == 300
    assert torch.allclose(a.means, b.means) and torch.allclose(a.covariances, b.covariances, atol=1e-5)


def test_unknown_model_is_a_clear_error(scene, tmp_path, capsys):
    capsys.readouterr()
    assert main(["reconstruct", str(scene), str(tmp_path / "x.ply"), "--model", "no-such-model"]) == 1
    assert "no VAE model" in capsys.readouterr().err
    assert not (tmp_path / "x.ply").exists()


def test_precision_option(run_dir, scene, tmp_path):
    out = {}
    for precision in ("float32", "bfloat16"):
        out[precision] = tmp_path / f"{precision}.ply"
        assert main(["reconstruct", str(scene), str(out[precision]), "--model", str(run_dir),
                     "--precision", precision]) == 0
    a, b = sf.load(out["float32"]), sf.load(out["bfloat16"])
    assert torch.equal(a.means, b.means) and not torch.equal(a.covariances, b.covariances)
    assert main(["reconstruct", str(scene), str(tmp_path / "x.ply"), "--model", str(run_dir),
                 "--precision", "half"]) == 2  # usage error, no traceback
    assert not (tmp_path / "x.ply").exists()


def test_eval_report(run_dir, scene, tmp_path, capsys):
    capsys.readouterr()
    out = tmp_path / "report"
    assert main(["vae", "eval", str(scene), "--model", str(run_dir), "--views", "2", "--width", "64",
                 "--height", "48", "--field-samples", "50", "--out", str(out), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    (row,) = res["rows"]
    assert row["count"] == 300 and row["views"] == 2 and row["field_w2"] > 0 and row["psnr"] > 0
    assert (out / "report.md").exists() and (out / "scene.png").exists()
    assert "| scene.ply |" in (out / "report.md").read_text()
