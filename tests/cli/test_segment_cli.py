"""End-to-end tests of `splatfield segment` and `splatfield render --labels`, in-process through the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

import splatfield as sf
from splatfield.cli import main
from splatfield.example import random_quats
from splatfield.segment import adjusted_rand_index


def _two_balls(n: int = 200) -> tuple[sf.Splats, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    d = torch.randn(2 * n, 3, generator=g)
    d = d / d.norm(dim=1, keepdim=True) * 0.25 * torch.rand(2 * n, 1, generator=g) ** (1 / 3)
    truth = torch.cat([torch.ones(n), torch.full((n,), 2.0)]).long()
    means = d + torch.where(truth[:, None] == 1, -0.6, 0.6) * torch.tensor([1.0, 0.0, 0.0])
    s = sf.Splats(means=means, quats=random_quats(2 * n, g), log_scales=torch.full((2 * n, 3), -3.1),
                  opacity_logits=torch.full((2 * n,), 4.0), sh=torch.rand(2 * n, 1, 3, generator=g) - 0.5)
    return s, truth


@pytest.fixture(scope="module")
def scenes(tmp_path_factory) -> tuple[Path, Path, torch.Tensor]:
    folder = tmp_path_factory.mktemp("segment")
    s, truth = _two_balls()
    plain, labelled = folder / "plain.ply", folder / "labelled.ply"
    sf.save(s, plain)
    sf.save(s.with_extras(label=truth.int()), labelled)
    return plain, labelled, truth


def test_render_labels_then_segment_from_those_masks(scenes, tmp_path, capsys):
    plain, labelled, truth = scenes
    views = tmp_path / "views"
    assert main(["render", str(labelled), "--out", str(views), "--views", "6", "--width", "64", "--height", "48",
                 "--labels"]) == 0
    masks = sorted((views / "labels").iterdir())
    assert [m.name for m in masks] == [f"orbit_{i:03d}.png" for i in range(6)]
    assert (views / "overlay_000.png").exists() and (views / "labels_sheet.png").exists()
    capsys.readouterr()
    out = tmp_path / "out.ply"
    assert main(["segment", str(plain), str(out), "--masks", str(views / "labels"), "--cameras",
                 str(views / "cameras.json"), "--unseen", "nearest"]) == 0
    err = capsys.readouterr().err
    assert "lifted 6 of 6 views' masks" in err and "label 1: 200 splats" in err and "label 2: 200 splats" in err
    got = sf.load(out)
    assert torch.equal(got.extras["label"].long(), truth)
    obj = tmp_path / "obj.ply"
    assert main(["edit", str(out), str(obj), "--keep", "label==2"]) == 0
    kept = sf.load(obj)
    assert len(kept) == 200 and bool((kept.extras["label"] == 2).all())


def test_segment_refines_and_reports_json(scenes, tmp_path, capsys):
    plain, labelled, _ = scenes
    views = tmp_path / "views"
    assert main(["render", str(labelled), "--out", str(views), "--views", "4", "--width", "48", "--height", "36",
                 "--labels"]) == 0
    capsys.readouterr()
    out = tmp_path / "refined.ply"
    assert main(["segment", str(plain), str(out), "--masks", str(views / "labels"), "--cameras",
                 str(views / "cameras.json"), "--refine-boundaries", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["views"] == 4 and info["splats"] == 400
    assert len(sf.load(out)) == 400 + info["split"]
    assert sum(info["labels"].values()) == 400 + info["split"]


def test_segment_clusters_without_masks(scenes, tmp_path, capsys):
    plain, _, truth = scenes
    out = tmp_path / "clusters.ply"
    capsys.readouterr()
    assert main(["segment", str(plain), str(out), "--clusters", "2", "--features", "position", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["k"] == 2 and sorted(info["labels"].values()) == [200, 200]
    assert adjusted_rand_index(sf.load(out).extras["label"], truth) == 1.0
    split = tmp_path / "parts.ply"
    assert main(["segment", str(plain), str(split), "--clusters", "1", "--features", "position",
                 "--split-components"]) == 0
    assert adjusted_rand_index(sf.load(split).extras["label"], truth) == 1.0


@pytest.mark.parametrize("args, message", [
    ([], "either --masks"),
    (["--clusters", "2", "--masks", "."], "either --masks"),
    (["--masks", "."], "needs --cameras"),
    (["--clusters", "2", "--features", "latent,depth"], "--features"),
])
def test_segment_usage_errors(scenes, tmp_path, capsys, args, message):
    plain, _, _ = scenes
    capsys.readouterr()
    assert main(["segment", str(plain), str(tmp_path / "o.ply"), *args]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "o.ply").exists()


def test_render_labels_needs_a_labelled_scene(scenes, tmp_path, capsys):
    plain, _, _ = scenes
    capsys.readouterr()
    assert main(["render", str(plain), "--out", str(tmp_path / "r"), "--labels", "--views", "1"]) == 2
    assert "'label' column" in capsys.readouterr().err


def test_a_mask_folder_matching_no_camera_is_an_error(scenes, tmp_path, capsys):
    plain, labelled, _ = scenes
    views = tmp_path / "views"
    assert main(["render", str(labelled), "--out", str(views), "--views", "2", "--width", "32", "--height", "24",
                 "--labels"]) == 0
    (views / "labels" / "extra.png").write_bytes((views / "labels" / "orbit_000.png").read_bytes())
    for m in (views / "labels").glob("orbit_*.png"):
        m.rename(m.with_name("x" + m.name))
    capsys.readouterr()
    assert main(["segment", str(plain), str(tmp_path / "o.ply"), "--masks", str(views / "labels"), "--cameras",
                 str(views / "cameras.json")]) == 1
    assert "not one per camera" in capsys.readouterr().err
