"""End-to-end tests of `splatfield edit`, in-process through `splatfield.cli.main`."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

import splatfield as sf
from splatfield.cli import main
from splatfield.edit import apply_actions, merge
from splatfield.example import random_splats


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> tuple[Path, Path]:
    folder = tmp_path_factory.mktemp("edit")
    a, b = folder / "a.ply", folder / "b.ply"
    sf.save(random_splats(300, 2, seed=1, extent=0.5), a)
    sf.save(random_splats(200, 0, seed=2, extent=0.5).with_extras(label=torch.arange(200) % 3), b)
    return a, b


def test_edit_applies_actions_in_order_like_the_library(files, tmp_path, capsys):
    a, _ = files
    out = tmp_path / "out.ply"
    argv = ["--translate", "0.1,0,0", "--rotate", "0,30,0", "--crop-box=-0.3,-0.3,-0.3,0.3,0.3,0.3",
            "--keep", "opacity > 0.2", "--translate", "-0.1,0,0", "--morton"]
    assert main(["edit", str(a), str(out), *argv]) == 0
    actions = [("translate", "0.1,0,0"), ("rotate", "0,30,0"), ("crop-box", "-0.3,-0.3,-0.3,0.3,0.3,0.3"),
               ("keep", "opacity > 0.2"), ("translate", "-0.1,0,0"), ("morton", None)]
    assert sf.load(out) == apply_actions(sf.load(a), actions)
    err = capsys.readouterr().err
    assert "--crop-box -0.3,-0.3,-0.3,0.3,0.3,0.3: 300 -> " in err and f"wrote {out}: " in err


def test_the_default_frame_is_the_files_own_as_info_prints_it(tmp_path, capsys):
    src = tmp_path / "offset.ply"
    scene = random_splats(400, 1, seed=3, extent=0.5)
    sf.save(scene.replace(means=scene.means + torch.tensor([2.0, -1.0, 0.5])), src)  # off the z axis
    scene = sf.load(src)
    moved = tmp_path / "moved.ply"
    assert main(["edit", str(src), str(moved), "--translate", "1,2,3"]) == 0
    out = sf.load(moved)
    offset = torch.tensor([1.0, 2.0, 3.0], dtype=torch.float64)
    assert torch.equal(out.means, (scene.means.double() + offset).float())
    assert torch.equal(out.quats, scene.quats) and torch.equal(out.sh, scene.sh)

    capsys.readouterr()
    assert main(["info", str(src), "--json"]) == 0
    bounds = json.loads(capsys.readouterr().out)["bounds"]
    lo, hi = bounds["robust_min"], bounds["robust_max"]
    box = ",".join(repr(v) for v in [*lo, *hi])
    cropped = tmp_path / "cropped.ply"
    assert main(["edit", str(src), str(cropped), "--crop-box", box]) == 0
    x = scene.means.double()
    inside = ((x >= torch.tensor(lo, dtype=torch.float64)) & (x <= torch.tensor(hi, dtype=torch.float64))).all(1)
    assert 0 < int(inside.sum()) < len(scene)
    assert torch.equal(sf.load(cropped).means, scene.means[inside])
    # in splat-transform's frame the same numbers name the region turned 180 degrees about z: none of the scene
    turned = tmp_path / "turned.ply"
    assert main(["edit", str(src), str(turned), "--frame", "playcanvas", "--crop-box", box]) == 0
    assert len(sf.load(turned)) == 0


def test_several_inputs_are_merged_first(files, tmp_path, capsys):
    a, b = files
    out = tmp_path / "merged.spz"
    assert main(["edit", str(a), str(b), str(out), "--sh-degree", "1"]) == 0
    merged = sf.load(out)
    assert len(merged) == 500 and merged.sh_degree == 1
    assert "merged 2 scenes: 500 splats" in capsys.readouterr().err
    both = tmp_path / "both.ply"
    assert main(["edit", str(a), str(b), str(both), "--frame", "ply"]) == 0
    assert sf.load(both).extras["label"].tolist() == merge([sf.load(a), sf.load(b)]).extras["label"].tolist()


@pytest.mark.parametrize(("argv", "message"), [
    (["--rotate", "1,2"], "--rotate: expects x,y,z"),
    (["--keep", "opacity >> 1"], "unexpected '>' at column 10"),
    (["--bogus"], "no such option: --bogus"),
    (["-r", "1,2,3"], "no such option: -r"),
    (["--crop-sphere"], "--crop-sphere needs a value"),
    (["--morton=1"], "--morton takes no value"),
    (["--morton", "more.ply"], "unexpected argument 'more.ply' after the actions"),
    (["--keep", "opacty > 1"], "unknown attribute 'opacty'"),
    (["--frame", "opengl"], "opengl"),
])
def test_bad_actions_are_one_line_usage_errors_and_write_nothing(files, tmp_path, capsys, argv, message):
    a, _ = files
    out = tmp_path / "never.ply"
    capsys.readouterr()
    assert main(["edit", str(a), str(out), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert "usage error" in err and message in err and "\n" not in err
    assert not out.exists()


def test_a_single_file_is_a_usage_error(files, capsys):
    assert main(["edit", str(files[0])]) == 2
    assert "at least one input and one output" in capsys.readouterr().err


def test_help_lists_every_action_from_the_registry(capsys):
    from splatfield.edit import ACTIONS

    assert main(["edit", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    for name, spec in ACTIONS.items():
        assert f"--{name}" in text and " ".join(spec.help.split()[:3]) in text, name
