"""`splatfield vae robustness / interpolate / cluster / uniqueness / sample` end to end on tiny inputs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from PIL import Image

import splatfield as sf
import splatfield.cli.latent  # noqa: F401  (registers the commands until cli/__init__ imports it)
from splatfield.cli import main
from splatfield.io.ply import read_extra
from splatfield.vae.data import random_training_splats
from splatfield.vae.train import TrainConfig, train

TINY = dict(latent_dim=8, n_points=96, encoder_widths=[16, 32], decoder_width=32, batch_size=16, val_size=8,
            val_every=100, ckpt_every=100, log_every=100, warmup_steps=1, steps=2)


@pytest.fixture(scope="module")
def setup(tmp_path_factory) -> dict:
    root = tmp_path_factory.mktemp("latent_cli")
    train(TrainConfig(model="sfvae", loss="chamfer", **TINY), root / "sf", progress=False)
    train(TrainConfig(model="param", loss="none", param_width=32, **TINY), root / "pa", progress=False)
    paths = {}
    for i, name in enumerate(("a", "b")):
        s = random_training_splats(30, 0, torch.Generator().manual_seed(i))
        means = torch.randn(30, 3, generator=torch.Generator().manual_seed(10 + i))
        sf.save(s.replace(means=means, log_scales=s.log_scales - 2), root / f"{name}.ply")
        paths[name] = root / f"{name}.ply"
    paths["c"] = root / "c.ply"  # a different count
    sf.save(sf.load(paths["a"])[:20], paths["c"])
    return {"root": root, "models": ["--sfvae", str(root / "sf"), "--param", str(root / "pa")], **paths}


def run_json(capsys, argv: list[str]) -> dict:
    capsys.readouterr()
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def png_size(path: Path) -> tuple[int, int]:
    with Image.open(path) as im:
        return im.size


def test_robustness_json_and_plot(setup, capsys, tmp_path):
    res = run_json(capsys, ["vae", "robustness", str(setup["a"]), "--sigmas", "0,0.2", "--views", "1", "--width",
                            "32", "--height", "24", "--out", str(tmp_path), "--json", *setup["models"]])
    assert res["sigmas"] == [0.0, 0.2] and len(res["sfvae"]) == 2 and len(res["param"]) == 2
    assert png_size(tmp_path / "robustness.png")[0] > 100
    assert json.loads((tmp_path / "robustness.json").read_text())["sfvae"] == res["sfvae"]
    assert main(["vae", "robustness", str(setup["a"]), "--sigmas", "0,-1", *setup["models"]]) == 2


def test_interpolate_single_gaussians_and_scenes(setup, capsys, tmp_path):
    res = run_json(capsys, ["vae", "interpolate", str(setup["a"]), str(setup["b"]), "--index-a", "2", "--index-b",
                            "5", "--steps", "4", "--tile", "32", "--out", str(tmp_path / "one"), "--json",
                            *setup["models"]])
    assert set(res["smoothness"]) == {"sfvae", "param", "theta", "theta_linear"} and res["pairs"] == 1
    assert png_size(tmp_path / "one" / "strip.png") == (4 * 32, 4 * (32 + 14))
    res = run_json(capsys, ["vae", "interpolate", str(setup["a"]), str(setup["b"]), "--steps", "3", "--pairs", "5",
                            "--tile", "32", "--out", str(tmp_path / "scene"), "--json", *setup["models"]])
    assert res["pairs"] == 5 and (tmp_path / "scene" / "strip.png").exists()


def test_interpolate_unequal_counts_is_a_clear_error(setup, capsys, tmp_path):
    capsys.readouterr()
    assert main(["vae", "interpolate", str(setup["a"]), str(setup["c"]), "--out", str(tmp_path),
                 *setup["models"]]) == 1
    assert "equal count" in capsys.readouterr().err


def test_cluster_json_ply_and_figure(setup, capsys, tmp_path):
    res = run_json(capsys, ["vae", "cluster", str(setup["a"]), str(setup["b"]), "--out", str(tmp_path), "--width",
                            "48", "--height", "32", "--json", *setup["models"]])
    assert res["k"] == 2 and res["count"] == 60
    for name in ("sfvae", "param", "theta"):
        assert set(res["ari"][name]) == {"features", "features+position"}
        labels = read_extra(tmp_path / f"clusters_{name}.ply")["cluster"]
        assert labels.shape == (60,) and set(labels.tolist()) <= {0, 1}
        assert len(sf.load(tmp_path / f"clusters_{name}.ply")) == 60
    assert png_size(tmp_path / "clusters.png")[0] == 7 * 48  # truth + 3 methods x 2 variants


def test_uniqueness_json(setup, capsys):
    res = run_json(capsys, ["vae", "uniqueness", "--n", "32", "--json", *setup["models"]])
    assert set(res["methods"]) == {"sfvae", "param", "theta"}
    assert res["methods"]["theta"]["all"]["median"] > res["methods"]["sfvae"]["all"]["median"]


def test_sample_grid_and_centres(setup, tmp_path):
    out = tmp_path / "gen.ply"
    assert main(["vae", "sample", "9", str(out), "--model", str(setup["root"] / "sf"), "--seed", "3", "--spacing",
                 "0.5"]) == 0
    s = sf.load(out)
    assert len(s) == 9 and torch.isfinite(s.log_scales).all()
    assert s.means[:, 0].max() - s.means[:, 0].min() == pytest.approx(1.0)
    assert main(["vae", "sample", "30", str(tmp_path / "at.ply"), "--model", str(setup["root"] / "pa"), "--centers",
                 str(setup["a"])]) == 0
    assert torch.allclose(sf.load(tmp_path / "at.ply").means, sf.load(setup["a"]).means)
    assert main(["vae", "sample", "5", str(tmp_path / "bad.ply"), "--model", str(setup["root"] / "pa"),
                 "--centers", str(setup["a"])]) == 1
