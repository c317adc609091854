"""The plan of a batch: which scene files the inputs name, and where each one's output goes.

Convention: a file argument's output is ``DIR/<its name>``; a folder's scene files (searched recursively)
keep their path relative to the folder, ``DIR/<relative path>``; a glob's matches keep their path relative to
the glob's fixed leading folders. The output name then takes the operation's extension in place of the
scene's own (``.compressed.ply`` counts as one extension). Folders yield the files whose name says a splat
format (``.ply``, ``.compressed.ply``, ``.spz``, ``.splat``, ``.sog``, ``.sfz``); a SOG folder's
``meta.json`` is not picked up from a folder, only when named.
"""

from __future__ import annotations

import glob
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from ..io import format_from_name

_COMPOUND = (".compressed.ply", ".latents.npz")


@dataclass(frozen=True)
class Task:
    """One scene of a batch (its input file and the output the operation writes), or one part of a huge scene:
    splats ``part[0] .. part[1] - 1`` of the input, written to a part file that the batch assembles."""

    input: str
    output: str
    part: tuple[int, int] | None = None

    @property
    def key(self) -> str:
        """How the manifest names the task: the input, and for a part its range (``scene.ply#0:4194304``)."""
        return self.input if self.part is None else f"{self.input}#{self.part[0]}:{self.part[1]}"


def stem_of(name: str) -> str:
    """``name`` without its splat extension (``a.compressed.ply`` -> ``a``, ``b.ply`` -> ``b``)."""
    lower = name.lower()
    for suffix in _COMPOUND:
        if lower.endswith(suffix):
            return name[: -len(suffix)]
    return os.path.splitext(name)[0]


def _is_scene_file(path: Path) -> bool:
    return path.is_file() and path.name.lower() != "meta.json" and format_from_name(path) is not None


def _glob_root(pattern: str) -> Path:
    """The leading folders of ``pattern`` that hold no wildcard."""
    parts = Path(pattern).parts
    fixed = []
    for part in parts[:-1]:
        if glob.has_magic(part):
            break
        fixed.append(part)
    return Path(*fixed) if fixed else Path(".")


def expand_inputs(inputs: Sequence[str | os.PathLike]) -> list[tuple[Path, Path]]:
    """(scene file, path to mirror under the output folder) for every scene the inputs name, in order.

    Raises:
        FileNotFoundError: an input that is neither a file, a folder nor a glob with matches.
    """
    found: list[tuple[Path, Path]] = []
    for item in inputs:
        text = os.fspath(item)
        path = Path(text)
        if path.is_file():
            found.append((path, Path(path.name)))
        elif path.is_dir():
            files = sorted(p for p in path.rglob("*") if _is_scene_file(p))
            found.extend((p, p.relative_to(path)) for p in files)
        elif glob.has_magic(text):
            root = _glob_root(text)
            matches = sorted(Path(m) for m in glob.glob(text, recursive=True) if Path(m).is_file())
            if not matches:
                raise FileNotFoundError(f"no files match {text}")
            found.extend((m, m.relative_to(root) if m.is_relative_to(root) else Path(m.name)) for m in matches)
        else:
            raise FileNotFoundError(f"no such file or folder: {text}")
    return found


def plan(inputs: Sequence[str | os.PathLike], out_dir: str | os.PathLike, extension: str | None) -> list[Task]:
    """The tasks of a batch: each scene of ``inputs`` with its output under ``out_dir``.

    Args:
        inputs: files, folders and globs.
        out_dir: the output folder.
        extension: the outputs' extension with its dot (``.spz``, ``.latents.npz``), or None to keep each
            input's own.

    Raises:
        FileNotFoundError: an input names nothing.
        ValueError: two inputs would write the same output, or one scene is named twice.
    """
    tasks: list[Task] = []
    by_output: dict[str, str] = {}
    seen: set[str] = set()
    for src, mirror in expand_inputs(inputs):
        key = os.path.realpath(src)
        if key in seen:
            continue  # a file named twice (as a file and inside a folder, say) runs once
        seen.add(key)
        name = mirror.name if extension is None else stem_of(mirror.name) + extension
        dst = os.fspath(Path(out_dir) / mirror.parent / name)
        if dst in by_output:
            raise ValueError(f"{by_output[dst]} and {src} would both write {dst}; give them different names")
        by_output[dst] = os.fspath(src)
        tasks.append(Task(os.fspath(src), dst))
    return tasks


__all__ = ["Task", "expand_inputs", "plan", "stem_of"]
