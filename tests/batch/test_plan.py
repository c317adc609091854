"""Batch plans: inputs (files, folders, globs) expanded, outputs mirrored under the output folder."""

from __future__ import annotations

import os

import pytest

from splatfield.batch import plan, stem_of


def _touch(path):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"x")
    return path


def test_files_folders_and_globs_mirror_their_names(tmp_path):
    a = _touch(tmp_path / "in" / "a.ply")
    b = _touch(tmp_path / "in" / "sub" / "b.compressed.ply")
    _touch(tmp_path / "in" / "sub" / "notes.txt")  # not a scene
    _touch(tmp_path / "in" / "sog" / "meta.json")  # a SOG folder's index: only when named
    c = _touch(tmp_path / "g" / "x" / "c.spz")
    tasks = plan([str(a), str(tmp_path / "in"), str(tmp_path / "g" / "*" / "*.spz")], tmp_path / "out", ".sfz")
    assert [(t.input, t.output) for t in tasks] == [
        (str(a), str(tmp_path / "out" / "a.sfz")),
        (str(b), str(tmp_path / "out" / "sub" / "b.sfz")),  # a.ply from the folder is the same file: once
        (str(c), str(tmp_path / "out" / "x" / "c.sfz")),
    ]
    kept = plan([str(tmp_path / "in")], tmp_path / "o2", None)
    assert [os.path.relpath(t.output, tmp_path / "o2") for t in kept] == ["a.ply", os.path.join("sub",
                                                                                                "b.compressed.ply")]


def test_clashing_outputs_and_missing_inputs_are_errors(tmp_path):
    a = _touch(tmp_path / "one" / "s.ply")
    b = _touch(tmp_path / "two" / "s.spz")
    with pytest.raises(ValueError, match="would both write"):
        plan([str(a), str(b)], tmp_path / "out", ".json")
    with pytest.raises(FileNotFoundError, match="no such file or folder"):
        plan([str(tmp_path / "missing.ply")], tmp_path / "out", None)
    with pytest.raises(FileNotFoundError, match="no files match"):
        plan([str(tmp_path / "*.nothing")], tmp_path / "out", None)


def test_stem_of_knows_compound_extensions():
    assert stem_of("a.compressed.ply") == "a"
    assert stem_of("b.latents.npz") == "b"
    assert stem_of("c.d.ply") == "c.d"
