"""The engines: local pool and Ray run the same tasks to the same outputs; failures are recorded, not raised."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from _batch_ops import CountSplats

import splatfield as sf
from splatfield.batch import Task, read_manifest, run_batch, run_tasks
from splatfield.example import random_splats


@pytest.fixture
def scenes(tmp_path):
    folder = tmp_path / "scenes"
    folder.mkdir()
    for i, n in enumerate((5, 17, 40)):
        sf.save(random_splats(n, 0, seed=i), folder / f"s{i}.ply")
    (folder / "broken.ply").write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nend_header\n")
    return folder


def test_local_batch_records_every_task_and_resumes(scenes, tmp_path):
    out = tmp_path / "out"
    seen = []
    result = run_batch(CountSplats(), [scenes], out, extension=".txt", workers=2,
                       on_start=lambda run, skipped: seen.append((run, skipped)))
    assert seen == [(4, 0)]
    assert sorted((r.input.rsplit("/", 1)[1], r.status) for r in result.records) == [
        ("broken.ply", "failed"), ("s0.ply", "done"), ("s1.ply", "done"), ("s2.ply", "done")]
    assert [(out / f"s{i}.txt").read_text().split()[0] for i in range(3)] == ["5", "17", "40"]
    (failed,) = result.failed
    assert "vertex element lacks required properties" in failed.error and failed.bytes == 0
    assert not (out / "broken.txt").exists()
    manifest = read_manifest(out)
    assert manifest[str(scenes / "s1.ply")].bytes == (out / "s1.txt").stat().st_size
    again = run_batch(CountSplats(), [scenes], out, extension=".txt", workers=2)
    assert len(again.skipped) == 3 and [r.input for r in again.records] == [str(scenes / "broken.ply")]


def test_each_task_gets_the_same_threads_on_either_engine(scenes, tmp_path, monkeypatch):
    # Ray's workers are fresh interpreters: they find this folder's operations through PYTHONPATH
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(Path(__file__).parent), os.environ.get("PYTHONPATH", "")]))
    tasks = [Task(str(scenes / "s0.ply"), str(tmp_path / "local.txt"))]
    (record,) = run_tasks(CountSplats(), tasks, "local", workers=1)
    assert record.done
    tasks = [Task(str(scenes / "s0.ply"), str(tmp_path / "ray.txt"))]
    (record,) = run_tasks(CountSplats(), tasks, "ray", workers=1)
    assert record.done and record.seconds > 0
    assert (tmp_path / "local.txt").read_text() == (tmp_path / "ray.txt").read_text()


def test_bad_engine_arguments(tmp_path):
    with pytest.raises(ValueError, match="engine must be one of"):
        run_tasks(CountSplats(), [], "spark")
    with pytest.raises(ValueError, match="needs --engine ray"):
        run_tasks(CountSplats(), [], "local", address="auto")
