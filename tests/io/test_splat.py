"""antimatter15 .splat: record layout, quantisation error bounds, alpha / rotation edge cases, bad input."""

from __future__ import annotations

import contextlib
import os
import warnings

import numpy as np
import pytest
import torch

import splatfield as sf
from splatfield.errors import DataLossWarning, SplatFormatError, SplatValidationError
from splatfield.example import random_splats
from splatfield.io import splat
from splatfield.sh import C0


@contextlib.contextmanager
def _no_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        yield


def _records(path) -> np.ndarray:
    return np.fromfile(path, dtype=splat.RECORD)


def test_record_layout(tmp_path):
    s = sf.Splats(
        means=torch.tensor([[1.0, -2.0, 3.5]]),
        quats=torch.tensor([[2.0, 0.0, 0.0, 0.0]]),
        log_scales=torch.log(torch.tensor([[0.5, 0.25, 2.0]])),
        opacity_logits=torch.tensor([0.0]),
        sh=((torch.tensor([[[1.0, 0.0, 0.5]]]) - 0.5) / C0),
    )
    splat.write(s, tmp_path / "one.splat")
    data = (tmp_path / "one.splat").read_bytes()
    assert len(data) == 32
    assert np.frombuffer(data[:24], "<f4").tolist() == [1.0, -2.0, 3.5, 0.5, 0.25, 2.0]
    assert list(data[24:28]) == [255, 0, 128, 128]  # rgb, alpha = 0.5 * 255 rounded
    assert list(data[28:32]) == [255, 128, 128, 128]  # w = 1 -> 256 clamped


@pytest.mark.parametrize("degree", [0, 3])
def test_round_trip_error_bounds(tmp_path, degree):
    s = random_splats(2000, degree, seed=degree)
    with pytest.warns(DataLossWarning, match="bands 1-3 of the splats dropped") if degree else _no_warning():
        splat.write(s, tmp_path / "a.splat")
    r = splat.read(tmp_path / "a.splat")
    assert len(r) == len(s) and r.sh_degree == 0
    assert torch.equal(r.means, s.means)
    torch.testing.assert_close(r.log_scales, s.log_scales, rtol=0, atol=1e-6)
    colour = (0.5 + C0 * s.sh[:, 0]).clamp(0, 1)
    assert ((0.5 + C0 * r.sh[:, 0]) - colour).abs().max() <= 0.5 / 255 + 1e-6
    assert (r.opacities - s.opacities).abs().max() <= 0.5 / 255 + 1e-6
    dot = (r.unit_quats * s.unit_quats).sum(1).abs().clamp(max=1)
    angle = 2 * torch.acos(dot)
    assert angle.max() < 0.02  # each component within 1/128 before renormalising
    torch.testing.assert_close(r.quats.norm(dim=1), torch.ones(len(r)))


def test_rewrite_is_stable(tmp_path):
    s = random_splats(2000, 1, seed=5)
    with pytest.warns(DataLossWarning, match="SH band 1 of the splats dropped"):
        splat.write(s, tmp_path / "a.splat")
    splat.write(splat.read(tmp_path / "a.splat"), tmp_path / "b.splat")
    a, b = _records(tmp_path / "a.splat"), _records(tmp_path / "b.splat")
    for field in ("position", "rgba"):
        np.testing.assert_array_equal(a[field], b[field])
    np.testing.assert_allclose(a["scale"], b["scale"], rtol=3e-7)  # log_scales is float32
    assert np.abs(a["rotation"].astype(int) - b["rotation"].astype(int)).max() <= 1


def test_alpha_extremes_and_zero_rotation(tmp_path):
    rec = np.zeros(3, dtype=splat.RECORD)
    rec["scale"] = 0.1
    rec["rgba"] = [[10, 20, 30, 255], [0, 0, 0, 0], [255, 255, 255, 128]]
    rec["rotation"] = [[128, 128, 128, 128], [128, 255, 128, 128], [0, 128, 128, 128]]
    (tmp_path / "e.splat").write_bytes(rec.tobytes())
    r = splat.read(tmp_path / "e.splat")
    assert r.opacity_logits[0] == float("inf") and r.opacity_logits[1] == float("-inf")
    assert r.opacities[0] == 1.0 and r.opacities[1] == 0.0
    torch.testing.assert_close(r.opacities[2], torch.tensor(128 / 255))
    assert torch.equal(r.quats[0], torch.tensor([1.0, 0, 0, 0]))
    torch.testing.assert_close(r.quats[1], torch.tensor([0.0, 1.0, 0, 0]))
    torch.testing.assert_close(r.quats[2], torch.tensor([-1.0, 0, 0, 0]))
    torch.testing.assert_close(0.5 + C0 * r.sh[0, 0], torch.tensor([10, 20, 30]) / 255.0)
    splat.write(r, tmp_path / "e2.splat")
    np.testing.assert_array_equal(_records(tmp_path / "e2.splat")["rgba"], rec["rgba"])


def test_sort_option(tmp_path):
    s = random_splats(300, 0, seed=6)
    splat.write(s, tmp_path / "kept.splat")
    splat.write(s, tmp_path / "sorted.splat", sort=True)
    kept, ordered = splat.read(tmp_path / "kept.splat"), splat.read(tmp_path / "sorted.splat")
    assert torch.equal(kept.means, s.means)
    order = torch.argsort(-(s.scales.double().prod(1) * s.opacities.double()), stable=True)
    assert torch.equal(ordered.means, s.means[order])


def test_load_save_dispatch_and_empty(tmp_path):
    s = random_splats(10, 2, seed=7)
    with pytest.warns(DataLossWarning):
        sf.save(s, tmp_path / "x.splat")
    assert sf.io.detect_format(tmp_path / "x.splat") == "splat"
    assert torch.equal(sf.load(tmp_path / "x.splat").means, s.means)
    splat.write(sf.Splats.empty(), tmp_path / "empty.splat")
    assert (tmp_path / "empty.splat").stat().st_size == 0
    assert len(splat.read(tmp_path / "empty.splat")) == 0
    assert splat.read(tmp_path / "x.splat", dtype=torch.float64).dtype == torch.float64


def test_size_not_multiple_of_32(tmp_path):
    path = tmp_path / "bad.splat"
    path.write_bytes(b"\x00" * 70)
    with pytest.raises(SplatFormatError, match="70 bytes is not a multiple of the 32-byte") as info:
        splat.read(path)
    assert str(path) in str(info.value)


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("position", np.nan, "means: 1 of 4 splats have NaN/Inf"),
        ("position", np.inf, "means: 1 of 4 splats have NaN/Inf"),
        ("scale", 0.0, "log_scales: 1 of 4 splats have NaN/Inf"),
        ("scale", -1.0, "log_scales: 1 of 4 splats have NaN/Inf"),
    ],
)
def test_invalid_records(tmp_path, field, value, message):
    rec = np.zeros(4, dtype=splat.RECORD)
    rec["scale"] = 1.0
    rec[field][2, 1] = value
    (tmp_path / "v.splat").write_bytes(rec.tobytes())
    with pytest.raises(SplatFormatError, match=message):
        splat.read(tmp_path / "v.splat")


def test_invalid_splats_leave_existing_file(tmp_path):
    path = tmp_path / "keep.splat"
    splat.write(random_splats(5, 0, seed=8), path)
    before = path.read_bytes()
    s = random_splats(5, 0, seed=9)
    quats = s.quats.clone()
    quats[1] = 0.0
    with pytest.raises(SplatValidationError, match="zero-length quaternion"):
        splat.write(s.replace(quats=quats), path)
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ["keep.splat"]
