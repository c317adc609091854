"""Choosing the format module of a splat file: from its content, then its name; ``load`` and ``save``."""

from __future__ import annotations

import importlib
import os
from pathlib import Path
from types import ModuleType
from typing import Any

from ..errors import SplatFormatError
from ..splats import Splats

FORMATS = ("ply", "compressed_ply", "spz", "splat")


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
    for ext, fmt in ((".ply", "ply"), (".spz", "spz"), (".splat", "splat")):
        if name.endswith(ext):
            return fmt
    return None


def detect_format(path: str | os.PathLike) -> str:
    """Format of an existing file, from its content first (magic bytes), then its extension."""
    with open(path, "rb") as f:
        head = f.read(4096)
    if head.startswith(b"ply"):
        return "compressed_ply" if _ply_header_is_compressed(head) else "ply"
    if head[:4] == b"NGSP" or head[:2] == b"\x1f\x8b":
        return "spz"
    fmt = format_from_name(path)
    if fmt in ("splat",):
        return fmt
    if fmt is not None:
        raise SplatFormatError(f"{path}: content does not look like a {fmt} file (starts with {head[:8]!r})")
    raise SplatFormatError(f"{path}: cannot tell the splat format from its name or content")


def load(path: str | os.PathLike, format: str | None = None, **options: Any) -> Splats:
    """Read a splat file; the format comes from ``format`` or is detected (see :func:`detect_format`).

    Options are passed to the format's reader (for example ``frame="as_stored"`` for SPZ).
    """
    if not os.path.exists(path):
        raise FileNotFoundError(f"no such file: {path}")
    fmt = format or detect_format(path)
    return _module(fmt).read(path, **options)


def save(splats: Splats, path: str | os.PathLike, format: str | None = None, **options: Any) -> None:
    """Write a splat file atomically; the format comes from ``format`` or the file name."""
    fmt = format or format_from_name(path)
    if fmt is None:
        raise SplatFormatError(
            f"{path}: cannot tell the format from the extension; use .ply, .compressed.ply, .spz or .splat"
        )
    _module(fmt).write(splats, path, **options)
