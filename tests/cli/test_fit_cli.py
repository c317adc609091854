"""`splatfield fit` and `splatfield eval` end to end, in-process through `splatfield.cli.main`."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

import splatfield as sf
from splatfield.cli import main

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "fit"))
from _fit_scenes import small_dataset  # noqa: E402


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fitcli")
    _, root = small_dataset(tmp / "data", layout="transforms", views=8)
    out = tmp / "scene.ply"
    code = main(["fit", str(root), str(out), "--iterations", "40", "--max-splats", "300", "--test-every", "4",
                 "--exposure"])
    return code, root, out


def test_fit_writes_the_scene_and_its_work_folder(fitted, capsys):
    code, _, out = fitted
    assert code == 0 and out.is_file()
    work = out.with_name("scene_fit")
    for name in ("cameras.json", "split.json", "log.csv", "eval.json", "report.md", "curves.png",
                 "test_views.png", "config.json", "latest.json"):
        assert (work / name).is_file(), name
    split = json.loads((work / "split.json").read_text())
    assert split["test"] == ["view_000.png", "view_004.png"] and len(split["train"]) == 6
    assert len(sf.load_cameras(work / "cameras.json")) == 8
    assert len(sf.load(out)) == json.loads((work / "eval.json").read_text())["n_splats"]
    assert json.loads((work / "config.json").read_text())["exposure"] is True


def test_eval_json_matches_the_fit_report(fitted, capsys):
    _, root, out = fitted
    capsys.readouterr()
    assert main(["eval", str(out), str(root), "--test-every", "4", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert {"psnr", "ssim", "lpips", "views"} <= set(result)
    assert [v["name"] for v in result["views"]] == ["view_000.png", "view_004.png"]
    report = json.loads((out.with_name("scene_fit") / "eval.json").read_text())["test"]
    assert result["psnr"] == pytest.approx(report["psnr"], abs=1e-3)  # the PLY stores float32: the same scene
    assert main(["eval", str(out), str(root), "--test-every", "4", "--split", "all", "--json"]) == 0
    assert len(json.loads(capsys.readouterr().out)["views"]) == 8


def test_distorted_colmap_model_is_one_line_exit_1(tmp_path, capsys):
    _, root = small_dataset(tmp_path / "data", layout="colmap-text", views=2)
    cams = tmp_path / "data" / "sparse" / "0" / "cameras.txt"
    lines = []
    for ln in cams.read_text().splitlines():
        if not ln.startswith("#"):  # CAMERA_ID PINHOLE W H fx fy cx cy -> SIMPLE_RADIAL W H f cx cy k
            cam_id, _, w, h, fx, _, cx, cy = ln.split()
            ln = f"{cam_id} SIMPLE_RADIAL {w} {h} {fx} {cx} {cy} 0.02"
        lines.append(ln + "\n")
    cams.write_text("".join(lines))
    capsys.readouterr()
    assert main(["fit", str(root), str(tmp_path / "x.ply")]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "distorted SIMPLE_RADIAL model" in err
    assert not (tmp_path / "x.ply").exists()


def test_bad_arguments_fail_before_any_work(tmp_path, capsys):
    assert main(["fit", str(tmp_path), str(tmp_path / "x.ply"), "--downscale", "2", "--max-side", "100"]) == 2
    assert main(["fit", str(tmp_path), str(tmp_path / "x.xyz")]) == 1
    assert "cannot tell the format" in capsys.readouterr().err
