"""Encoding, decoding and reconstructing scene files in bounded memory.

The codec works on chunks already (:class:`~splatfield.vae.codec.VAECodec`); these functions feed it from
a file and write its output to a file a chunk at a time, so a scene larger than memory goes through too
when its formats stream (PLY, compressed PLY, SPZ: see :mod:`splatfield.io.streaming`). Other formats are
read or written whole. Latents files are written whole (about 144 bytes per Gaussian at D = 32): memory then
holds the latents and one chunk of splats, never the scene.

Each Gaussian is encoded and decoded on its own, so the result does not depend on the chunk size.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

import torch

from ..io import detect_format, file_info, load, output_format, save
from ..io._writing import check_range
from ..io.dispatch import FileInfo
from ..io.streaming import STREAMING_FORMATS, iter_chunks, largest_coordinate, open_writer
from .codec import Latents, VAECodec

FILE_CHUNK = 1 << 18
Progress = Callable[[int, int], None]


def _whole_chunks(chunk_size: int) -> int:
    if chunk_size < 1:
        raise ValueError(f"chunk size must be >= 1, got {chunk_size}")
    return -(-chunk_size // 256) * 256  # whole 256-splat chunks of a compressed PLY, at either end


def _source_chunks(src: str | os.PathLike, chunk_size: int, read_options: dict[str, Any],
                   splat_range: tuple[int, int] | None = None):
    """(count, chunks) of a scene file (or of splats ``start .. stop - 1`` of it): streamed where its format
    streams, else one chunk of the whole."""
    chunk_size = _whole_chunks(chunk_size)
    if not os.path.exists(src):
        raise FileNotFoundError(f"no such file: {src}")
    fmt = detect_format(src)
    if fmt in STREAMING_FORMATS:
        start, stop = check_range(*(splat_range or (0, None)), file_info(src, fmt).count)
        return stop - start, iter_chunks(src, chunk_size, fmt, start=start, stop=stop, **read_options)
    whole = load(src, fmt, **read_options)
    start, stop = check_range(*(splat_range or (0, None)), len(whole))
    return stop - start, iter([whole[start:stop]])


def encode_file(codec: VAECodec, src: str | os.PathLike, dst: str | os.PathLike, chunk_size: int = FILE_CHUNK,
                read_options: dict[str, Any] | None = None, progress: Progress | None = None,
                splat_range: tuple[int, int] | None = None) -> Latents:
    """Encode the scene in ``src`` (or its splats ``start .. stop - 1``, ``splat_range``) into a latents file
    ``dst`` (.npz, atomic), reading it a chunk at a time.

    Returns:
        The latents written.
    """
    count, chunks = _source_chunks(src, chunk_size, dict(read_options or {}), splat_range)
    centers, log_size = torch.empty(count, 3), torch.empty(count)
    z = torch.empty(count, codec.latent_dim)
    done = 0
    for chunk in chunks:
        part = codec.encode(chunk)
        stop = done + len(part)
        centers[done:stop], log_size[done:stop], z[done:stop] = part.centers, part.log_size, part.z
        done = stop
        if progress is not None:
            progress(done, count)
    latents = Latents(centers, log_size, z, codec.sh_degree, codec.model_id)
    latents.save(dst)
    return latents


def _write_chunks(produce: Callable[[Any], Any], count: int, chunks, dst: str | os.PathLike, sh_degree: int,
                  write_options: dict[str, Any], largest_coordinate: Callable[[], float],
                  progress: Progress | None) -> FileInfo:
    """Write ``produce(chunk)`` for every chunk to ``dst``, streamed where its format streams."""
    fmt = output_format(dst)
    if fmt not in STREAMING_FORMATS:
        from ..splats import Splats

        parts = [produce(c) for c in chunks]
        save(Splats.concat(parts) if parts else Splats.empty(sh_degree), dst, fmt, **write_options)
        if progress is not None:
            progress(count, count)
        return file_info(dst, fmt)
    options = dict(write_options)
    if fmt == "spz" and options.get("fractional_bits") is None:
        options["largest_coordinate"] = largest_coordinate()
    done = 0
    with open_writer(dst, count, sh_degree, fmt, **options) as out:
        for chunk in chunks:
            splats = produce(chunk)
            out.append(splats)
            done += len(splats)
            if progress is not None:
                progress(done, count)
    return file_info(dst, fmt)


def reconstruct_file(codec: VAECodec, src: str | os.PathLike, dst: str | os.PathLike,
                     chunk_size: int = FILE_CHUNK, read_options: dict[str, Any] | None = None,
                     write_options: dict[str, Any] | None = None, progress: Progress | None = None,
                     splat_range: tuple[int, int] | None = None) -> FileInfo:
    """Encode and decode the scene in ``src`` (or its splats ``start .. stop - 1``, ``splat_range``) and
    write the result to ``dst`` (format from its name, atomic), a chunk at a time where both formats stream.

    An SPZ target without ``fractional_bits`` reads the source one more time first: the decoded means are
    the source's, whose largest coordinate fixes the position precision.
    """
    read_options = dict(read_options or {})
    count, chunks = _source_chunks(src, chunk_size, read_options, splat_range)

    def largest() -> float:
        return largest_coordinate(_source_chunks(src, chunk_size, read_options, splat_range)[1])

    return _write_chunks(codec.reconstruct, count, chunks, dst, codec.sh_degree, dict(write_options or {}),
                         largest, progress)


def decode_file(codec: VAECodec, latents: Latents, dst: str | os.PathLike, chunk_size: int = FILE_CHUNK,
                write_options: dict[str, Any] | None = None, progress: Progress | None = None) -> FileInfo:
    """Decode ``latents`` into the scene file ``dst``, written a chunk at a time where its format streams."""
    chunk_size = _whole_chunks(chunk_size)
    chunks = (latents[i : i + chunk_size] for i in range(0, len(latents), chunk_size))
    largest = lambda: float(latents.centers.abs().max()) if len(latents) else 0.0  # noqa: E731
    return _write_chunks(codec.decode, len(latents), chunks, dst, latents.sh_degree, dict(write_options or {}),
                         largest, progress)


__all__ = ["FILE_CHUNK", "decode_file", "encode_file", "reconstruct_file"]
