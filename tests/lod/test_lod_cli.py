"""`splatfield lod build / cut / decimate` end to end, in-process."""

from __future__ import annotations

import numpy as np
import pytest
from _lod_scenes import small_scene

import splatfield as sf
from splatfield.cli import main


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    folder = tmp_path_factory.mktemp("lodcli")
    path = folder / "scene.ply"
    s = small_scene(200)
    sf.save(s, path)
    sf.save_cameras(sf.orbit_cameras(s, 2, 160, 120), folder / "cams.json")
    return folder


def test_build_then_cut(scene):
    assert main(["lod", "build", str(scene / "scene.ply"), str(scene / "scene.lod")]) == 0
    assert main(["lod", "cut", str(scene / "scene.lod"), str(scene / "full.ply"), "--cameras",
                 str(scene / "cams.json"), "--tau", "0"]) == 0
    full = sf.load(scene / "full.ply")
    original = sf.load(scene / "scene.ply")
    assert len(full) == 200
    np.testing.assert_allclose(np.sort(full.means.numpy(), 0), np.sort(original.means.numpy(), 0), atol=1e-6)
    assert main(["lod", "cut", str(scene / "scene.lod"), str(scene / "coarse.ply"), "--cameras",
                 str(scene / "cams.json"), "--tau", "1e9"]) == 0
    assert len(sf.load(scene / "coarse.ply")) < 200


def test_decimate_to_a_percentage(scene):
    assert main(["lod", "decimate", str(scene / "scene.ply"), str(scene / "quarter.ply"), "25%"]) == 0
    assert len(sf.load(scene / "quarter.ply")) == 50


@pytest.mark.parametrize(("argv", "status"), [
    (["lod", "decimate", "{d}/scene.ply", "{d}/x.ply", "25x"], 2),
    (["lod", "decimate", "{d}/scene.ply", "{d}/x.ply", "201"], 2),
    (["lod", "build", "{d}/scene.ply", "{d}/cams.json"], 1),
    (["lod", "cut", "{d}/cams.json", "{d}/x.ply", "--cameras", "{d}/cams.json", "--tau", "1"], 1),
    (["lod", "cut", "{d}/nothing.lod", "{d}/x.ply", "--cameras", "{d}/cams.json", "--tau", "1"], 1),
    (["lod", "cut", "{d}/scene.lod", "{d}/x.ply", "--cameras", "{d}/cams.json", "--tau", "-1"], 2),
    (["lod", "cut", "{d}/scene.lod", "{d}/x.ply", "--tau", "1"], 2),
])
def test_bad_input_is_one_line_error(scene, capsys, argv, status):
    assert main([a.format(d=scene) for a in argv]) == status
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "error" in err
    assert not (scene / "x.ply").exists()
