"""A built merge tree on disk: a folder of ``.npy`` arrays indexed by one small JSON file, in pre-order, so
that a cut memory-maps the arrays and reads only the rows of the nodes it visits (layout: docs/LOD.md).

Convention:
    - Rows are the tree's nodes in pre-order (depth first, left child first, the roots' trees one after the
      other): node i's subtree is the contiguous row range [i, subtree_end[i]), its left child is row i + 1
      and its right child row subtree_end[i + 1]. Any subtree is therefore one byte range of every array
      (one read, or one HTTP range request), and rows near the top of a tree sit near its root's row.
    - ``children.npy`` (M, 2) int64 (-1, -1 for a leaf), ``subtree_end.npy`` (M,) int64, ``bounds.npy`` (M, 6)
      float64 (min xyz, max xyz of the subtree's 3-sigma boxes); the Gaussians as Splats stores them, float32:
      ``means.npy`` (M, 3), ``quats.npy`` (M, 4) wxyz, ``log_scales.npy`` (M, 3), ``opacity_logits.npy`` (M,),
      ``sh.npy`` (M, K, 3).
    - ``lod.json`` names the format and version, the counts, the SH degree, the root rows and every array's
      file, dtype and shape. It is written last, so a folder with it is complete.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numba import njit

from ..errors import SplatFormatError
from ..splats import Splats
from .tree import MergeTree

FORMAT = "splatfield-lod"
VERSION = 1
INDEX = "lod.json"
GAUSSIAN_ARRAYS = ("means", "quats", "log_scales", "opacity_logits", "sh")
STRUCTURE_ARRAYS = ("children", "subtree_end", "bounds")


@njit(cache=True)
def _preorder(children, roots):  # pragma: no cover
    order = np.empty(len(children), np.int64)
    stack = np.empty(len(children) + 1, np.int64)
    k = 0
    for r in roots:
        top = 0
        stack[0] = r
        top = 1
        while top:
            top -= 1
            i = stack[top]
            order[k] = i
            k += 1
            if children[i, 0] >= 0:
                stack[top] = children[i, 1]
                stack[top + 1] = children[i, 0]
                top += 2
    return order[:k]


def _subtree_sizes(children: np.ndarray, num_leaves: int) -> np.ndarray:
    size = np.ones(len(children), dtype=np.int64)
    for i in range(num_leaves, len(children)):  # children before parents: one pass, in row order
        size[i] += size[children[i, 0]] + size[children[i, 1]]
    return size


def tree_arrays(tree: MergeTree) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Every array of the layout, rows in pre-order, and the pre-order's root rows."""
    roots = tree.roots
    order = _preorder(tree.children.astype(np.int64), roots)
    new_row = np.empty(tree.num_nodes, dtype=np.int64)
    new_row[order] = np.arange(len(order))
    old_children = tree.children[order]
    children = np.where(old_children >= 0, new_row[np.maximum(old_children, 0)], -1)
    sizes = _subtree_sizes(tree.children, tree.num_leaves)[order]
    splats = tree.splats(order)
    arrays = {"children": children, "subtree_end": np.arange(len(order)) + sizes, "bounds": tree.bounds[order],
              **{f: getattr(splats, f).numpy() for f in GAUSSIAN_ARRAYS}}
    return arrays, np.sort(new_row[roots])


def save_tree(tree: MergeTree, folder: str | os.PathLike) -> None:
    """Write ``tree`` into ``folder`` (created; one holding an earlier tree is replaced, any other non-empty
    folder refused). The tree is written into a hidden folder beside it, then renamed into place, so that an
    interrupted write leaves the old folder (or none) rather than half a tree.

    Raises:
        FileExistsError: ``folder`` exists, is not empty and holds no tree.
        FileNotFoundError: its parent folder does not exist.
    """
    folder = Path(folder)
    parent = folder.parent if str(folder.parent) else Path(".")
    if not parent.is_dir():
        raise FileNotFoundError(f"cannot write {folder}: folder {parent} does not exist")
    if folder.exists() and not (folder.is_dir() and (not any(folder.iterdir()) or (folder / INDEX).is_file())):
        raise FileExistsError(f"{folder} exists and is not a level-of-detail folder; choose another output folder")
    arrays, roots = tree_arrays(tree)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", suffix=".tmp", dir=parent))
    try:
        for name, values in arrays.items():
            np.save(tmp / f"{name}.npy", np.ascontiguousarray(values))
        index = {
            "format": FORMAT, "version": VERSION, "num_nodes": tree.num_nodes, "num_leaves": tree.num_leaves,
            "sh_degree": tree.sh_degree, "order": "pre-order", "roots": roots.tolist(),
            "arrays": {name: {"file": f"{name}.npy", "dtype": str(v.dtype), "shape": list(v.shape)}
                       for name, v in arrays.items()},
        }
        (tmp / INDEX).write_text(json.dumps(index, indent=1))
        for f in tmp.iterdir():
            with open(f, "rb") as handle:
                os.fsync(handle.fileno())
        os.chmod(tmp, 0o777 & ~_umask())
        old = None
        if folder.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", suffix=".old", dir=parent))
            os.replace(folder, old / folder.name)
        os.replace(tmp, folder)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


class _Rows:
    """Row reads from one memory-mapped array, counted on the store."""

    def __init__(self, store: LodStore, array: np.ndarray) -> None:
        self._store, self._array = store, array

    @property
    def shape(self) -> tuple[int, ...]:
        return self._array.shape

    def __len__(self) -> int:
        return len(self._array)

    def __getitem__(self, rows: Any) -> np.ndarray:
        out = np.asarray(self._array[rows])
        self._store.rows_read += out.shape[0] if out.ndim == self._array.ndim else 1
        return out


class LodStore:
    """A stored tree, memory-mapped: the interface of :mod:`splatfield.lod.cuts` (``roots``, ``children``,
    ``bounds``, ``gaussians``) reading only the rows asked for. ``rows_read`` counts them (every array)."""

    def __init__(self, folder: str | os.PathLike) -> None:
        self.folder = Path(folder)
        index_path = self.folder / INDEX
        if not self.folder.exists():
            raise FileNotFoundError(f"{self.folder}: no such level-of-detail folder")
        if not self.folder.is_dir():
            raise SplatFormatError(f"{self.folder} is not a level-of-detail folder (a folder `splatfield lod build` "
                                   "wrote)")
        if not index_path.is_file():
            raise SplatFormatError(f"{self.folder} is not a level-of-detail folder: it has no {INDEX}")
        try:
            index = json.loads(index_path.read_text())
        except (ValueError, UnicodeDecodeError) as e:
            raise SplatFormatError(f"{index_path}: not valid JSON ({e})") from None
        if not isinstance(index, dict) or index.get("format") != FORMAT:
            raise SplatFormatError(f"{index_path}: not a {FORMAT} index")
        if index.get("version") != VERSION:
            raise SplatFormatError(f"{index_path}: version {index.get('version')!r}, this splatfield reads {VERSION}")
        try:
            self.num_nodes = int(index["num_nodes"])
            self.num_leaves = int(index["num_leaves"])
            self.sh_degree = int(index["sh_degree"])
            self._roots = np.asarray(index["roots"], dtype=np.int64)
            specs = index["arrays"]
            self._arrays = {name: self._open(name, specs[name]) for name in (*STRUCTURE_ARRAYS, *GAUSSIAN_ARRAYS)}
        except (KeyError, TypeError, ValueError) as e:
            if isinstance(e, SplatFormatError):
                raise
            raise SplatFormatError(f"{index_path}: malformed index ({type(e).__name__}: {e})") from None
        if len(self._roots) and (self._roots.min() < 0 or self._roots.max() >= self.num_nodes):
            raise SplatFormatError(f"{index_path}: root rows outside 0..{self.num_nodes - 1}")
        self.rows_read = 0

    def _open(self, name: str, spec: dict) -> np.ndarray:
        path = self.folder / spec["file"]
        if Path(spec["file"]).name != spec["file"]:
            raise SplatFormatError(f"{self.folder / INDEX}: array file {spec['file']!r} is not in the folder")
        try:
            array = np.load(path, mmap_mode="r", allow_pickle=False)
        except FileNotFoundError:
            raise SplatFormatError(f"{self.folder}: {spec['file']} is missing") from None
        except ValueError as e:
            raise SplatFormatError(f"{path}: not a .npy array ({e})") from None
        k = (self.sh_degree + 1) ** 2
        expected = {"children": (self.num_nodes, 2), "subtree_end": (self.num_nodes,), "bounds": (self.num_nodes, 6),
                    "means": (self.num_nodes, 3), "quats": (self.num_nodes, 4), "log_scales": (self.num_nodes, 3),
                    "opacity_logits": (self.num_nodes,), "sh": (self.num_nodes, k, 3)}[name]
        if array.shape != expected or str(array.dtype) != spec["dtype"]:
            raise SplatFormatError(f"{path}: {array.dtype} {array.shape}, the index says {spec['dtype']} {expected}")
        return array

    @property
    def roots(self) -> np.ndarray:
        return self._roots

    @property
    def children(self) -> _Rows:
        return _CheckedChildren(self, self._arrays["children"])

    @property
    def bounds(self) -> _Rows:
        return _Rows(self, self._arrays["bounds"])

    @property
    def subtree_end(self) -> _Rows:
        return _Rows(self, self._arrays["subtree_end"])

    def gaussians(self, rows: np.ndarray) -> Splats:
        """The Gaussians of ``rows`` (in that order) as float32 Splats."""
        rows = np.asarray(rows, dtype=np.int64)
        if len(rows) and (rows.min() < 0 or rows.max() >= self.num_nodes):
            raise IndexError(f"rows outside 0..{self.num_nodes - 1}")
        cols = {f: torch.from_numpy(np.array(self._arrays[f][rows])) for f in GAUSSIAN_ARRAYS}
        self.rows_read += len(rows)  # one row per node, however many arrays hold its fields
        return Splats(**cols)

    def close(self) -> None:
        """Drop the memory maps (also done when the store is garbage collected)."""
        self._arrays = {}

    def __enter__(self) -> LodStore:
        return self

    def __exit__(self, *exc: object) -> None:
        with contextlib.suppress(Exception):
            self.close()


class _CheckedChildren(_Rows):
    def __getitem__(self, rows: Any) -> np.ndarray:
        out = super().__getitem__(rows)
        if out.size and (out.min() < -1 or out.max() >= len(self)):
            raise SplatFormatError(f"{self._store.folder}: children.npy points outside the tree's rows")
        return out


def open_tree(folder: str | os.PathLike) -> LodStore:
    """A stored tree (:func:`save_tree`), memory-mapped; nothing but its index is read until a cut asks."""
    return LodStore(folder)
