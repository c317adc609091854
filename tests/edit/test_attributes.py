"""Tests of splatfield.edit.attributes: activated and stored values, PLY naming, ranges and labels."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from _edit_scenes import small_scene

import splatfield as sf
from splatfield.edit import attribute, has_label, in_range
from splatfield.sh import C0


def test_activated_and_raw_values():
    s = small_scene(20, sh_degree=1)
    torch.testing.assert_close(attribute(s, "opacity"), torch.sigmoid(s.opacity_logits))
    assert torch.equal(attribute(s, "opacity_raw"), s.opacity_logits)
    torch.testing.assert_close(attribute(s, "scale_max"), s.scales.max(1).values)
    torch.testing.assert_close(attribute(s, "scale_1"), s.scales[:, 1])
    assert torch.equal(attribute(s, "scale_1_raw"), s.log_scales[:, 1])
    torch.testing.assert_close(attribute(s, "volume"), 4 / 3 * math.pi * s.scales.prod(1))
    rgb = s.sh[:, 0] * C0 + 0.5
    torch.testing.assert_close(attribute(s, "g"), rgb[:, 1])
    torch.testing.assert_close(attribute(s, "f_dc_2"), rgb[:, 2])
    torch.testing.assert_close(attribute(s, "luminance"), rgb @ torch.tensor([0.2126, 0.7152, 0.0722]))
    assert torch.equal(attribute(s, "rot_0"), s.quats[:, 0]) and torch.equal(attribute(s, "z"), s.means[:, 2])


def test_f_rest_names_follow_the_ply_file_order(tmp_path):
    s = small_scene(10, sh_degree=2)
    sf.save(s, tmp_path / "s.ply")
    data = (tmp_path / "s.ply").read_bytes()
    header, body = data.split(b"end_header\n", 1)
    names = [line.split()[-1].decode() for line in header.splitlines() if line.startswith(b"property")]
    table = np.frombuffer(body, dtype=np.float32).reshape(10, len(names))
    for i in (0, 7, 8, 23):
        np.testing.assert_array_equal(attribute(s, f"f_rest_{i}").numpy(), table[:, names.index(f"f_rest_{i}")])
    with pytest.raises(ValueError, match="f_rest_0..f_rest_23"):
        attribute(s, "f_rest_24")


def test_extras_unknown_names_and_ranges():
    s = small_scene(12, sh_degree=0).with_extras(label=torch.arange(12) % 3, normal=torch.zeros(12, 3))
    assert torch.equal(attribute(s, "label"), torch.arange(12) % 3)
    with pytest.raises(ValueError, match="one-value"):
        attribute(s, "normal")
    with pytest.raises(ValueError, match="unknown attribute 'opacty'.*label"):
        attribute(s, "opacty")
    o = attribute(s, "opacity")
    assert torch.equal(in_range(s, "opacity", 0.3, 0.7), (o >= 0.3) & (o <= 0.7))
    assert torch.equal(in_range(s, "opacity", lo=0.5), o >= 0.5)
    assert torch.equal(has_label(s, "label", [0, 2]), (torch.arange(12) % 3) != 1)
    nan = s.replace(opacity_logits=torch.full((12,), float("nan")))
    assert not in_range(nan, "opacity").any()  # NaN is in no range
