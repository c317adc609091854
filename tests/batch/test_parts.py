"""Huge scenes split into parts: each part a task, assembled in order into the unsplit run's output."""

from __future__ import annotations

import pytest

import splatfield as sf
from splatfield.batch import Task, parts, read_manifest, run_batch
from splatfield.cli.batch import command_op
from splatfield.example import random_splats


@pytest.fixture
def small_parts(monkeypatch):
    # parts of whole 256-splat multiples (64-Gaussian network batches line up), so that tests stay small
    monkeypatch.setattr(parts, "PART_MULTIPLE", 256)


@pytest.mark.parametrize("op_name, ext", [("reconstruct", ".ply"), ("encode", ".latents.npz")])
def test_a_split_scene_gives_the_unsplit_output(tmp_path, small_parts, op_name, ext):
    sf.save(random_splats(1200, 0, seed=4), tmp_path / "big.ply")
    sf.save(random_splats(200, 0, seed=5), tmp_path / "small.ply")
    op, default_ext = command_op(op_name, "--model sfvae-sh0")
    whole = run_batch(op, [tmp_path / "big.ply"], tmp_path / "whole", extension=default_ext, workers=2)
    split = run_batch(op, [tmp_path / "big.ply", tmp_path / "small.ply"], tmp_path / "split",
                      extension=default_ext, workers=2, split=300)
    assert [r.done for r in whole.records] == [True]
    assert sorted((r.input.rsplit("/", 1)[1], r.done) for r in split.records) == [("big.ply", True),
                                                                                  ("small.ply", True)]
    name = f"big{ext}"
    if ext == ".ply":
        assert (tmp_path / "split" / name).read_bytes() == (tmp_path / "whole" / name).read_bytes()
    else:
        a, b = (sf.vae.Latents.load(tmp_path / d / name) for d in ("split", "whole"))
        assert a.model_id == b.model_id and len(a) == 1200
        for field in ("centers", "log_size", "z"):
            assert getattr(a, field).equal(getattr(b, field)), field
    manifest = read_manifest(tmp_path / "split")
    part_keys = sorted(k.rsplit("#", 1)[1] for k in manifest if "#" in k)
    assert part_keys == ["0:512", "1024:1200", "512:1024"]
    assert not (tmp_path / "split" / parts.PARTS_FOLDER).exists()  # the parts are removed once assembled


def test_a_failed_part_fails_its_scene_and_a_rerun_keeps_the_done_parts(tmp_path, small_parts, monkeypatch):
    sf.save(random_splats(800, 0, seed=6), tmp_path / "big.ply")
    op, ext = command_op("reconstruct", "--model sfvae-sh0")
    tasks = parts.split_task(Task(str(tmp_path / "big.ply"), str(tmp_path / "out" / "big.ply")),
                             tmp_path / "out", 300)
    assert [t.part for t in tasks] == [(0, 512), (512, 800)]
    # a part file that cannot be written (its path taken by a folder) fails that part
    blocker = tmp_path / "out" / parts.PARTS_FOLDER / "big.part0001.ply"
    blocker.mkdir(parents=True)
    first = run_batch(op, [tmp_path / "big.ply"], tmp_path / "out", extension=ext, workers=1, split=300)
    (record,) = first.records
    assert not record.done and record.error.startswith("part 512:800:")
    blocker.rmdir()
    again = run_batch(op, [tmp_path / "big.ply"], tmp_path / "out", extension=ext, workers=1, split=300)
    (record,) = again.records
    assert record.done and len(sf.load(tmp_path / "out" / "big.ply")) == 800
    lines = (tmp_path / "out" / "manifest.jsonl").read_text().count("big.ply#0:512")
    assert lines == 1  # the part done in the first run was not run again
