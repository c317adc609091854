"""The ``.sfz`` container: a fixed header, the encoder's settings (JSON), a table of named streams with their
lengths and CRC-32s, then the streams back to back. Byte layout: docs/FORMAT-SFZ.md.

The reader is streaming: :class:`SfzReader` reads the header and table first, checks that every stream the
table names lies within the file (a truncated file fails here, naming the first stream cut short), then
hands out one stream at a time, checking its CRC-32 as it reads it. Memory holds one stream, never the file.
"""

from __future__ import annotations

import json
import os
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from typing import IO, Any

from .._atomic import atomic_write
from ..errors import SplatFormatError

MAGIC = b"SFZ\x00"
VERSION = 2  # 2: scales, rotations, colors and opacities are predicted streams
# magic, version, flags, splat count, SH degree, codec id, stream count, settings length
_HEADER = struct.Struct("<4sHHQBBHI")
_CRC = struct.Struct("<I")
_ENTRY = struct.Struct("<QI")  # stream length, CRC-32 (after the stream's name)
CODEC_IDS = {"quantized": 0, "latent": 1}
MAX_SETTINGS_BYTES = 1 << 20
MAX_STREAMS = 256


@dataclass(frozen=True)
class Header:
    """What an .sfz file says about itself before its streams."""

    count: int
    sh_degree: int
    codec: str
    settings: dict[str, Any]
    streams: tuple[tuple[str, int, int], ...]  # (name, length, crc32) in file order
    data_offset: int  # where the first stream starts

    @property
    def stream_names(self) -> tuple[str, ...]:
        return tuple(name for name, _, _ in self.streams)

    def stream_bytes(self) -> dict[str, int]:
        return {name: length for name, length, _ in self.streams}


def write(path: str | os.PathLike, count: int, sh_degree: int, codec: str, settings: dict[str, Any],
          streams: list[tuple[str, bytes]]) -> None:
    """Write a container atomically (nothing is left at ``path`` if anything fails)."""
    with atomic_write(path) as f:
        f.write(to_bytes(count, sh_degree, codec, settings, streams))


def to_bytes(count: int, sh_degree: int, codec: str, settings: dict[str, Any],
             streams: list[tuple[str, bytes]]) -> bytes:
    """The bytes of a container (see :func:`write`)."""
    if codec not in CODEC_IDS:
        raise ValueError(f"unknown codec {codec!r}; known: {', '.join(CODEC_IDS)}")
    if len(streams) > MAX_STREAMS:
        raise ValueError(f"at most {MAX_STREAMS} streams, got {len(streams)}")
    text = json.dumps(settings, sort_keys=True, separators=(",", ":")).encode()
    if len(text) > MAX_SETTINGS_BYTES:
        raise ValueError(f"settings of {len(text)} bytes exceed {MAX_SETTINGS_BYTES}")
    head = bytearray(_HEADER.pack(MAGIC, VERSION, 0, count, sh_degree, CODEC_IDS[codec], len(streams), len(text)))
    head += text
    for name, data in streams:
        raw = name.encode("ascii")
        if not 0 < len(raw) < 256:
            raise ValueError(f"stream name {name!r} must be 1-255 ASCII characters")
        head += bytes([len(raw)]) + raw + _ENTRY.pack(len(data), zlib.crc32(data))
    head += _CRC.pack(zlib.crc32(head))
    return bytes(head) + b"".join(data for _, data in streams)


def _read_exact(f: IO[bytes], n: int, what: str, path: str) -> bytes:
    data = f.read(n)
    if len(data) != n:
        raise SplatFormatError(f"{path}: truncated in the {what}: {len(data)} of {n} bytes")
    return data


def read_header(f: IO[bytes], path: str, file_size: int) -> Header:
    """Read and check the header, settings and stream table from the start of ``f``.

    Raises:
        SplatFormatError: not an .sfz file, an unknown version, a header whose CRC-32 fails, or streams
            reaching beyond the end of the file (naming the first such stream).
    """
    fixed = _read_exact(f, _HEADER.size, "header", path)
    magic, version, _flags, count, sh_degree, codec_id, n_streams, settings_len = _HEADER.unpack(fixed)
    if magic != MAGIC:
        raise SplatFormatError(f"{path}: not an .sfz file (starts with {fixed[:4]!r}, expected {MAGIC!r})")
    if version != VERSION:
        raise SplatFormatError(f"{path}: .sfz version {version} is not supported (this reader knows {VERSION})")
    if settings_len > MAX_SETTINGS_BYTES or n_streams > MAX_STREAMS:
        raise SplatFormatError(f"{path}: corrupt header ({settings_len}-byte settings, {n_streams} streams)")
    head = bytearray(fixed)
    head += _read_exact(f, settings_len, "settings", path)
    entries = []
    for _ in range(n_streams):
        size = _read_exact(f, 1, "stream table", path)
        raw = _read_exact(f, size[0], "stream table", path)
        entry = _read_exact(f, _ENTRY.size, "stream table", path)
        head += size + raw + entry
        entries.append((raw, *_ENTRY.unpack(entry)))
    (crc,) = _CRC.unpack(_read_exact(f, _CRC.size, "header", path))
    if crc != zlib.crc32(head):
        raise SplatFormatError(f"{path}: the header is corrupt (its CRC-32 does not match)")
    codec = {v: k for k, v in CODEC_IDS.items()}.get(codec_id)
    if codec is None:
        raise SplatFormatError(f"{path}: unknown codec id {codec_id}")
    try:
        settings = json.loads(bytes(head[_HEADER.size:_HEADER.size + settings_len]))
        streams = tuple((raw.decode("ascii"), length, c) for raw, length, c in entries)
    except (UnicodeDecodeError, ValueError) as e:
        raise SplatFormatError(f"{path}: unreadable settings or stream names: {e}") from None
    offset = len(head) + _CRC.size
    end = offset
    for name, length, _ in streams:
        if end + length > file_size:
            raise SplatFormatError(
                f"{path}: truncated: stream {name!r} needs {length} bytes at offset {end}, "
                f"the file ends after {max(file_size - end, 0)} of them")
        end += length
    if end != file_size:
        raise SplatFormatError(f"{path}: {file_size - end} unexpected bytes after the last stream")
    return Header(count, sh_degree, codec, settings, streams, offset)


class SfzReader:
    """Streaming access to an .sfz file: ``with SfzReader(path) as r: r.header; r.stream("positions")``.

    Streams must be asked for in file order (each is read once, then forgotten); asking for a stream the file
    does not hold, or out of order, raises SplatFormatError naming it.
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = str(path)
        self._f = open(path, "rb")  # noqa: SIM115  (closed by close() / the context manager)
        try:
            self.header = read_header(self._f, self.path, os.fstat(self._f.fileno()).st_size)
        except BaseException:
            self._f.close()
            raise
        self._next = 0

    def __enter__(self) -> SfzReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._f.close()

    def stream(self, name: str) -> bytes:
        """The bytes of stream ``name``, its CRC-32 checked."""
        names = self.header.stream_names
        if name not in names[self._next:]:
            where = "is missing" if name not in names else "was asked for out of order"
            raise SplatFormatError(f"{self.path}: stream {name!r} {where}")
        while names[self._next] != name:  # streams this decoder does not use are skipped
            self._f.seek(self.header.streams[self._next][1], os.SEEK_CUR)
            self._next += 1
        _, length, crc = self.header.streams[self._next]
        data = _read_exact(self._f, length, f"stream {name!r}", self.path)
        self._next += 1
        if zlib.crc32(data) != crc:
            raise SplatFormatError(f"{self.path}: stream {name!r} is corrupt (its CRC-32 does not match)")
        return data

    def streams(self) -> Iterator[tuple[str, bytes]]:
        """Every remaining stream in file order."""
        for name in self.header.stream_names[self._next:]:
            yield name, self.stream(name)


def read_header_of(path: str | os.PathLike) -> Header:
    """The checked header of an .sfz file (reads no stream)."""
    with SfzReader(path) as r:
        return r.header


def looks_like_sfz(head: bytes) -> bool:
    return head[:4] == MAGIC

