"""Every failure of the command line is one line on stderr with the right exit status, and writes nothing;
conversions say what they wrote."""

from __future__ import annotations

import json
import re
import struct
from pathlib import Path

import numpy as np
import pytest
import torch

import splatfield as sf
from splatfield.cli import main
from splatfield.example import random_splats
from splatfield.io import spz

ERROR, USAGE = 1, 2


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _one_line_failure(capsys, argv: list[str], status: int, match: str) -> str:
    capsys.readouterr()
    assert main(argv) == status
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert re.search(match, err), err
    return err


@pytest.fixture
def scenes(tmp_path, monkeypatch) -> Path:
    """A folder of good and broken inputs; commands run inside it."""
    monkeypatch.chdir(tmp_path)
    s = random_splats(300, 1, seed=1)
    for ext in (".ply", ".compressed.ply", ".spz"):
        sf.save(s, tmp_path / f"good{ext}")
        data = (tmp_path / f"good{ext}").read_bytes()
        (tmp_path / f"truncated{ext}").write_bytes(data[: len(data) // 2])
        (tmp_path / f"garbage{ext}").write_bytes(bytes(range(256)) * 3)
    sf.save(s.with_sh_degree(0), tmp_path / "good.splat")
    (tmp_path / "truncated.splat").write_bytes((tmp_path / "good.splat").read_bytes()[:-5])
    spz.write(s, tmp_path / "v3.spz", version=3)
    (tmp_path / "truncated_v3.spz").write_bytes((tmp_path / "v3.spz").read_bytes()[:-40])
    (tmp_path / "unknown.xyz").write_bytes(b"\x00" * 64)
    (tmp_path / "adir").mkdir()
    (tmp_path / "cams_garbage.json").write_text("{not json")
    (tmp_path / "cams_schema.json").write_text(json.dumps({"cameras": [{"width": 4}]}))
    (tmp_path / "cams_empty.json").write_text(json.dumps({"cameras": []}))
    (tmp_path / "not_latents.npz").write_bytes(b"PK but not a zip")
    np.savez(tmp_path / "no_arrays.npz", a=np.zeros(2))
    return tmp_path


RENDER = ["--views", "1", "--width", "32", "--height", "32"]
CASES = {
    # missing, directory, unknown inputs
    "info missing": (["info", "missing.ply"], ERROR, r"error: no such file: missing\.ply"),
    "convert missing": (["convert", "missing.spz", "out.ply"], ERROR, "no such file"),
    "render missing": (["render", "missing.ply", "--out", "r"], ERROR, "no such file"),
    "compare missing": (["compare", "good.ply", "missing.splat"], ERROR, "no such file"),
    "decode missing": (["decode", "missing.npz", "out.ply"], ERROR, r"missing\.npz: No such file or directory"),
    "info directory": (["info", "adir"], ERROR, "adir: Is a directory"),
    "convert directory": (["convert", "adir", "out.ply"], ERROR, "adir: Is a directory"),
    "unknown extension in": (["info", "unknown.xyz"], ERROR, "cannot tell the splat format"),
    # outputs
    "unknown extension out": (["convert", "good.ply", "out.xyz"], ERROR, "cannot tell the format from the extension"),
    "no such output folder": (["convert", "good.ply", "nofolder/out.spz"], ERROR, "folder nofolder does not exist"),
    "decode no such folder": (["decode", "no_arrays.npz", "nofolder/o.ply"], ERROR, "folder nofolder does not"),
    "output is a directory": (["convert", "good.ply", "adir/"], ERROR, "cannot tell the format"),
    # corrupt and truncated files of each format
    "truncated ply": (["convert", "truncated.ply", "out.spz"], ERROR, "truncated"),
    "garbage ply": (["convert", "garbage.ply", "out.spz"], ERROR, "does not look like a ply file"),
    "truncated compressed ply": (["convert", "truncated.compressed.ply", "out.spz"], ERROR, "truncated"),
    "garbage compressed ply": (["info", "garbage.compressed.ply"], ERROR, "does not look like a compressed_ply"),
    "truncated spz": (["convert", "truncated.spz", "out.ply"], ERROR, "truncated"),
    "truncated spz v3": (["convert", "truncated_v3.spz", "out.ply"], ERROR, "truncated gzip stream"),
    "garbage spz": (["info", "garbage.spz"], ERROR, "does not look like a spz file"),
    "truncated splat": (["convert", "truncated.splat", "out.ply"], ERROR, "not a multiple of the 32-byte"),
    "not latents": (["decode", "not_latents.npz", "out.ply"], ERROR, "not a latents file"),
    "latents lacking arrays": (["decode", "no_arrays.npz", "out.ply"], ERROR, "missing arrays centers, log_size"),
    # cameras, background and sizes
    "cameras missing": (["render", "good.ply", "--out", "r", "--cameras", "nope.json"], ERROR, "No such file"),
    "cameras garbage": (["render", "good.ply", "--out", "r", "--cameras", "cams_garbage.json"], ERROR, "not a JSON"),
    "cameras schema": (["render", "good.ply", "--out", "r", "--cameras", "cams_schema.json"], ERROR, "lacks the"),
    "cameras empty": (["compare", "good.ply", "good.spz", "--cameras", "cams_empty.json"], ERROR, "list is empty"),
    "cameras directory": (["render", "good.ply", "--out", "r", "--cameras", "adir"], ERROR, "no COLMAP model"),
    "background count": (["render", "good.ply", "--out", "r", "--background", "1,2"], USAGE, r"got '1,2'"),
    "background nan": (["render", "good.ply", "--out", "r", "--background", "nan,0,0"], USAGE, r"in \[0, 1\]"),
    "background range": (["compare", "good.ply", "good.ply", "--background", "0,2,0"], USAGE, r"in \[0, 1\]"),
    "zero views": (["render", "good.ply", "--out", "r", "--views", "0"], USAGE, "at least one view, got 0"),
    "zero width": (["render", "good.ply", "--out", "r", "--width", "0"], USAGE, "at least 1x1 pixels, got 0x480"),
    "tiny compare": (["compare", "good.ply", "good.spz", *RENDER[:2], "--width", "8"], USAGE, "at least 31x31"),
    # click's own usage errors, on one line too
    "unknown option": (["info", "good.ply", "--bogus"], USAGE, r"No such option: --bogus \(see 'splatfield info"),
    "missing option": (["render", "good.ply"], USAGE, "Missing option '--out'"),
    "bad integer": (["render", "good.ply", "--out", "r", "--views", "many"], USAGE, "Invalid value for '--views'"),
    "unknown command": (["rendr", "good.ply"], USAGE, "No such command 'rendr'"),
    "bits out of range": (["convert", "good.ply", "o.spz", "--spz-fractional-bits", "30"], USAGE, "or equal to 23"),
    "bits for ply": (["convert", "good.ply", "o.ply", "--spz-fractional-bits", "9"], USAGE, "applies to .spz"),
}


@pytest.mark.parametrize(("argv", "status", "match"), CASES.values(), ids=CASES.keys())
def test_bad_input_is_one_line_and_writes_nothing(scenes, capsys, argv, status, match):
    before = _files(scenes)
    _one_line_failure(capsys, argv, status, match)
    assert _files(scenes) == before


def test_bad_input_leaves_an_existing_output_untouched(scenes, capsys):
    (scenes / "out.spz").write_bytes(b"keep me")
    before = _files(scenes)
    for src in ("truncated.ply", "garbage.compressed.ply", "truncated.splat", "missing.ply"):
        _one_line_failure(capsys, ["convert", src, "out.spz"], ERROR, "error:")
    assert _files(scenes) == before


def _scene_reaching(tmp_path: Path, largest: float) -> Path:
    s = random_splats(200, 0, seed=2, extent=1.0)
    s = s.replace(means=s.means * (largest / float(s.means.abs().max())))
    sf.save(s, tmp_path / "big.ply")
    return tmp_path / "big.ply"


def test_convert_large_scene_to_spz_chooses_fractional_bits(tmp_path, capsys):
    big = _scene_reaching(tmp_path, 6000.0)
    capsys.readouterr()
    assert main(["convert", str(big), str(tmp_path / "big.spz")]) == 0
    err = capsys.readouterr().err.strip()
    assert err == (f"wrote {tmp_path / 'big.spz'}: 200 splats, SH degree 0; SPZ v4, positions with 10 fractional "
                   "bits: 1/1,024-unit steps within +-8,192")
    assert (sf.load(tmp_path / "big.spz").means - sf.load(big).means).abs().max() <= 0.5 / 1024 + 1e-4
    # forced: a setting that fits is written, one that does not is a one-line error
    assert main(["convert", str(big), str(tmp_path / "b9.spz"), "--spz-fractional-bits", "9"]) == 0
    assert spz.read_header(tmp_path / "b9.spz").fractional_bits == 9
    _one_line_failure(capsys, ["convert", str(big), str(tmp_path / "b12.spz"), "--spz-fractional-bits", "12"],
                      ERROR, r"error: the largest \|coordinate\| is 6,000, beyond the \+-2,048 .* at most 10 fit")
    huge = _scene_reaching(tmp_path, 1e7)
    _one_line_failure(capsys, ["convert", str(huge), str(tmp_path / "huge.spz")], ERROR,
                      "beyond SPZ's 24-bit fixed-point range")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b9.spz", "big.ply", "big.spz"]


def test_convert_to_splat_says_what_was_written_and_warns_once(tmp_path, capsys):
    src = tmp_path / "sh3.ply"
    sf.save(random_splats(100, 3, seed=3), src)
    capsys.readouterr()
    assert main(["convert", str(src), str(tmp_path / "out.splat")]) == 0
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines == [f"warning: {tmp_path / 'out.splat'}: .splat stores SH degree 0; SH bands 1-3 of the splats "
                     "dropped", f"wrote {tmp_path / 'out.splat'}: 100 splats, SH degree 0"]


def test_convert_shared_sh3_scene_to_splat(shared_scene, tmp_path, capsys):
    capsys.readouterr()
    assert main(["convert", str(shared_scene("fruit_drops_sh3.ply")), str(tmp_path / "f.splat")]) == 0
    *lines, summary = capsys.readouterr().err.strip().splitlines()
    assert summary.endswith(": 4,721 splats, SH degree 0")
    # .splat holds neither the file's `transform` column nor SH bands 1-3: one line each
    assert len(lines) == 2 and all(line.startswith("warning: ") for line in lines)
    assert lines[0].endswith("cannot store per-splat extras; dropped: transform")


def test_empty_scene_renders_and_compares(tmp_path, capsys):
    for ext in (".ply", ".compressed.ply", ".spz", ".splat"):
        sf.save(sf.Splats.empty(), tmp_path / f"empty{ext}")
    out = tmp_path / "r"
    assert main(["render", str(tmp_path / "empty.ply"), "--out", str(out), *RENDER]) == 0
    assert (out / "view_000.png").exists() and (out / "contact_sheet.png").exists()
    for ext in (".compressed.ply", ".spz", ".splat"):
        capsys.readouterr()
        assert main(["compare", str(tmp_path / "empty.ply"), str(tmp_path / f"empty{ext}"), *RENDER, "--json"]) == 0
        assert json.loads(capsys.readouterr().out)["psnr"] == 100.0
    assert main(["convert", str(tmp_path / "empty.spz"), str(tmp_path / "e2.compressed.ply")]) == 0
    assert "0 splats, SH degree 0" in capsys.readouterr().err


def test_splat_file_whose_first_bytes_spell_spz_magic(tmp_path, capsys):
    s = random_splats(3, 0, seed=4)
    means = s.means.clone()
    means[0, 0] = struct.unpack("<f", b"NGSP")[0]
    sf.save(s.replace(means=means), tmp_path / "odd.splat")
    capsys.readouterr()
    assert main(["info", str(tmp_path / "odd.splat"), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["format"] == "splat" and info["count"] == 3


def test_decode_latents_of_another_model_is_one_line(tmp_path, capsys):
    from splatfield.vae.codec import Latents

    Latents(torch.zeros(2, 3), torch.zeros(2), torch.zeros(2, 32), 0, "param-sh3@0123").save(tmp_path / "l.npz")
    _one_line_failure(capsys, ["decode", str(tmp_path / "l.npz"), str(tmp_path / "o.ply"), "--model", "param-sh0"],
                      ERROR, "error: latents were written by model 'param-sh3@0123'")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["l.npz"]


def test_a_corrupt_existing_output_is_overwritten(scenes, capsys):
    # the output's format comes from its name: a broken file already there does not block the write
    assert main(["convert", "good.ply", "garbage.spz"]) == 0
    assert len(sf.load(scenes / "garbage.spz")) == 300
