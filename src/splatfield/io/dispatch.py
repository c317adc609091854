"""Choosing the format module of a splat file: from its content, then its name; ``load``, ``save`` and
``file_info`` (what a file holds, from its header)."""

from __future__ import annotations

import importlib
import os
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

from ..errors import SplatFormatError
from ..splats import Splats
from ._plyheader import read_header

FORMATS = ("ply", "compressed_ply", "spz", "splat", "sog", "sfz")


def _module(fmt: str) -> ModuleType:
    if fmt not in FORMATS:
        raise SplatFormatError(f"unknown format {fmt!r}; known: {', '.join(FORMATS)}")
    return importlib.import_module(f"{__package__}.{fmt}")


def _ply_header_is_compressed(head: bytes) -> bool:
    end = head.find(b"end_header")
    header = head[: end if end >= 0 else len(head)]
    return b"element chunk" in header and b"packed_position" in header


def format_from_name(path: str | os.PathLike) -> str | None:
    """Format implied by the file name alone, or None."""
    name = Path(path).name.lower()
    if name.endswith(".compressed.ply"):
        return "compressed_ply"
    if name.endswith(".sog") or name == "meta.json":
        return "sog"
    for ext, fmt in ((".ply", "ply"), (".spz", "spz"), (".splat", "splat"), (".sfz", "sfz")):
        if name.endswith(ext):
            return fmt
    return None


def _format_from_magic(head: bytes) -> str | None:
    if head.startswith(b"ply"):
        return "compressed_ply" if _ply_header_is_compressed(head) else "ply"
    if head[:4] == b"NGSP" or head[:2] == b"\x1f\x8b":
        return "spz"
    if head[:4] == b"PK\x03\x04":  # a ZIP: a SOG bundle (its reader says so if meta.json is missing)
        return "sog"
    if head[:4] == b"SFZ\x00":
        return "sfz"
    return None


def detect_format(path: str | os.PathLike) -> str:
    """Format of an existing file, from its content first (magic bytes), then its extension.

    ``.splat`` files have no header, so the first float of one may spell another format's magic (``ply``,
    ``NGSP``, gzip's 1f 8b): a file named ``.splat`` is taken as ``.splat`` unless its header really is a
    valid header of the format its magic names. A folder holding ``meta.json`` is a SOG scene (its folder form),
    and so is a JSON file named ``meta.json``.
    """
    if os.path.isdir(path):
        if os.path.isfile(os.path.join(path, "meta.json")):
            return "sog"
        raise SplatFormatError(f"{path}: Is a directory, without the meta.json of a SOG scene's folder form")
    with open(path, "rb") as f:
        head = f.read(4096)
    by_name = format_from_name(path)
    by_magic = _format_from_magic(head)
    if by_magic is not None:
        if by_name == "splat" and not _has_valid_header(path, by_magic):
            return "splat"
        return by_magic
    if by_name == "splat" or (by_name == "sog" and head.lstrip()[:1] == b"{"):
        return by_name
    if by_name is not None:
        raise SplatFormatError(f"{path}: content does not look like a {by_name} file (starts with {head[:8]!r})")
    raise SplatFormatError(f"{path}: cannot tell the splat format from its name or content")


def _has_valid_header(path: str | os.PathLike, fmt: str) -> bool:
    try:
        file_info(path, fmt)
    except SplatFormatError:
        return False
    return True


@dataclass(frozen=True)
class FileInfo:
    """What a splat file's header says it holds.

    Attributes:
        format: one of :data:`FORMATS`.
        count: number of splats.
        sh_degree: SH degree stored.
        details: format-specific facts of the header, or "" (SPZ: version and position precision).
    """

    format: str
    count: int
    sh_degree: int
    details: str = ""

    def __str__(self) -> str:
        text = f"{self.count:,} splats, SH degree {self.sh_degree}"
        return f"{text}; {self.details}" if self.details else text


# f_rest_* properties (all channels) -> SH degree
_DEGREE_OF_REST_COUNT = {0: 0, 9: 1, 24: 2, 45: 3}


def _ply_info(path: str | os.PathLike, fmt: str) -> FileInfo:
    header = read_header(path)
    vertex = header.element("vertex")
    if vertex is None:
        raise SplatFormatError(f"{path}: the PLY file has no vertex element")
    sh = header.element("sh") if fmt == "compressed_ply" else vertex
    rest = sum(name.startswith("f_rest_") for name in sh.property_names) if sh is not None else 0
    if rest not in _DEGREE_OF_REST_COUNT:
        raise SplatFormatError(f"{path}: {rest} f_rest_* properties; expected 0, 9, 24 or 45")
    return FileInfo(fmt, vertex.count, _DEGREE_OF_REST_COUNT[rest])


def file_info(path: str | os.PathLike, format: str | None = None) -> FileInfo:
    """What the file at ``path`` holds, from its header alone (a ``.splat`` file: from its size).

    Cheap for files of any size; :func:`load` checks the rest.

    Raises:
        SplatFormatError: the header is not a valid header of the format (``format`` or detected).
    """
    fmt = format or detect_format(path)
    module = _module(fmt)
    if fmt in ("ply", "compressed_ply"):
        return _ply_info(path, fmt)
    if fmt == "spz":
        h = module.read_header(path)
        step = f"1/{1 << h.fractional_bits:,}" if h.fractional_bits else "1"
        precision = (f"positions with {h.fractional_bits} fractional bits: {step}-unit steps within "
                     f"+-{1 << (23 - h.fractional_bits):,}") if h.version > 1 else "float16 positions"
        return FileInfo(fmt, h.count, h.sh_degree, f"SPZ v{h.version}, {precision}")
    if fmt == "sog":
        return FileInfo(fmt, *module.read_header(path))
    if fmt == "sfz":
        h = module.read_header(path)
        how = h.settings.get("preset") or (f"target {h.settings['target_psnr']} dB" if h.settings.get("target_psnr")
                                           else "fixed quality")
        return FileInfo(fmt, h.count, h.sh_degree, f"sfz {h.codec} codec, {how}")
    return FileInfo(fmt, module.record_count(path), 0)


def load(path: str | os.PathLike, format: str | None = None, **options: Any) -> Splats:
    """Read a splat file; the format comes from ``format`` or is detected (see :func:`detect_format`).

    Options are passed to the format's reader (for example ``frame="as_stored"`` for SPZ).
    """
    if not os.path.exists(path):
        raise FileNotFoundError(f"no such file: {path}")
    fmt = format or detect_format(path)
    return _module(fmt).read(path, **options)


def output_format(path: str | os.PathLike) -> str:
    """The format a file at ``path`` is written in, from its name; raises SplatFormatError if none fits."""
    fmt = format_from_name(path)
    if fmt is None:
        raise SplatFormatError(
            f"{path}: cannot tell the format from the extension; "
            "use .ply, .compressed.ply, .spz, .splat, .sog, meta.json or .sfz"
        )
    return fmt


def save(splats: Splats, path: str | os.PathLike, format: str | None = None, **options: Any) -> None:
    """Write a splat file atomically; the format comes from ``format`` or the file name.

    Every writer validates the splats first (:class:`SplatValidationError`, an existing file at ``path`` left
    untouched); :func:`file_info` then tells what was written.
    """
    _module(format or output_format(path)).write(splats, path, **options)
