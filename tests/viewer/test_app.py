"""The viewer's server side without a browser: panel, viewpoints, reference frames, labels, selection, level of
detail and collision."""

from __future__ import annotations

import shlex

import numpy as np
import pytest
import torch

import splatfield as sf
from splatfield.cli import main
from splatfield.example import random_splats
from splatfield.palette import PALETTE
from splatfield.viewer import ViewedScene, Viewer, compose, reference_frame, view

pytest.importorskip("viser", reason="the viewer needs viser (pip install splatfield[viewer])")


def scene(seed: int = 0, n: int = 200) -> sf.Splats:
    return random_splats(n, 1, seed=seed, extent=0.5, log_scale_range=(-3.5, -2.5), opacity_logit_range=(0.0, 3.0))


@pytest.fixture
def viewers():
    started = []

    def start(*args, **kw) -> Viewer:
        v = Viewer(*args, port=0, **kw)
        started.append(v)
        return v
    yield start
    for v in started:
        v.stop()


def test_panel_and_viewpoints(viewers, tmp_path):
    s = scene()
    cams = [sf.Camera.look_at((0, 0, -3), (0, 0, 0), name="given")]
    v = viewers([ViewedScene(s, name="test", format="ply")], cameras=cams)
    assert f"splats: {len(s):,}" in v._info[0].content and "SH degree: 1" in v._info[0].content
    assert len(v.viewpoints) == 8 + 1 and v.viewpoints[-1].name == "given"
    assert v.url.startswith("http://127.0.0.1:")


def test_reference_image_follows_the_panel(viewers):
    a, b = scene(0), scene(1)
    v = viewers([ViewedScene(a), ViewedScene(b)], background=(1.0, 1.0, 1.0))
    cam = sf.Camera.look_at((0.2, -0.4, -2.5), (0, 0, 0), width=64, height=48)
    np.testing.assert_array_equal(v.reference_image(cam), reference_frame(a, cam, background=(1.0, 1.0, 1.0)))
    v._show.value = "B"
    np.testing.assert_array_equal(v.reference_image(cam), reference_frame(b, cam, background=(1.0, 1.0, 1.0)))
    v._show.value = "difference"
    assert v._mode.value == "reference"  # a reference-only layout switches the mode
    np.testing.assert_array_equal(v.reference_image(cam), compose(a, b, cam, "difference", background=(1, 1, 1)))
    v._show.value = "A + B"
    v._channel.value = "alpha"
    both = reference_frame(sf.Splats.concat([a, b]), cam, "alpha")
    np.testing.assert_array_equal(v.reference_image(cam), both)


def test_labels_colour_and_hide(viewers):
    s = scene()
    labels = torch.arange(len(s), dtype=torch.int32) % 3
    v = viewers([ViewedScene(s.with_extras(label=labels))])
    assert "labels: 3" in v._info[0].content
    node = v._nodes[0]
    np.testing.assert_allclose(node.rgbs[:3].astype(float) / 255, np.array(PALETTE[:3]), atol=1 / 255)
    v._hidden_labels.add(1)
    v._refresh_nodes(v._eye_sent)
    op = v._nodes[0].opacities[:, 0]
    assert (op[labels.numpy() == 1] == 0).all() and (op[labels.numpy() != 1] > 0).all()


def test_selection_exports_the_edit_command_that_keeps_the_splats_inside(viewers, tmp_path):
    s = scene(n=500)
    path = tmp_path / "scene.ply"
    sf.save(s, path)
    v = viewers([ViewedScene(s, path=str(path))])
    enabled, controls, size = v._selection
    controls.position = (0.1, 0.0, 0.0)
    size.value = (0.4, 0.4, 0.4)
    enabled.value = True
    argv = shlex.split(v.edit_command)
    assert argv[:3] == ["splatfield", "edit", str(path)]
    out = tmp_path / "crop.ply"
    argv[3] = str(out)
    assert main(argv[1:]) == 0
    lo, hi = v.selection_box(np.array([0.1, 0.0, 0.0]), np.array([0.4, 0.4, 0.4]))
    assert len(sf.load(out)) == int(v.in_box(lo, hi).sum()) > 0


def test_a_level_of_detail_tree_is_shown_as_its_cut(tmp_path):
    from splatfield.lod import build_tree, cut, open_tree, save_tree

    s = scene(n=400)
    save_tree(build_tree(s), tmp_path / "scene.lod")
    v = view([str(tmp_path / "scene.lod")], port=0)
    try:
        tree = open_tree(tmp_path / "scene.lod")
        expected = cut(tree, [v._cut_camera], 4.0)
        assert len(v.scenes[0].splats) == len(expected) < 400 * 2
        v._tau.value = 0.0  # the leaves
        assert len(v.scenes[0].splats) == 400
        assert "400 nodes" in v._lod_info.content
    finally:
        v.stop()


def test_collision_of_two_overlapping_scenes(viewers):
    a = scene(0)
    b = a.replace(means=a.means + torch.tensor([0.3, 0.0, 0.0]))
    v = viewers([ViewedScene(a), ViewedScene(b)])
    result = v.collide()
    assert result.verdict == "overlapping" and result.contacts > 0
    assert "overlapping" in v._collision_info.content
    red = v._nodes[0].rgbs[result.contact_mask_a.numpy()]
    assert (red == np.array([255, 0, 0])).all()
