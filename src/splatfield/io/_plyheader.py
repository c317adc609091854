"""PLY header parsing shared by the PLY-based formats.

A PLY file is a text header (``ply``, ``format ...``, ``element NAME COUNT`` followed by its
``property TYPE NAME`` / ``property list COUNT_TYPE ITEM_TYPE NAME`` lines, ``end_header``) and a
body with the elements' data in header order. :func:`parse_header` turns the header into a
:class:`PlyHeader` whose elements carry numpy dtypes in the file's byte order, so binary bodies can be
viewed with a single structured dtype.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from functools import cached_property, lru_cache
from typing import BinaryIO

import numpy as np

from ..errors import SplatFormatError

FORMATS = ("ascii", "binary_little_endian", "binary_big_endian")

PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}

# Headers of real splat files are a few kB; the cap stops a non-PLY file from being read whole.
MAX_HEADER_BYTES = 1 << 20

_BYTE_ORDER = {"ascii": "=", "binary_little_endian": "<", "binary_big_endian": ">"}
_DTYPES = {(order, name): np.dtype(order + code) for order in "=<>" for name, code in PLY_TYPES.items()}


@dataclass(frozen=True)
class PlyProperty:
    """One property of an element.

    Attributes:
        name: property name.
        dtype: numpy dtype of the value (of each list item for list properties), in the file's byte order.
        count_dtype: for list properties the dtype of the leading item count, else None.
    """

    name: str
    dtype: np.dtype
    count_dtype: np.dtype | None = None

    @property
    def is_list(self) -> bool:
        return self.count_dtype is not None


@dataclass(frozen=True)
class PlyElement:
    """An element (``vertex``, ``face``, ``chunk``...): ``count`` records of ``properties``."""

    name: str
    count: int
    properties: tuple[PlyProperty, ...] = ()

    @cached_property
    def property_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.properties)

    @cached_property
    def has_lists(self) -> bool:
        return any(p.is_list for p in self.properties)

    @cached_property
    def dtype(self) -> np.dtype:
        """Packed structured dtype of one record; raises SplatFormatError for elements with list properties."""
        if self.has_lists:
            raise SplatFormatError(f"PLY element {self.name!r} has list properties: records have no fixed size")
        return _record_dtype(self.properties)

    @cached_property
    def itemsize(self) -> int:
        """Bytes per record in a binary body."""
        return self.dtype.itemsize


@dataclass(frozen=True)
class PlyHeader:
    """A parsed PLY header.

    Attributes:
        format: ``ascii``, ``binary_little_endian`` or ``binary_big_endian``.
        version: the version token of the format line (``1.0``).
        elements: the elements in file order.
        header_size: bytes from the start of the file to the first byte of the body.
        comments: the text of ``comment`` and ``obj_info`` lines, in order.
    """

    format: str
    version: str
    elements: tuple[PlyElement, ...]
    header_size: int
    comments: tuple[str, ...] = field(default=())

    @property
    def is_binary(self) -> bool:
        return self.format != "ascii"

    def element(self, name: str) -> PlyElement | None:
        """The first element called ``name``, or None."""
        return next((e for e in self.elements if e.name == name), None)

    def data_offset(self, name: str) -> int:
        """Byte offset from the start of a binary file to the data of element ``name``.

        Raises SplatFormatError for ASCII files, for a missing element, and when an earlier element has
        list properties (its size cannot be known without reading it).
        """
        if not self.is_binary:
            raise SplatFormatError("PLY data offsets exist only in binary files")
        if self.element(name) is None:
            raise SplatFormatError(f"PLY file has no element {name!r}")
        offset = self.header_size
        for e in self.elements:
            if e.name == name:
                break
            offset += e.count * e.itemsize
        return offset


@lru_cache(maxsize=64)
def _record_dtype(properties: tuple[PlyProperty, ...]) -> np.dtype:
    return np.dtype([(p.name, p.dtype) for p in properties])


@lru_cache(maxsize=1024)
def _parse_property(order: str, tokens: tuple[str, ...]) -> PlyProperty | str:
    """The property of a ``property ...`` line's tokens, or why they are malformed.

    Memoised: every splat file repeats the same few dozen property lines.
    """
    if tokens[:1] == ("list",):
        if len(tokens) != 4:
            return "expected 'property list COUNT_TYPE ITEM_TYPE NAME'"
        count_dtype, item_dtype = _DTYPES.get((order, tokens[1])), _DTYPES.get((order, tokens[2]))
        if count_dtype is None or item_dtype is None:
            return _unknown_type(tokens[1] if count_dtype is None else tokens[2])
        if count_dtype.kind == "f":
            return "list count type must be an integer type"
        return PlyProperty(tokens[3], item_dtype, count_dtype)
    if len(tokens) != 2:
        return "expected 'property TYPE NAME'"
    dtype = _DTYPES.get((order, tokens[0]))
    return _unknown_type(tokens[0]) if dtype is None else PlyProperty(tokens[1], dtype)


def _unknown_type(type_name: str) -> str:
    return f"unknown type {type_name!r} (known: {', '.join(PLY_TYPES)})"


def _parse_error(line_no: int, line: str, why: str) -> SplatFormatError:
    return SplatFormatError(f"malformed PLY header, line {line_no} {line!r}: {why}")


def _header_end(buf: bytes) -> int | None:
    """Offset just past the ``end_header`` line terminator, or None if the header is incomplete."""
    pos = 0
    while True:
        i = buf.find(b"end_header", pos)
        if i < 0:
            return None
        j = i + len(b"end_header")
        at_line_start = i > 0 and buf[i - 1 : i] == b"\n"
        if at_line_start and buf[j : j + 1] == b"\n":
            return j + 1
        if at_line_start and buf[j : j + 2] == b"\r\n":
            return j + 2
        if at_line_start and len(buf) < j + 2:
            return None
        pos = j


def parse_header(buf: bytes) -> PlyHeader:
    """Parse the PLY header at the start of ``buf`` (which may continue with the body).

    Raises:
        SplatFormatError: wrong magic, no ``end_header``, an unknown format, type or line, a bad count,
            a property outside an element or a duplicate property name.
    """
    if not buf.startswith(b"ply") or buf[3:4] not in (b"\n", b"\r"):
        raise SplatFormatError(f"not a PLY file: it starts with {buf[:16]!r}, expected b'ply\\n'")
    end = _header_end(buf)
    if end is None:
        raise SplatFormatError("malformed PLY header: no 'end_header' line")
    try:
        text = buf[:end].decode("ascii")
    except UnicodeDecodeError as e:
        raise SplatFormatError(f"malformed PLY header: non-ASCII byte at offset {e.start}") from None

    lines = text.splitlines()
    fmt = version = None
    order = "="
    comments: list[str] = []
    elements: list[tuple[str, int, list[PlyProperty]]] = []
    names_seen: set[str] = set()
    for line_no, line in enumerate(lines[1:-1], start=2):
        keyword, *tokens = line.split() or [""]
        if keyword in ("comment", "obj_info"):
            comments.append(line.strip()[len(keyword):].strip())
        elif keyword == "format":
            if fmt is not None:
                raise _parse_error(line_no, line, "second format line")
            if len(tokens) != 2:
                raise _parse_error(line_no, line, "expected 'format TYPE VERSION'")
            if tokens[0] not in FORMATS:
                raise _parse_error(line_no, line, f"unsupported format {tokens[0]!r} (known: {', '.join(FORMATS)})")
            fmt, version = tokens
            order = _BYTE_ORDER[fmt]
        elif keyword == "element":
            if fmt is None:
                raise _parse_error(line_no, line, "element before the format line")
            if len(tokens) != 2 or not tokens[1].isdigit():
                raise _parse_error(line_no, line, "expected 'element NAME COUNT' with a non-negative integer count")
            elements.append((tokens[0], int(tokens[1]), []))
            names_seen = set()
        elif keyword == "property":
            if not elements:
                raise _parse_error(line_no, line, "property before any element")
            props = elements[-1][2]
            prop = _parse_property(order, tuple(tokens))
            if isinstance(prop, str):
                raise _parse_error(line_no, line, prop)
            if prop.name in names_seen:
                raise _parse_error(line_no, line, f"duplicate property {prop.name!r} in element {elements[-1][0]!r}")
            names_seen.add(prop.name)
            props.append(prop)
        elif keyword:
            raise _parse_error(line_no, line, f"unknown keyword {keyword!r}")
    if fmt is None or version is None:
        raise SplatFormatError("malformed PLY header: no format line")
    return PlyHeader(
        format=fmt,
        version=version,
        elements=tuple(PlyElement(name, count, tuple(props)) for name, count, props in elements),
        header_size=end,
        comments=tuple(comments),
    )


def read_header(source: str | os.PathLike | BinaryIO) -> PlyHeader:
    """Read and parse the header of a PLY file given by path or as a binary file object.

    A file object is read from its start and left positioned at the first byte of the body. Errors are
    SplatFormatError with the file name in the message.
    """
    if isinstance(source, (str, os.PathLike)):
        with open(source, "rb") as f:
            return read_header(f)
    name = getattr(source, "name", "<PLY stream>")
    source.seek(0)
    buf = b""
    while True:
        more = source.read(max(65536, len(buf)))
        buf += more
        complete = not more or len(buf) >= MAX_HEADER_BYTES or _header_end(buf) is not None
        if complete or not buf.startswith(b"ply"):
            break
    try:
        header = parse_header(buf)
    except SplatFormatError as e:
        raise SplatFormatError(f"{name}: {e}") from None
    source.seek(header.header_size)
    return header


__all__ = ["FORMATS", "PLY_TYPES", "PlyElement", "PlyHeader", "PlyProperty", "parse_header", "read_header"]
