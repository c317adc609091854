"""Tests of splatfield.edit.expression: results equal the masks written out by hand; errors name the token."""

from __future__ import annotations

import pytest
import torch
from _edit_scenes import small_scene

from splatfield.edit import attribute, parse_expression, select


@pytest.fixture(scope="module")
def scene():
    s = small_scene(300, sh_degree=1, seed=3)
    return s.with_extras(label=torch.arange(300) % 5, chosen=torch.arange(300) % 3 == 0)


def test_expressions_equal_hand_written_masks(scene):
    o, smax, x = attribute(scene, "opacity"), attribute(scene, "scale_max"), scene.means[:, 0]
    label, chosen = scene.extras["label"], scene.extras["chosen"]
    cases = {
        "opacity > 0.5": o > 0.5,
        "0.2 < opacity <= 0.6": (o > 0.2) & (o <= 0.6),
        "opacity>0.5 and scale_max<0.08 or label == 2": ((o > 0.5) & (smax < 0.08)) | (label == 2),
        "opacity>0.5 and (scale_max<0.08 or label == 2)": (o > 0.5) & ((smax < 0.08) | (label == 2)),
        "not opacity > 0.5 AND x >= -0.1": ~(o > 0.5) & (x >= -0.1),
        "not not chosen": chosen,
        "chosen or label != 1": chosen | (label != 1),
        "x < -1e-1": x < -0.1,
        "-0.1 > x": x < -0.1,
        "scale_max < inf": torch.isfinite(smax),
    }
    for text, want in cases.items():
        assert torch.equal(select(scene, text), want), text


def test_names_are_listed_once_in_order():
    assert parse_expression("opacity > 0.1 and (x < 0 or opacity < 0.9) and label == 1").names == [
        "opacity", "x", "label"]


@pytest.mark.parametrize(("text", "message"), [
    ("opacity >> 0.05", r"unexpected '>' at column 10"),
    ("opacity = 1", r"unexpected character '=' at column 9 \(equality is '=='\)"),
    ("opacity > 0.5 && x > 0", r"unexpected character '&' at column 15"),
    ("(opacity > 0.5", r"unexpected end of expression at column 15 \(expected '\)'\)"),
    ("opacity 0.5", r"unexpected '0.5' at column 9 \(expected a comparison operator"),
    ("1 < 2", r"compares no attribute"),
    ("", r"empty"),
    ("__import__('os')", r"unexpected character \"'\""),
])
def test_syntax_errors_are_one_line_and_name_the_token(text, message):
    with pytest.raises(ValueError, match=message) as info:
        parse_expression(text)
    assert "\n" not in str(info.value)


def test_names_are_checked_against_the_scene(scene):
    with pytest.raises(ValueError, match="column 16: unknown attribute 'opacty'"):
        select(scene, "label == 1 and opacty > 0.1")
    with pytest.raises(ValueError, match="'label' is not a bool column"):
        select(scene, "label")
