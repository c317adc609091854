"""splatfield edit against @playcanvas/splat-transform 3.7 on the same small generated PLY file: the same
actions, ours with ``--frame playcanvas`` (splat-transform's frame), give the same splats (skipped when
node_modules/.bin/splat-transform is not installed)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
import torch
from _edit_scenes import camera, small_scene

import splatfield as sf
from splatfield.cli import main
from splatfield.metrics import psnr


@pytest.fixture(scope="module")
def scene_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("agree") / "in.ply"
    sf.save(small_scene(400, sh_degree=3, seed=7), path)
    return path


def _both(splat_transform: Path, src: Path, tmp: Path, ours: list[str], theirs: list[str]):
    subprocess.run([str(splat_transform), "-w", "-q", "-g", "cpu", str(src), *theirs, str(tmp / "st.ply")],
                   check=True, capture_output=True, timeout=120)
    assert main(["edit", str(src), str(tmp / "ours.ply"), "--frame", "playcanvas", *ours]) == 0
    return sf.load(tmp / "ours.ply"), sf.load(tmp / "st.ply")


def _same_rotation(qa: torch.Tensor, qb: torch.Tensor) -> float:
    qa, qb = torch.nn.functional.normalize(qa, dim=-1), torch.nn.functional.normalize(qb, dim=-1)
    return float(torch.minimum((qa - qb).abs().amax(1), (qa + qb).abs().amax(1)).max())


def test_rotate_agrees(splat_transform, scene_file, tmp_path):
    ours, st = _both(splat_transform, scene_file, tmp_path, ["--rotate", "30,45,60"], ["-r", "30,45,60"])
    torch.testing.assert_close(ours.means, st.means, atol=1e-6, rtol=0)
    assert _same_rotation(ours.quats, st.quats) < 1e-6
    torch.testing.assert_close(ours.sh, st.sh, atol=1e-5, rtol=0)
    cam = camera(96, 72)
    assert float(psnr(sf.render(ours, cam).rgb, sf.render(st, cam).rgb)) > 60


def test_translate_and_scale_agree(splat_transform, scene_file, tmp_path):
    ours, st = _both(splat_transform, scene_file, tmp_path, ["--translate", "0.1,-0.2,0.3", "--scale", "2.5"],
                     ["-t", "0.1,-0.2,0.3", "-s", "2.5"])
    torch.testing.assert_close(ours.means, st.means, atol=1e-6, rtol=0)
    torch.testing.assert_close(ours.log_scales, st.log_scales, atol=1e-6, rtol=0)
    assert torch.equal(ours.sh, st.sh) and torch.equal(ours.opacity_logits, st.opacity_logits)


@pytest.mark.parametrize(("ours", "theirs"), [
    (["--crop-box", "-0.2,-0.3,-0.1,0.3,0.25,0.4"], ["-B", "-0.2,-0.3,-0.1,0.3,0.25,0.4"]),
    (["--crop-sphere", "0.1,0.2,-0.1,0.45"], ["-S", "0.1,0.2,-0.1,0.45"]),
    # filters after a transform see the transformed scene, in splat-transform's frame
    (["--rotate", "10,-20,35", "--translate", "0.05,0,0", "--crop-box", "-0.3,-0.3,-0.3,0.2,0.3,0.25"],
     ["-r", "10,-20,35", "-t", "0.05,0,0", "-B", "-0.3,-0.3,-0.3,0.2,0.3,0.25"]),
])
def test_crops_keep_exactly_the_same_splats(splat_transform, scene_file, tmp_path, ours, theirs):
    a, b = _both(splat_transform, scene_file, tmp_path, ours, theirs)
    n = len(sf.load(scene_file))
    assert 0 < len(a) < n and len(a) == len(b)
    torch.testing.assert_close(a.means, b.means, atol=1e-6, rtol=0)
