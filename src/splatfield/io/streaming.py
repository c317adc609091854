"""Scenes larger than memory: reading and writing splat files a chunk of splats at a time.

PLY, compressed PLY and SPZ stream both ways (each module's ``iter_chunks`` and ``ChunkWriter``); the other
formats need the whole scene: ``.splat`` and SOG are read and written whole, and ``.sfz`` (the codec's
pruning, k-means and fine-tuning look at every splat at once) is compressed by ``splatfield.compress`` from a
scene in memory. :func:`convert` streams whenever both ends can and loads the scene whole otherwise.

Convention: chunks come in file order and hold ``chunk_size`` splats (compressed PLY: rounded up to whole
256-splat chunks), except the last. Converting streamed gives the same splats as converting whole, with one
exception: compressed PLY output sorts each chunk into Morton order on its own, which equals the whole-scene
sort for scenes of at most ``chunk_size`` splats and gives coarser positions beyond (larger chunk boxes).
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable, Iterable, Iterator
from typing import Any

import torch

from ..errors import SplatFormatError
from ..splats import Splats
from ._writing import ChunkedWriter
from .dispatch import FileInfo, detect_format, file_info, load, output_format, save

STREAMING_FORMATS = ("ply", "compressed_ply", "spz")
DEFAULT_CHUNK = 1 << 20


def _streaming_module(fmt: str):
    if fmt not in STREAMING_FORMATS:
        raise SplatFormatError(f"{fmt} files are read and written whole; the formats that stream are "
                               f"{', '.join(STREAMING_FORMATS)}")
    return importlib.import_module(f"{__package__}.{fmt}")


def iter_chunks(path: str | os.PathLike, chunk_size: int = DEFAULT_CHUNK, format: str | None = None,
                **options: Any) -> Iterator[Splats]:
    """The splats of a PLY, compressed PLY or SPZ file, ``chunk_size`` at a time (options go to the reader:
    ``frame=`` for SPZ; ``start=`` / ``stop=`` for a range of the splats).

    Raises:
        SplatFormatError: a format that does not stream, or a bad file (as the format's reader).
    """
    if not os.path.exists(path):
        raise FileNotFoundError(f"no such file: {path}")
    return _streaming_module(format or detect_format(path)).iter_chunks(path, chunk_size, **options)


def open_writer(path: str | os.PathLike, count: int, sh_degree: int, format: str | None = None,
                **options: Any) -> ChunkedWriter:
    """A :class:`ChunkedWriter` for ``count`` splats of ``sh_degree`` (format from the name; options go to the
    format's writer, for SPZ also ``largest_coordinate``)."""
    return _streaming_module(format or output_format(path)).ChunkWriter(path, count, sh_degree, **options)


def largest_coordinate(chunks: Iterable[Splats]) -> float:
    """The largest |coordinate| of the splats of ``chunks`` (0 for none): what fixes an SPZ writer's position
    precision before its first chunk."""
    return max((float(c.means.abs().max()) for c in chunks if len(c)), default=0.0)


def convert(src: str | os.PathLike, dst: str | os.PathLike, sh_degree: int | None = None,
            chunk_size: int = DEFAULT_CHUNK, read_options: dict[str, Any] | None = None,
            write_options: dict[str, Any] | None = None,
            progress: Callable[[int, int], None] | None = None) -> FileInfo:
    """Convert a splat file into the format of ``dst``'s name, in bounded memory where both formats stream.

    Args:
        src, dst: the files; ``dst`` is written atomically.
        sh_degree: truncate or zero-pad the SH to this degree (default: keep).
        chunk_size: splats per chunk when streaming, rounded up to a multiple of 256 (memory grows with it:
            about 250 bytes per splat at SH 3 for a PLY source, plus the same for the writer's copy).
        read_options, write_options: passed to the format's reader and writer (``frame=`` for SPZ,
            ``fractional_bits=`` for an SPZ target, ...).
        progress: called with (splats done, total) after each chunk.

    Returns:
        What ``dst`` now holds (:func:`file_info`).

    SPZ targets without ``fractional_bits`` read the source twice: a first pass finds the largest
    coordinate, which fixes the position precision before the first chunk is written.
    """
    if chunk_size < 1:
        raise ValueError(f"chunk size must be >= 1, got {chunk_size}")
    chunk_size = -(-chunk_size // 256) * 256  # whole chunks of a compressed PLY, at either end
    read_options, write_options = dict(read_options or {}), dict(write_options or {})
    if not os.path.exists(src):
        raise FileNotFoundError(f"no such file: {src}")
    src_format, dst_format = detect_format(src), output_format(dst)
    total = file_info(src, src_format).count
    if src_format not in STREAMING_FORMATS or dst_format not in STREAMING_FORMATS:
        splats = load(src, src_format, **read_options)
        if sh_degree is not None:
            splats = splats.with_sh_degree(sh_degree)
        save(splats, dst, dst_format, **write_options)
        if progress is not None:
            progress(total, total)
        return file_info(dst, dst_format)
    degree = file_info(src, src_format).sh_degree if sh_degree is None else sh_degree
    if dst_format == "spz" and write_options.get("fractional_bits") is None:
        write_options["largest_coordinate"] = largest_coordinate(iter_chunks(src, chunk_size, **read_options))
    done = 0
    with open_writer(dst, total, degree, dst_format, **write_options) as out, torch.inference_mode():
        for chunk in iter_chunks(src, chunk_size, src_format, **read_options):
            out.append(chunk.with_sh_degree(degree))
            done += len(chunk)
            if progress is not None:
                progress(done, total)
    return file_info(dst, dst_format)


__all__ = ["DEFAULT_CHUNK", "STREAMING_FORMATS", "convert", "iter_chunks", "largest_coordinate", "open_writer"]
