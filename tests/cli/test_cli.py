"""End-to-end tests of the command line, run in-process through `splatfield.cli.main`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

import splatfield as sf
from splatfield.cli import main
from splatfield.example import random_splats
from splatfield.io.ply import read_extra


@pytest.fixture(scope="module")
def example_ply(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("cli") / "example.ply"
    assert main(["example", str(path), "--sh-degree", "1"]) == 0
    return path


def run_json(capsys, argv: list[str]) -> dict:
    capsys.readouterr()
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_info_json(example_ply, capsys):
    info = run_json(capsys, ["info", str(example_ply), "--json"])
    assert info["format"] == "ply" and info["sh_degree"] == 1 and info["count"] > 10_000
    assert len(info["bounds"]["min"]) == 3 and 0 < info["opacity"]["median"] <= 1


def test_info_table_mentions_count(example_ply, capsys):
    assert main(["info", str(example_ply)]) == 0
    assert "splats" in capsys.readouterr().out


@pytest.mark.parametrize("ext", [".spz", ".compressed.ply", ".splat", ".ply"])
def test_convert_keeps_count(example_ply, tmp_path, capsys, ext):
    dst = tmp_path / f"out{ext}"
    assert main(["convert", str(example_ply), str(dst)]) == 0
    n = run_json(capsys, ["info", str(example_ply), "--json"])["count"]
    assert run_json(capsys, ["info", str(dst), "--json"])["count"] == n


def test_convert_to_and_from_sog(example_ply, tmp_path, capsys):
    n = run_json(capsys, ["info", str(example_ply), "--json"])["count"]
    (tmp_path / "folder").mkdir()
    for dst in (tmp_path / "out.sog", tmp_path / "folder" / "meta.json"):
        assert main(["convert", str(example_ply), str(dst)]) == 0
        info = run_json(capsys, ["info", str(dst), "--json"])
        assert info["format"] == "sog" and info["count"] == n and info["sh_degree"] == 1
        back = tmp_path / "back.ply"
        assert main(["convert", str(dst), str(back)]) == 0
        assert run_json(capsys, ["info", str(back), "--json"])["count"] == n
    # the folder form converts from its folder too
    assert main(["convert", str(tmp_path / "folder"), str(tmp_path / "from_folder.spz")]) == 0


def test_convert_sh_degree(example_ply, tmp_path, capsys):
    dst = tmp_path / "sh3.ply"
    assert main(["convert", str(example_ply), str(dst), "--sh-degree", "3"]) == 0
    assert run_json(capsys, ["info", str(dst), "--json"])["sh_degree"] == 3


def test_render_writes_views_cameras_and_sheet(example_ply, tmp_path):
    out = tmp_path / "r"
    assert main(["render", str(example_ply), "--out", str(out), "--views", "3", "--width", "64",
                 "--height", "48"]) == 0
    pngs = sorted(out.glob("view_*.png"))
    assert len(pngs) == 3 and (out / "contact_sheet.png").exists()
    img = np.asarray(Image.open(pngs[0]))
    assert img.shape == (48, 64, 3) and img.std() > 5  # the scene is visible, not a blank frame
    cams = json.loads((out / "cameras.json").read_text())["cameras"]
    assert len(cams) == 3
    # rendering again from the written cameras reproduces the images exactly
    out2 = tmp_path / "r2"
    assert main(["render", str(example_ply), "--out", str(out2), "--cameras", str(out / "cameras.json")]) == 0
    assert np.array_equal(np.asarray(Image.open(out2 / "view_000.png")), img)


def test_compare_identical_and_degraded(example_ply, tmp_path, capsys):
    same = run_json(capsys, ["compare", str(example_ply), str(example_ply), "--views", "2", "--width", "64",
                             "--height", "48", "--json"])
    assert same["psnr"] == 100.0 and same["ssim"] == pytest.approx(1.0) and same["lpips"] == pytest.approx(0, abs=1e-6)
    assert len(same["views"]) == 2
    low = tmp_path / "low.splat"  # SH dropped and values quantised: visibly different
    assert main(["convert", str(example_ply), str(low)]) == 0
    diff = run_json(capsys, ["compare", str(example_ply), str(low), "--views", "2", "--width", "64",
                             "--height", "48", "--json", "--out", str(tmp_path / "cmp")])
    assert 15 < diff["psnr"] < 100 and diff["lpips"] > 0
    assert (tmp_path / "cmp" / "compare_000.png").exists()


def test_bad_input_is_one_line_error_and_existing_output_survives(tmp_path, capsys):
    bad = tmp_path / "bad.ply"
    bad.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 1000000\nproperty float x\nend_header\n")
    dst = tmp_path / "existing.spz"
    dst.write_bytes(b"keep me")
    capsys.readouterr()
    assert main(["convert", str(bad), str(dst)]) == 1
    err = capsys.readouterr().err
    assert "error:" in err and "Traceback" not in err
    assert dst.read_bytes() == b"keep me"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.ply", "existing.spz"]


def test_missing_file_and_usage_errors(tmp_path):
    assert main(["info", str(tmp_path / "nope.ply")]) == 1
    assert main(["info", "--bogus"]) == 2
    assert main(["example", str(tmp_path / "x.ply"), "--sh-degree", "5"]) == 2


def test_every_command_help_has_an_example(capsys):
    for cmd in ["info", "convert", "render", "compare", "example"]:
        capsys.readouterr()
        assert main([cmd, "--help"]) == 0
        assert "Example:" in capsys.readouterr().out


def test_convert_ply_to_ply_keeps_extra_columns(shared_scene, tmp_path):
    src = shared_scene("fruit_drops_sh3.ply")  # SuperSplat's float vertex property `transform`
    dst = tmp_path / "out.ply"
    assert main(["convert", str(src), str(dst)]) == 0
    np.testing.assert_array_equal(read_extra(dst)["transform"], read_extra(src)["transform"])
    assert dst.read_bytes() == src.read_bytes()  # graphdeco's layout plus `transform`: rewritten as it was


@pytest.mark.parametrize(("ext", "fmt"), [(".spz", "SPZ"), (".splat", ".splat"),
                                          (".compressed.ply", "compressed PLY")])
def test_convert_to_a_format_without_extras_warns_in_one_line(tmp_path, capsys, ext, fmt):
    src, dst = tmp_path / "labelled.ply", tmp_path / f"out{ext}"
    s = random_splats(50, 0, seed=1)
    sf.save(s.with_extras(label=torch.arange(50, dtype=torch.int32), lod=torch.zeros(50, dtype=torch.uint8)), src)
    capsys.readouterr()
    assert main(["convert", str(src), str(dst)]) == 0
    err = capsys.readouterr().err.splitlines()
    assert [line for line in err if "warning" in line.lower()] == [
        f"warning: {dst}: {fmt} cannot store per-splat extras; dropped: label, lod"
    ]
    assert len(sf.load(dst)) == 50
