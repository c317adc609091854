"""`splatfield compress` and decompression by `splatfield convert`."""

from __future__ import annotations

import json

from _scenes import surface_scene

import splatfield as sf
from splatfield.cli import main


def test_compress_json_then_convert(tmp_path, capsys):
    src = tmp_path / "in.ply"
    sf.save(surface_scene(600, 0, seed=4), src)
    assert main(["compress", str(src), str(tmp_path / "out.sfz"), "--target-psnr", "30", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["bytes"] == (tmp_path / "out.sfz").stat().st_size
    assert out["psnr"] >= 30 and 0 < out["lpips"] < 1 and out["ssim"] > 0.5
    assert out["ratio_vs_ply"] == src.stat().st_size / out["bytes"]
    assert main(["convert", str(tmp_path / "out.sfz"), str(tmp_path / "back.ply")]) == 0
    back = sf.load(tmp_path / "back.ply")
    assert back == sf.load(tmp_path / "out.sfz")
    # what compress reported is what compare measures
    assert main(["compare", str(src), str(tmp_path / "back.ply"), "--json"]) == 0
    cmp = json.loads(capsys.readouterr().out)
    assert abs(cmp["psnr"] - out["psnr"]) < 1e-6


def test_errors_are_one_line(tmp_path, capsys):
    src = tmp_path / "in.ply"
    sf.save(surface_scene(100, 0), src)
    assert main(["compress", str(src), str(tmp_path / "out.ply")]) == 2
    assert "must be an .sfz file" in capsys.readouterr().err
    (tmp_path / "bad.sfz").write_bytes(b"SFZ\x00" + b"\x01" * 40)
    assert main(["convert", str(tmp_path / "bad.sfz"), str(tmp_path / "x.ply")]) == 1
    err = capsys.readouterr().err
    assert "bad.sfz" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x.ply").exists()
