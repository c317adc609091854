"""Huge scenes in a batch: split into parts of whole splat ranges, one task each, assembled in order.

An operation that sets ``splits = True`` (encode, reconstruct) runs on ``(start, stop)`` ranges of a scene
of more than ``split`` splats, each part written to ``DIR/.parts/<output name>.partNNNN.ply`` (or
``.latents.npz`` for latents); once every part is done the batch streams them, in order, into the output and
removes them. Parts start at multiples of :data:`PART_MULTIPLE`, a multiple of the codec's chunk and network
batch, so each Gaussian meets the same arithmetic as in an unsplit run: a split scene's PLY output is the
unsplit one's, byte for byte. Only formats that stream (PLY, compressed PLY, SPZ) are split.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Sequence
from pathlib import Path

from ..io import detect_format, file_info
from ..io.streaming import STREAMING_FORMATS, iter_chunks, largest_coordinate, open_writer
from .plan import Task, stem_of

PART_MULTIPLE = 1 << 16
PARTS_FOLDER = ".parts"


def part_size(split: int) -> int:
    """``split`` rounded up to whole :data:`PART_MULTIPLE` splats."""
    if split < 1:
        raise ValueError(f"split must be >= 1 splat, got {split}")
    return -(-split // PART_MULTIPLE) * PART_MULTIPLE


def split_task(task: Task, out_dir: str | os.PathLike, split: int) -> list[Task]:
    """The parts of ``task``'s scene if it has more than ``split`` splats (rounded, see :func:`part_size`) and
    its format streams; else [] (the scene runs whole, and a file that cannot be read fails there)."""
    size = part_size(split)
    try:
        fmt = detect_format(task.input)
        count = file_info(task.input, fmt).count if fmt in STREAMING_FORMATS else 0
    except (OSError, ValueError):
        return []
    if count <= size:
        return []
    latents = task.output.lower().endswith(".npz")
    relative = Path(task.output).resolve().relative_to(Path(out_dir).resolve())
    folder = Path(out_dir) / PARTS_FOLDER / relative.parent
    stem = stem_of(relative.name)
    suffix = ".latents.npz" if latents else ".ply"
    return [Task(task.input, os.fspath(folder / f"{stem}.part{k:04d}{suffix}"), (start, min(count, start + size)))
            for k, start in enumerate(range(0, count, size))]


def assemble(parts: Sequence[str], output: str, write_options: dict | None = None) -> None:
    """Stream the part files, in order, into ``output`` (atomic), then remove them."""
    if output.lower().endswith(".npz"):
        import torch

        from ..vae import Latents

        pieces = [Latents.load(p) for p in parts]
        first = pieces[0]
        Latents(torch.cat([p.centers for p in pieces]), torch.cat([p.log_size for p in pieces]),
                torch.cat([p.z for p in pieces]), first.sh_degree, first.model_id).save(output)
    else:
        infos = [file_info(p, "ply") for p in parts]
        options = dict(write_options or {})
        if output.lower().endswith(".spz") and options.get("fractional_bits") is None:
            options["largest_coordinate"] = largest_coordinate(c for p in parts for c in iter_chunks(p, format="ply"))
        with open_writer(output, sum(i.count for i in infos), infos[0].sh_degree, **options) as out:
            for p in parts:
                for chunk in iter_chunks(p, format="ply"):
                    out.append(chunk)
    for p in parts:
        os.unlink(p)
    folder = Path(parts[0]).parent
    while folder.name != PARTS_FOLDER and not any(folder.iterdir()):
        folder.rmdir()
        folder = folder.parent
    if folder.name == PARTS_FOLDER and not any(folder.iterdir()):
        shutil.rmtree(folder)


__all__ = ["PARTS_FOLDER", "PART_MULTIPLE", "assemble", "part_size", "split_task"]
