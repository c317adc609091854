"""The stored tree: pre-order layout, streamed cuts equal to in-memory ones, atomic writes and bad folders."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from _lod_scenes import small_scene

from splatfield import Camera
from splatfield.errors import SplatFormatError
from splatfield.lod import build_tree, open_tree, save_tree, view_cut
from splatfield.lod.store import INDEX

FIELDS = ("means", "quats", "log_scales", "opacity_logits", "sh")


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    tree = build_tree(small_scene(400, sh_degree=2), "pairwise")
    folder = tmp_path_factory.mktemp("lod") / "scene.lod"
    save_tree(tree, folder)
    return tree, folder


def _camera(eye):
    return Camera.look_at(np.array(eye, dtype=float), np.zeros(3), np.array([0.0, -1.0, 0.0]), 320, 240, 50.0)


def _sorted(s):
    order = np.lexsort(s.means.numpy().T)
    return [getattr(s, f)[torch.from_numpy(order)] for f in FIELDS]


@pytest.mark.parametrize("tau", [0.0, 3.0, 12.0, 50.0, 1e9])
def test_the_streamed_cut_equals_the_in_memory_cut(built, tau):
    tree, folder = built
    cams = [_camera((0, 0, 5)), _camera((4, -1, 2))]
    store = open_tree(folder)
    a = tree.gaussians(view_cut(tree, cams, tau))
    b = store.gaussians(view_cut(store, cams, tau))
    assert len(a) == len(b)
    for x, y in zip(_sorted(a), _sorted(b), strict=True):
        assert torch.equal(x, y)


def test_a_coarse_cut_reads_few_rows(built):
    _, folder = built
    store = open_tree(folder)
    assert store.rows_read == 0
    rows = view_cut(store, [_camera((0, 0, 5))], 400.0)  # the root looks 576 pixels large
    store.gaussians(rows)
    assert 1 < len(rows) < 20
    assert store.rows_read < 0.1 * store.num_nodes
    # each visited node: its children and its box; each cut node: one read of its Gaussian
    assert store.rows_read >= len(rows)


def test_rows_are_in_pre_order(built):
    tree, folder = built
    store = open_tree(folder)
    children = np.load(folder / "children.npy")
    end = np.load(folder / "subtree_end.npy")
    assert store.roots.tolist() == [0] and end[0] == tree.num_nodes
    inner = np.flatnonzero(children[:, 0] >= 0)
    np.testing.assert_array_equal(children[inner, 0], inner + 1)
    np.testing.assert_array_equal(children[inner, 1], end[inner + 1])
    np.testing.assert_array_equal(end[inner], end[children[inner, 1]])
    leaves = np.flatnonzero(children[:, 0] < 0)
    np.testing.assert_array_equal(end[leaves], leaves + 1)


def test_the_index_describes_the_arrays(built):
    tree, folder = built
    index = json.loads((folder / INDEX).read_text())
    assert index["format"] == "splatfield-lod" and index["version"] == 1
    assert index["num_nodes"] == tree.num_nodes and index["num_leaves"] == 400 and index["sh_degree"] == 2
    for name, spec in index["arrays"].items():
        assert list(np.load(folder / spec["file"], mmap_mode="r").shape) == spec["shape"], name


def test_saving_replaces_an_earlier_tree_and_leaves_no_temporary_folders(tmp_path):
    folder = tmp_path / "t.lod"
    save_tree(build_tree(small_scene(30), "kd"), folder)
    save_tree(build_tree(small_scene(40), "kd"), folder)
    assert open_tree(folder).num_leaves == 40
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.lod"]


def test_saving_refuses_a_folder_of_other_files(tmp_path):
    (tmp_path / "photos").mkdir()
    (tmp_path / "photos" / "a.jpg").write_bytes(b"x")
    with pytest.raises(FileExistsError):
        save_tree(build_tree(small_scene(10), "kd"), tmp_path / "photos")
    assert (tmp_path / "photos" / "a.jpg").read_bytes() == b"x"


def test_bad_folders_are_format_errors(tmp_path, built):
    _, folder = built
    with pytest.raises(FileNotFoundError):
        open_tree(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(SplatFormatError, match="lod.json"):
        open_tree(tmp_path / "empty")
    broken = tmp_path / "broken"
    broken.mkdir()
    for p in folder.iterdir():
        (broken / p.name).write_bytes(p.read_bytes())
    index = json.loads((broken / INDEX).read_text())
    (broken / INDEX).write_text(json.dumps({**index, "version": 99}))
    with pytest.raises(SplatFormatError, match="version"):
        open_tree(broken)
    (broken / INDEX).write_text(json.dumps(index))
    (broken / "bounds.npy").unlink()
    with pytest.raises(SplatFormatError, match="bounds.npy"):
        open_tree(broken)
    np.save(broken / "bounds.npy", np.zeros((3, 6)))
    with pytest.raises(SplatFormatError, match="bounds"):
        open_tree(broken)
    (broken / INDEX).write_text("{not json")
    with pytest.raises(SplatFormatError, match="JSON"):
        open_tree(broken)
