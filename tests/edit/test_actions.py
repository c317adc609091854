"""Tests of splatfield.edit.actions: the registry, order, values as text or Python, checks before work."""

from __future__ import annotations

import pytest
import torch
from _edit_scenes import labelled, small_scene

from splatfield.edit import ACTIONS, apply_actions, crop_box, crop_sphere, keep, translate
from splatfield.edit.frames import euler_to_rotmat
from splatfield.lod import decimate


def test_actions_apply_in_the_order_given():
    s = small_scene(300, sh_degree=1)
    box = "-0.2,-0.2,-0.2,0.2,0.2,0.2"
    a = apply_actions(s, [("translate", "0.2,0,0"), ("crop-box", box)], frame="ply")
    b = apply_actions(s, [("crop-box", box), ("translate", "0.2,0,0")], frame="ply")
    assert a == crop_box(translate(s, (0.2, 0, 0)), (-0.2,) * 3, (0.2,) * 3)
    assert b == translate(crop_box(s, (-0.2,) * 3, (0.2,) * 3), (0.2, 0, 0))
    assert len(a) != len(b) or not torch.equal(a.means, b.means)


def test_text_and_python_values_and_underscored_names_are_alike():
    s = labelled(small_scene(100, sh_degree=2))
    text = apply_actions(s, [("rotate", "10,20,30"), ("crop_sphere", "0,0,0,0.4"), ("keep", "label != 2"),
                             ("sh-degree", "1"), ("scale", "2")])
    python = apply_actions(s, [("rotate", (10, 20, 30)), ("crop-sphere", (0, 0, 0, 0.4)), ("keep", "label != 2"),
                               ("sh_degree", 1), ("scale", 2.0)])
    assert text == python and text.sh_degree == 1 and 0 < len(text) < 100
    assert 2 not in text.extras["label"].tolist()


def test_rotate_uses_the_euler_convention_in_the_frame():
    s = small_scene(20, sh_degree=0)
    out = apply_actions(s, [("rotate", "0,0,90")], frame="ply")
    r = torch.tensor(euler_to_rotmat((0, 0, 90)), dtype=torch.float32)
    torch.testing.assert_close(out.means, s.means @ r.T, atol=1e-6, rtol=0)


def test_every_action_is_checked_before_any_runs():
    s = small_scene(10)
    seen = []
    with pytest.raises(ValueError, match=r"--scale: expects a factor > 0"):
        apply_actions(s, [("translate", "1,0,0"), ("scale", "-2")], on_action=seen.append)
    assert seen == []
    for bad, message in [(("rotate", "1,2"), "--rotate: expects x,y,z"), (("crop-box", "1,1,1,0,0,0"), "minimum"),
                         (("sh-degree", "4"), "0..3"), (("morton", "yes"), "takes no value"),
                         (("keep", "opacity >"), "bad expression"), (("warp", "1"), "unknown action 'warp'"),
                         (("decimate", "150%"), "0..100"), (("decimate", "half"), "a splat count"),
                         (("filter-nan",), r"\(name, value\) pair")]:
        with pytest.raises(ValueError, match=message):
            apply_actions(s, [bad])
    with pytest.raises(ValueError, match="frame"):
        apply_actions(s, [], frame="opengl")


def test_results_report_counts_and_notes():
    s = small_scene(50)
    seen = []
    out = apply_actions(s, [("delete", "opacity < 0.5"), ("remove-floaters", None), ("morton", None)],
                        on_action=seen.append)
    assert [r.name for r in seen] == ["delete", "remove-floaters", "morton"]
    assert seen[0].before == 50 and seen[0].after == len(keep(s, s.opacities >= 0.5)) == seen[1].before
    assert seen[-1].after == len(out) and "isolated" in seen[1].note


def test_decimate_merges_to_the_count_and_keeps_a_smaller_scene_whole():
    s = small_scene(120, sh_degree=1)
    assert len(apply_actions(s, [("decimate", "25%")])) == 30
    after_crop = apply_actions(s, [("crop-sphere", "0,0,0,0.3"), ("decimate", "40")])
    assert len(after_crop) == min(40, len(crop_sphere(s, (0, 0, 0), 0.3)))
    assert apply_actions(s, [("decimate", "500")]) == s
    assert apply_actions(s, [("decimate", "12")]) == decimate(s, 12)


def test_the_registry_names_every_action_once_with_help():
    assert len(ACTIONS) == len(set(ACTIONS)) and all(spec.help for spec in ACTIONS.values())
    assert {"translate", "rotate", "scale", "crop-box", "crop-sphere", "delete-box", "keep", "delete",
            "filter-nan", "sh-degree", "remove-floaters", "decimate", "morton"} <= set(ACTIONS)


def test_every_action_accepts_an_empty_scene():
    empty = small_scene(10, sh_degree=3)[:0]
    values = {"translate": "1,2,3", "rotate": "10,20,30", "scale": "2", "crop-box": "-1,-1,-1,1,1,1",
              "crop-sphere": "0,0,0,1", "delete-box": "-1,-1,-1,1,1,1", "keep": "opacity > 0.1",
              "delete": "scale_max > 1", "sh-degree": "1", "decimate": "50%"}
    actions = [(name, values.get(name)) for name in ACTIONS]
    out = apply_actions(empty, actions)
    assert len(out) == 0 and out.sh_degree == 1
