"""V of PROTOCOL.md section 1: which scenes it holds, the half-split of fitted scenes, and that E never enters."""

from __future__ import annotations

import shutil

import pytest
import torch

from splatfield.io import load, save
from splatfield.vae.data import random_training_splats
from splatfield.vae.provenance import file_sha256
from splatfield.vae.validation_set import (
    EVALUATION_SCENES,
    EvaluationDataError,
    build_validation_set,
    check_not_evaluation,
    rotated,
    split_half,
    write_training_pool,
)


def _scene(n: int, sh_degree: int = 3, seed: int = 0):
    """``n`` random Gaussians whose x coordinate is their row number: rows can be told apart after any split."""
    s = random_training_splats(n, sh_degree, torch.Generator().manual_seed(seed))
    means = torch.zeros(n, 3)
    means[:, 0] = torch.arange(n, dtype=torch.float32)
    return s.replace(means=means)


def _rows(s) -> set[int]:
    return {round(float(x)) for x in s.means[:, 0]}


@pytest.mark.parametrize("name", [*EVALUATION_SCENES, "biker.ply", "runs/x/biker.spz", "FRUIT_DROPS_SH3",
                                  "gen/tile_lod1_sh3", "tile_lod2_sh3.compressed.ply"])
def test_evaluation_scenes_are_refused_by_name(name):
    with pytest.raises(EvaluationDataError, match="evaluation scene"):
        check_not_evaluation(name)


@pytest.mark.parametrize("name", ["tiny_sh3.compressed.ply", "temple", "fit/figurine/rx90", "biker_like"])
def test_other_names_pass(name):
    check_not_evaluation(name)


def test_build_refuses_an_evaluation_scene_among_the_generated(tmp_path):
    with pytest.raises(EvaluationDataError, match="fruit_drops_sh3"):
        build_validation_set({"ok": _scene(8), "fruit_drops_sh3": _scene(8)}, tmp_path, None)


def test_build_refuses_an_evaluation_name_as_fitted_scene(tmp_path):
    save(_scene(8), tmp_path / "biker.ply")
    with pytest.raises(EvaluationDataError, match="biker"):
        build_validation_set(None, None, tmp_path, fitted=("temple", "biker"))


def test_a_renamed_copy_of_an_evaluation_file_is_refused(tmp_path):
    data, val = tmp_path / "data", tmp_path / "val"
    (data / "scenes").mkdir(parents=True)
    val.mkdir()
    save(_scene(10), data / "scenes" / "fruit_drops_sh3.ply")
    shutil.copyfile(data / "scenes" / "fruit_drops_sh3.ply", val / "temple.ply")
    with pytest.raises(EvaluationDataError, match="copy of the evaluation scene"):
        build_validation_set(None, data, val)
    with pytest.raises(EvaluationDataError, match="copy of the evaluation scene"):
        write_training_pool(val, tmp_path / "pool", data)


def test_split_half_partitions_the_splats_deterministically():
    s = _scene(11)
    train, val = split_half(s)
    assert len(train) == 5 and len(val) == 6
    assert _rows(train) | _rows(val) == set(range(11)) and not _rows(train) & _rows(val)
    # both halves keep the file's order
    assert torch.all(train.means[1:, 0] > train.means[:-1, 0]) and torch.all(val.means[1:, 0] > val.means[:-1, 0])
    again, _ = split_half(s)
    assert torch.equal(again.means, train.means)
    assert _rows(split_half(s, seed=1)[0]) != _rows(train)


def test_rotated_turns_as_splatfield_edit_rotate():
    s = _scene(3).replace(means=torch.tensor([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]))
    # Rx(90): y -> z, z -> -y; Ry(90): z -> x, x -> -z
    torch.testing.assert_close(rotated(s, (90, 0, 0)).means, torch.tensor([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0],
                                                                          [0.0, -1.0, 0.0]]), atol=1e-6, rtol=0)
    torch.testing.assert_close(rotated(s, (0, 90, 0)).means, torch.tensor([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0],
                                                                          [1.0, 0.0, 0.0]]), atol=1e-6, rtol=0)
    # the SH bands change with the frame; the DC colour does not
    turned = rotated(s, (90, 0, 0))
    torch.testing.assert_close(turned.sh[:, 0], s.sh[:, 0])
    assert not torch.allclose(turned.sh[:, 1:4], s.sh[:, 1:4])


def test_build_holds_generated_tiny_and_fitted_halves_with_rotations(tmp_path):
    data, val = tmp_path / "data", tmp_path / "val"
    (data / "scenes").mkdir(parents=True)
    val.mkdir()
    save(_scene(7, seed=2), data / "scenes" / "tiny_sh3.compressed.ply")
    save(_scene(20, seed=1), val / "temple.ply")
    messages: list[str] = []
    v = build_validation_set({"capture": _scene(5)}, data, val, log=messages.append)
    assert list(v.scenes) == ["gen/capture", "tiny_sh3", "fit/temple", "fit/temple/rx90", "fit/temple/ry90"]
    assert len(v.scenes["tiny_sh3"]) == 7  # whole: too small to split
    assert [len(v.scenes[k]) for k in ("fit/temple", "fit/temple/rx90", "fit/temple/ry90")] == [10, 10, 10]
    assert len(v.skipped) == 1 and "figurine" in v.skipped[0] and "not found" in v.skipped[0]
    assert any("skipped fit/figurine" in m for m in messages)
    assert v.files == {str(data / "scenes" / "tiny_sh3.compressed.ply"):
                       file_sha256(data / "scenes" / "tiny_sh3.compressed.ply"),
                       str(val / "temple.ply"): file_sha256(val / "temple.ply")}

    # the training pool is the other half of the same file, and only that
    pool = write_training_pool(val, tmp_path / "pool", data)
    assert [p.name for p in pool] == ["temple.train.ply"]
    train_rows = _rows(load(pool[0]))
    assert len(train_rows) == 10 and not train_rows & _rows(v.scenes["fit/temple"])
    assert train_rows | _rows(v.scenes["fit/temple"]) == set(range(20))


def test_missing_scenes_are_skipped_with_a_reason(tmp_path):
    v = build_validation_set({"capture": _scene(5)}, tmp_path / "nodata", None)
    assert list(v.scenes) == ["gen/capture"]
    assert len(v.skipped) == 3 and all("not found" in m for m in v.skipped)
