"""What every format's writer and reader share: validation before writing, empty scenes, `file_info`, and
format detection of headerless .splat files."""

from __future__ import annotations

import os
import struct
import warnings

import numpy as np
import pytest
import torch

import splatfield as sf
from splatfield.errors import SplatFormatError, SplatValidationError
from splatfield.example import random_splats
from splatfield.io import compressed_ply, detect_format, file_info, ply, sog, splat, spz

WRITERS = {"ply": ply.write, "compressed_ply": compressed_ply.write, "spz": spz.write, "splat": splat.write,
           "sog": sog.write}
EXT = {"ply": ".ply", "compressed_ply": ".compressed.ply", "spz": ".spz", "splat": ".splat", "sog": ".sog"}


def _with(s: sf.Splats, field: str, row: int, value: float) -> sf.Splats:
    tensors = {f: getattr(s, f).clone() for f in ("means", "quats", "log_scales", "opacity_logits", "sh")}
    tensors[field].view(len(s), -1)[row, -1] = value
    return sf.Splats(**tensors)


@pytest.mark.parametrize("fmt", list(WRITERS))
@pytest.mark.parametrize(("field", "value"), [("means", float("nan")), ("quats", float("inf")),
                                              ("log_scales", float("-inf")), ("sh", float("nan")),
                                              ("opacity_logits", float("nan"))])
@pytest.mark.parametrize("via_save", [False, True])
def test_non_finite_values_are_rejected_and_the_existing_file_survives(tmp_path, fmt, field, value, via_save):
    path = tmp_path / f"scene{EXT[fmt]}"
    good = random_splats(20, 0, seed=1)
    WRITERS[fmt](good, path)
    before = path.read_bytes()
    bad = _with(_with(good, field, 3, value), field, 7, value)
    with pytest.raises(SplatValidationError, match=rf"{field}: 2 of 20 splats have NaN"):
        sf.save(bad, path) if via_save else WRITERS[fmt](bad, path)
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == [path.name]  # no temporary file left behind


@pytest.mark.parametrize("fmt", list(WRITERS))
def test_float64_values_beyond_float32_are_rejected(tmp_path, fmt):
    s = random_splats(5, 0, seed=2).to(dtype=torch.float64)
    with pytest.raises(SplatValidationError, match="means: 1 of 5"):
        WRITERS[fmt](_with(s, "means", 0, 1e300), tmp_path / f"x{EXT[fmt]}")
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("fmt", list(WRITERS))
def test_infinite_opacity_logits_are_legal(tmp_path, fmt):
    s = _with(_with(random_splats(8, 0, seed=3), "opacity_logits", 0, float("inf")), "opacity_logits", 1, -np.inf)
    WRITERS[fmt](s, tmp_path / f"x{EXT[fmt]}")
    r = sf.load(tmp_path / f"x{EXT[fmt]}")
    assert sorted(r.opacities.tolist())[0] == 0.0 and sorted(r.opacities.tolist())[-1] == 1.0


@pytest.mark.parametrize("fmt", list(WRITERS))
@pytest.mark.parametrize("degree", [0, 3])
def test_empty_scene_round_trip(tmp_path, fmt, degree):
    path = tmp_path / f"empty{EXT[fmt]}"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # .splat's dropped-bands warning, tested in test_splat.py
        sf.save(sf.Splats.empty(degree), path)
    r = sf.load(path)
    stored = 0 if fmt == "splat" else degree
    assert len(r) == 0 and r.sh_degree == stored and r.means.shape == (0, 3)
    assert file_info(path) == sf.io.FileInfo(fmt, 0, stored, file_info(path).details)


def test_file_info_describes_what_was_written(tmp_path):
    s = random_splats(300, 2, seed=4)
    for fmt in ("ply", "compressed_ply", "spz", "sog"):
        sf.save(s, tmp_path / f"a{EXT[fmt]}")
        info = file_info(tmp_path / f"a{EXT[fmt]}")
        assert (info.format, info.count, info.sh_degree) == (fmt, 300, 2)
    assert file_info(tmp_path / "a.spz").details == (
        "SPZ v4, positions with 12 fractional bits: 1/4,096-unit steps within +-2,048")
    assert str(file_info(tmp_path / "a.ply")) == "300 splats, SH degree 2"
    assert file_info(tmp_path / "a.sog").details == "SOG v2 bundle, 256-entry SH palette"
    with pytest.warns(sf.errors.DataLossWarning):
        sf.save(s, tmp_path / "a.splat")
    assert file_info(tmp_path / "a.splat") == sf.io.FileInfo("splat", 300, 0)
    spz.write(s, tmp_path / "far.spz", fractional_bits=9)
    assert "9 fractional bits: 1/512-unit steps within +-16,384" in str(file_info(tmp_path / "far.spz"))


# ------------------------------------------------------------------ headerless .splat vs magic bytes
def _splat_starting_with(path, magic: bytes, n: int = 4) -> sf.Splats:
    """A valid .splat file whose first position float is the 4 bytes ``magic``."""
    s = random_splats(n, 0, seed=5)
    (x,) = struct.unpack("<f", magic)
    means = s.means.clone()
    means[0, 0] = x
    s = s.replace(means=means)
    splat.write(s, path)
    assert path.read_bytes()[:4] == magic
    return s


@pytest.mark.parametrize("magic", [b"ply\n", b"NGSP", b"\x1f\x8b\x08\x00", b"PK\x03\x04"])
def test_splat_file_whose_bytes_spell_another_magic_still_loads(tmp_path, magic):
    path = tmp_path / "odd.splat"
    s = _splat_starting_with(path, magic)
    assert detect_format(path) == "splat"
    assert torch.equal(sf.load(path).means, s.means)
    # named otherwise, the content decides and its reader reports the problem
    renamed = tmp_path / {b"p": "odd.ply", b"N": "odd.spz", b"\x1f": "odd.spz", b"P": "odd.sog"}[magic[:1]]
    os.rename(path, renamed)
    with pytest.raises(SplatFormatError):
        sf.load(renamed)


@pytest.mark.parametrize("fmt", ["ply", "compressed_ply", "spz", "sog"])
def test_real_file_misnamed_splat_is_read_by_its_content(tmp_path, fmt):
    s = random_splats(10, 0, seed=6)
    WRITERS[fmt](s, tmp_path / "real.splat")
    assert detect_format(tmp_path / "real.splat") == fmt
    assert len(sf.load(tmp_path / "real.splat")) == 10
