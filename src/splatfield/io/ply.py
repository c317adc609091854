"""graphdeco-inria Gaussian-splatting PLY: one ``vertex`` element with position, SH, opacity, scale, rotation.

Reading goes by property name, so other writers' orders (splat-transform: ``x y z rot_* scale_* opacity
f_dc_*``, no normals) and other numeric types (``double``, integers) load too; ASCII, binary little- and
big-endian bodies are read. The SH degree (0-3) follows from the number of ``f_rest_*`` properties, which are
channel-major: the first K-1 are red, then green, then blue. ``opacity`` is a logit, ``scale_*`` natural
logs, ``rot_0..3`` the quaternion (w, x, y, z). The normals ``nx ny nz`` belong to the layout and are
dropped. Every other vertex property (SuperSplat's ``transform``, labels, colours) becomes a
``Splats.extras`` column of the same type: char, uchar, short, ushort, int, uint, float, double read as
torch int8, uint8, int16, uint16, int32, uint32, float32, float64 (torch's uint16 / uint32 index,
concatenate and compare, but need ``.long()`` before arithmetic).

Writing produces exactly the layout of graphdeco-inria's ``save_ply`` (float32, binary little-endian,
``x y z nx ny nz f_dc_* f_rest_* opacity scale_* rot_*``, zero normals), followed by the extras columns in
their order, so write -> read -> write is byte-identical. An opacity of exactly 1 (logit +inf) is written
as the float ``inf``. Extras keep their type where PLY has it (the reverse of the reading table); bool is
written as uchar 0 / 1, float16 / bfloat16 as float, and int64 / uint64, which PLY lacks, as int when every
value fits (else the write fails). A column of shape (N, k) is written as properties ``name_0 ..
name_{k-1}`` (trailing dimensions flattened in row-major order) and reads back as those k (N,) columns.
"""

from __future__ import annotations

import itertools
import os
import threading
import warnings
from collections.abc import Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor

import numba
import numpy as np
import torch
from numpy.lib.recfunctions import structured_to_unstructured

from .._atomic import atomic_write
from ..errors import SplatFormatError, SplatValidationError
from ..sh import num_sh_coeffs
from ..splats import Splats, is_extras_name
from ._plyheader import PlyElement, PlyHeader, read_header
from ._writing import ChunkedWriter, check_range, checked_for_writing

_REQUIRED = (
    "x", "y", "z", "f_dc_0", "f_dc_1", "f_dc_2", "opacity",
    "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3",
)
_DEGREE_OF_REST_COUNT = {0: 0, 9: 1, 24: 2, 45: 3}

# Large bodies are de-interleaved in blocks of this many bytes: small enough to keep the loader's memory at
# about the size of the result, large enough that per-block overhead is negligible.
_BLOCK_BYTES = 1 << 20
# Bodies up to this size are read with one system call and de-interleaved in one parallel pass: the extra
# buffer is small in absolute terms, and one pass beats per-block dispatch on typical scene files.
_WHOLE_READ_BYTES = 32 << 20

def property_names(sh_degree: int) -> list[str]:
    """Vertex property names of graphdeco's layout for ``sh_degree``, in file order."""
    n_rest = 3 * (num_sh_coeffs(sh_degree) - 1)
    return (
        ["x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2"]
        + [f"f_rest_{i}" for i in range(n_rest)]
        + ["opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"]
    )


# The layout's properties at any SH degree: every other vertex property is an extras column.
_LAYOUT = frozenset(property_names(3))
# PLY type of each numpy dtype an extras column can have (kind and size; the writer stores little-endian).
_PLY_TYPE = {"i1": "char", "u1": "uchar", "i2": "short", "u2": "ushort", "i4": "int", "u4": "uint",
             "f4": "float", "f8": "double"}


def _extras_of(names: tuple[str, ...]) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The non-layout properties that become extras, and those that cannot (not a valid extras name)."""
    other = [n for n in names if n not in _LAYOUT]
    usable = tuple(n for n in other if is_extras_name(n))
    return usable, tuple(n for n in other if n not in usable)


_Columns = tuple[int, tuple[np.ndarray, ...], tuple[str, ...], tuple[str, ...]]
# Column maps by property-name tuple: files from one writer share a layout, so a load skips rebuilding it.
_COLUMNS_CACHE: dict[tuple[str, ...], _Columns] = {}


def _source_columns(vertex: PlyElement, path: str) -> _Columns:
    """SH degree; per output field (means, quats, log_scales, opacity_logits, sh), the vertex property index
    of each of its (flattened) columns; the properties kept as extras and those dropped (see _extras_of)."""
    names = vertex.property_names
    cached = _COLUMNS_CACHE.get(names)
    if cached is not None:
        return cached
    index = {name: i for i, name in enumerate(names)}
    missing = [name for name in _REQUIRED if name not in index]
    if missing:
        raise SplatFormatError(f"{path}: the vertex element lacks required properties: {', '.join(missing)}")
    rest = [name for name in names if name.startswith("f_rest_")]
    if len(rest) not in _DEGREE_OF_REST_COUNT:
        raise SplatFormatError(
            f"{path}: {len(rest)} f_rest_* properties; expected 0, 9, 24 or 45 (SH degree 0, 1, 2 or 3)"
        )
    if set(rest) != {f"f_rest_{i}" for i in range(len(rest))}:
        raise SplatFormatError(f"{path}: the f_rest_* properties are not numbered f_rest_0..f_rest_{len(rest) - 1}")
    degree = _DEGREE_OF_REST_COUNT[len(rest)]
    per_channel = len(rest) // 3
    sh = []
    for k in range(num_sh_coeffs(degree)):
        for c in range(3):
            sh.append(index[f"f_dc_{c}"] if k == 0 else index[f"f_rest_{c * per_channel + k - 1}"])
    columns = (
        [index[n] for n in ("x", "y", "z")],
        [index[f"rot_{i}"] for i in range(4)],
        [index[f"scale_{i}"] for i in range(3)],
        [index["opacity"]],
        sh,
    )
    if len(_COLUMNS_CACHE) >= 64:
        _COLUMNS_CACHE.clear()
    result = _COLUMNS_CACHE[names] = (degree, tuple(np.asarray(c, dtype=np.int64) for c in columns), *_extras_of(names))
    return result


@numba.njit(nogil=True, cache=True, parallel=True)
def _scatter(table, start, means_cols, quat_cols, scale_cols, opacity_col, sh_cols,
             means, quats, log_scales, opacity, sh):  # pragma: no cover - compiled
    """Copy the rows of a (rows, P) float32 table into rows ``start..`` of the outputs in one pass.

    Returns how many rows fail ``Splats.validate`` (NaN/Inf outside opacity, NaN opacity, zero quaternion),
    so valid files need no second pass; ``v - v != 0`` is true exactly for NaN and +-Inf.
    """
    bad = 0
    for r in numba.prange(table.shape[0]):
        i = start + r
        nonfinite = False
        for j in range(3):
            v = table[r, means_cols[j]]
            means[i, j] = v
            nonfinite |= v - v != 0
        nonzero = False
        for j in range(4):
            v = table[r, quat_cols[j]]
            quats[i, j] = v
            nonfinite |= v - v != 0
            nonzero |= v != 0
        for j in range(3):
            v = table[r, scale_cols[j]]
            log_scales[i, j] = v
            nonfinite |= v - v != 0
        v = table[r, opacity_col]
        opacity[i] = v
        nonfinite |= v != v
        for j in range(sh_cols.shape[0]):
            v = table[r, sh_cols[j]]
            sh[i, j] = v
            nonfinite |= v - v != 0
        bad += nonfinite or not nonzero
    return bad


def _table_maker(vertex: PlyElement):
    """Function turning a block of binary vertex records into a (rows, P) native float32 table."""
    types = {p.dtype for p in vertex.properties}
    record = vertex.dtype

    def as_table(block: np.ndarray, rows: int) -> np.ndarray:
        with np.errstate(over="ignore"):  # doubles beyond float32 become inf and fail validation
            if len(types) == 1:
                (kind,) = types
                table = block.view(kind).reshape(rows, -1)
                return table if table.dtype == np.float32 else table.astype(np.float32)
            return structured_to_unstructured(block.view(record), dtype=np.float32)

    return as_table


def _records_before(header: PlyHeader, vertex: PlyElement) -> int:
    before = 0
    for e in header.elements:
        if e is vertex:
            break
        before += e.count
    return before


def _ascii_table(lines: list[str], count: int, vertex: PlyElement, path: str) -> np.ndarray:
    """(count, P) float64 table of ASCII vertex records, one per line."""
    n_props = len(vertex.properties)
    if len(lines) < count:
        raise SplatFormatError(f"{path}: truncated: the header promises {vertex.count} records of the vertex "
                               "element but the body ends early")
    if count == 0:
        return np.empty((0, n_props))
    try:
        table = np.loadtxt(lines, dtype=np.float64, comments=None, ndmin=2)
    except ValueError as e:
        raise SplatFormatError(f"{path}: malformed ASCII vertex data: {e}") from None
    if table.shape != (count, n_props):
        raise SplatFormatError(f"{path}: ASCII vertex records have {table.shape[1]} values, expected {n_props}")
    return table


def _read_ascii(f, header: PlyHeader, vertex: PlyElement, path: str) -> np.ndarray:
    """(N, P) float64 table of the vertex records of an ASCII body (one record per line)."""
    before = _records_before(header, vertex)
    lines = f.read().decode("latin-1").splitlines()
    return _ascii_table(lines[before : before + vertex.count], vertex.count, vertex, path)


def _ascii_vertex_lines(f, header: PlyHeader, vertex: PlyElement) -> Iterator[str]:
    """The lines of an ASCII body's vertex records, read lazily (the earlier elements' lines skipped)."""
    lines = (line.decode("latin-1") for line in f)
    return itertools.islice(lines, _records_before(header, vertex), None)


def _open_vertex(f, path: str) -> tuple[PlyHeader, PlyElement, int]:
    """Header, vertex element and (binary files) the vertex body's byte offset, checked against the file size.

    The size check comes before anything is allocated, so a corrupt count cannot trigger a huge allocation.
    """
    header = read_header(f)
    vertex = header.element("vertex")
    if vertex is None:
        raise SplatFormatError(f"{path}: the PLY file has no vertex element")
    if vertex.has_lists:
        raise SplatFormatError(f"{path}: the vertex element has list properties, which splats do not use")
    if not header.is_binary:
        return header, vertex, -1
    try:
        offset = header.data_offset("vertex")
    except SplatFormatError as e:
        raise SplatFormatError(f"{path}: {e}") from None
    n = vertex.count
    need = offset + n * vertex.itemsize
    size = os.fstat(f.fileno()).st_size
    if size < need:
        raise SplatFormatError(
            f"{path}: truncated: the header promises {n} vertices ({need} bytes) but the file has {size} bytes"
        )
    return header, vertex, offset


def read(path: str | os.PathLike, device: str | torch.device = "cpu", dtype: torch.dtype = torch.float32) -> Splats:
    """Read a Gaussian-splatting PLY file (any property order, extra properties, any numeric types).

    Vertex properties outside graphdeco's layout become ``extras`` columns of their own type (see the
    module docstring); a property whose name cannot name an extras column (not an identifier, or a
    ``Splats`` field name) is dropped with a warning.

    Args:
        path: the file.
        device, dtype: of the returned tensors (values are read as float32 first); ``dtype`` applies to the
            five fields, not to the extras.

    Raises:
        SplatFormatError: not a PLY file, malformed or unsupported header, missing properties, an
            f_rest count that is not 0/9/24/45, a truncated body, or invalid values (NaN anywhere, Inf
            outside opacity, zero-length quaternions).
    """
    path = os.fspath(path)
    with open(path, "rb") as f:
        header, vertex, offset = _open_vertex(f, path)
        degree, columns, extra_names, dropped = _source_columns(vertex, path)
        if dropped:
            warnings.warn(f"{path}: vertex properties {', '.join(dropped)} dropped: not usable as Splats.extras "
                          "names (identifiers other than the Splats fields)", stacklevel=2)
        n = vertex.count
        extras = {p.name: np.empty(n, p.dtype.newbyteorder("=")) for p in vertex.properties
                  if p.name in extra_names} if extra_names else {}
        if not header.is_binary:
            table = _read_ascii(f, header, vertex, path)
            for name in extra_names:
                extras[name][:] = table[:, vertex.property_names.index(name)]

        tensors, outputs = _empty_fields(n, num_sh_coeffs(degree))
        cols = columns
        invalid_rows = 0

        def fill(block_table: np.ndarray, start: int) -> None:
            nonlocal invalid_rows
            invalid_rows += _scatter(block_table, start, cols[0], cols[1], cols[2], int(cols[3][0]), cols[4], *outputs)

        if header.is_binary:
            _read_binary(f, offset, vertex, fill, extras, path)
        else:
            with np.errstate(over="ignore"):
                table = table.astype(np.float32)
            fill(table, 0)

    return _finished(tensors, extras, invalid_rows, path, device, dtype)


def _empty_fields(n: int, k: int) -> tuple[dict[str, torch.Tensor], list[np.ndarray]]:
    """The five fields of ``n`` splats with ``k`` SH coefficients, uninitialised, and the numpy views that
    :func:`_scatter` fills (sharing memory with the tensors, so filling them fills the result without copies)."""
    tensors = {"means": torch.empty(n, 3), "quats": torch.empty(n, 4), "log_scales": torch.empty(n, 3),
               "opacity_logits": torch.empty(n), "sh": torch.empty(n, k, 3)}
    outputs = [t.numpy() for t in tensors.values()]
    outputs[-1] = outputs[-1].reshape(n, 3 * k)
    return tensors, outputs


def _finished(tensors: dict[str, torch.Tensor], extras: dict[str, np.ndarray], invalid_rows: int, where: str,
              device: str | torch.device, dtype: torch.dtype) -> Splats:
    """The splats of filled fields, validated when :func:`_scatter` counted bad rows (the error names
    ``where``), on ``device`` as ``dtype``."""
    splats = Splats(**tensors, extras={name: torch.from_numpy(values) for name, values in extras.items()})
    if invalid_rows:
        try:
            splats.validate()
        except SplatValidationError as e:
            raise SplatFormatError(f"{where}: {e}") from None
    return splats if (torch.device(device), dtype) == (torch.device("cpu"), torch.float32) else splats.to(device, dtype)


_SCRATCH = threading.local()


def _scratch(nbytes: int) -> np.ndarray:
    """A reusable per-thread read buffer of at least ``nbytes`` (at most _WHOLE_READ_BYTES are kept).

    A fresh multi-MB buffer per load is a fresh mmap whose pages fault in on first write; on small scenes
    that costs as much as the whole de-interleave, so repeated loads reuse one buffer.
    """
    buf = getattr(_SCRATCH, "buffer", None)
    if buf is None or buf.size < nbytes:
        buf = _SCRATCH.buffer = np.empty(nbytes, dtype=np.uint8)
    return buf[:nbytes]


def _read_binary(f, offset: int, vertex: PlyElement, fill, extras: dict[str, np.ndarray], path: str) -> None:
    """Read the vertex records block by block, a helper thread reading the next block while ``fill`` runs.

    The ``extras`` columns are copied from the raw records in their own type (the table ``fill`` gets is
    float32, which would round large integers and doubles).
    """
    n, itemsize = vertex.count, vertex.itemsize
    whole = n * itemsize <= _WHOLE_READ_BYTES
    rows = n if whole else max(1, _BLOCK_BYTES // itemsize)
    n_blocks = -(-n // rows) if n else 0
    prefetch = not whole
    buffers = [_scratch(rows * itemsize)] if whole else [np.empty(rows * itemsize, np.uint8) for _ in range(2)]
    as_table = _table_maker(vertex)

    def read_block(index: int) -> np.ndarray:
        start = index * rows
        m = min(rows, n - start)
        block = buffers[index % len(buffers)][: m * itemsize]
        f.seek(offset + start * itemsize)
        if f.readinto(block) != len(block):
            raise SplatFormatError(f"{path}: truncated while reading vertex {start}")
        if extras:
            records = block.view(vertex.dtype)
            for name, values in extras.items():
                values[start : start + m] = records[name]
        return as_table(block, m)

    if not prefetch:
        for index in range(n_blocks):
            fill(read_block(index), index * rows)
        return
    with ThreadPoolExecutor(max_workers=1) as reader:
        pending = reader.submit(read_block, 0)
        for index in range(n_blocks):
            table = pending.result()
            if index + 1 < n_blocks:
                pending = reader.submit(read_block, index + 1)
            fill(table, index * rows)


def _extras_properties(splats: Splats) -> dict[str, np.ndarray]:
    """The PLY vertex properties of ``splats.extras``: name -> (N,) little-endian array, in file order."""
    props: dict[str, np.ndarray] = {}
    for name, col in splats.extras.items():
        values = col.detach().cpu()
        if values.dtype == torch.bool:
            values = values.to(torch.uint8)
        elif values.dtype in (torch.float16, torch.bfloat16):
            values = values.float()
        elif values.dtype in (torch.int64, torch.uint64):  # PLY has no 64-bit integers
            info = torch.iinfo(torch.int32)
            if values.numel() and (values.min() < info.min or values.max() > info.max):
                raise SplatValidationError(
                    f"extras[{name!r}] ({values.dtype}) has values outside the int32 range; PLY has no 64-bit integers"
                )
            values = values.to(torch.int32)
        array = values.numpy().reshape(len(values), -1)
        code = array.dtype.str[1:]
        if code not in _PLY_TYPE:
            raise SplatValidationError(f"extras[{name!r}] has dtype {col.dtype}, which no PLY type holds")
        if array.shape[1] == 0:
            raise SplatValidationError(f"extras[{name!r}] has shape {tuple(col.shape)}: no values to store")
        columns = [name] if values.ndim == 1 else [f"{name}_{j}" for j in range(array.shape[1])]
        for j, prop in enumerate(columns):
            if prop in _LAYOUT or prop in props:
                raise SplatValidationError(
                    f"extras[{name!r}] would be written as vertex property {prop!r}, which "
                    + ("graphdeco's layout uses" if prop in _LAYOUT else "another extras column uses")
                )
            props[prop] = array[:, j].astype("<" + code)
    return props


def _header_bytes(n: int, names: list[str], extras: dict[str, np.dtype]) -> bytes:
    return "".join(
        ["ply\n", "format binary_little_endian 1.0\n", f"element vertex {n}\n"]
        + [f"property float {name}\n" for name in names]
        + [f"property {_PLY_TYPE[dtype.str[1:]]} {name}\n" for name, dtype in extras.items()]
        + ["end_header\n"]
    ).encode("ascii")


def _record_blocks(s: Splats, extras: dict[str, np.ndarray]) -> Iterator[bytes]:
    """The binary vertex records of checked splats ``s`` in graphdeco's layout, in blocks of about 1 MB."""
    names = property_names(s.sh_degree)
    n = len(s)
    means, quats, log_scales = s.means.numpy(), s.quats.numpy(), s.log_scales.numpy()
    opacity, sh = s.opacity_logits.numpy(), s.sh.numpy()
    per_channel = sh.shape[1] - 1
    rest = 9 + 3 * per_channel
    # The record: the layout's floats as one sub-array (filled from ``buf`` in one assignment), then the
    # extras; the sub-array's name has a space, so no extras property can take it.
    record = np.dtype([("splat layout", "<f4", (len(names),))] + [(name, v.dtype) for name, v in extras.items()])
    rows = max(1, _BLOCK_BYTES // record.itemsize)
    buf = np.zeros((min(rows, max(n, 1)), len(names)), dtype="<f4")  # normals stay zero
    for start in range(0, n, rows):
        stop = min(start + rows, n)
        b = buf[: stop - start]
        b[:, 0:3] = means[start:stop]
        b[:, 6:9] = sh[start:stop, 0]
        for c in range(3):
            b[:, 9 + c * per_channel : 9 + (c + 1) * per_channel] = sh[start:stop, 1:, c]
        b[:, rest] = opacity[start:stop]
        b[:, rest + 1 : rest + 4] = log_scales[start:stop]
        b[:, rest + 4 : rest + 8] = quats[start:stop]
        if not extras:
            yield b.tobytes()
            continue
        rec = np.empty(stop - start, dtype=record)
        rec["splat layout"] = b
        for name, v in extras.items():
            rec[name] = v[start:stop]
        yield rec.tobytes()


def write(splats: Splats, path: str | os.PathLike, sh_degree: int | None = None) -> None:
    """Write ``splats`` in graphdeco-inria's PLY layout (float32, binary little-endian), atomically.

    The extras columns follow as further vertex properties, in their own types (see the module docstring);
    readers that go by property name ignore them, and :func:`read` brings them back as extras.

    Args:
        splats: the splats; any device or floating dtype (stored as float32).
        path: destination; replaced only once the whole file is written.
        sh_degree: SH degree to store (truncating or zero-padding); default the splats' own degree.

    Raises:
        SplatValidationError: the splats hold NaN, Inf outside opacity, or zero-length quaternions, or an
            extras column cannot be stored (dtype without a PLY type, 64-bit integers beyond int32, a
            property name that the layout or another column takes); checked before anything is written.
    """
    s = checked_for_writing(splats, sh_degree)
    extras = _extras_properties(s)
    header = _header_bytes(len(s), property_names(s.sh_degree), {k: v.dtype for k, v in extras.items()})
    with atomic_write(path) as f:
        f.write(header)
        for block in _record_blocks(s, extras):
            f.write(block)


class ChunkWriter(ChunkedWriter):
    """Write a PLY file a chunk of splats at a time, in bounded memory (the streaming twin of :func:`write`).

    The file is the one :func:`write` makes of the concatenated chunks, byte for byte. The header needs the
    splat count, so it is given up front; the SH degree (unless given) and the extras columns (names and
    types) come from the first chunk, and every later chunk must match them. The target appears only when
    :meth:`close` finds exactly ``count`` splats written; an exception inside ``with`` leaves no file behind.

    Example::

        with ChunkWriter("out.ply", count) as out:
            for chunk in iter_chunks("in.ply", 1 << 20):
                out.append(chunk)
    """

    _extras_layout: tuple[tuple[str, str], ...] | None = None

    def _write(self, s: Splats) -> None:
        extras = _extras_properties(s)
        layout = tuple((k, v.dtype.str) for k, v in extras.items())
        if self._extras_layout is None:
            self._extras_layout = layout
            self._file.write(_header_bytes(self.count, property_names(s.sh_degree),
                                           {k: v.dtype for k, v in extras.items()}))
        elif layout != self._extras_layout:
            raise SplatValidationError(f"{self.path}: a chunk with extras {[k for k, _ in layout]} after chunks "
                                       f"with extras {[k for k, _ in self._extras_layout]}")
        for block in _record_blocks(s, extras):
            self._file.write(block)

    def _finish(self) -> None:
        if self._extras_layout is None:  # no chunk at all (count 0)
            self._file.write(_header_bytes(0, property_names(self.sh_degree or 0), {}))


def iter_chunks(path: str | os.PathLike, n: int = 1 << 20, device: str | torch.device = "cpu",
                dtype: torch.dtype = torch.float32, start: int = 0, stop: int | None = None) -> Iterator[Splats]:
    """Read a PLY file ``n`` splats at a time, in file order, holding one chunk in memory.

    Each chunk is what ``read(path)[i : i + n]`` would be (same values, same extras columns), checked as
    :func:`read` checks the whole file; the header and the file size are checked before the first chunk.
    ``start`` / ``stop`` read only splats ``start .. stop - 1`` (binary files seek straight to them).

    Raises:
        SplatFormatError: as :func:`read`, raised at the chunk where a problem shows.
    """
    if n < 1:
        raise ValueError(f"chunk size must be >= 1, got {n}")
    path = os.fspath(path)
    with open(path, "rb") as f:
        header, vertex, offset = _open_vertex(f, path)
        first, end = check_range(start, stop, vertex.count)
        degree, columns, extra_names, dropped = _source_columns(vertex, path)
        if dropped:
            warnings.warn(f"{path}: vertex properties {', '.join(dropped)} dropped: not usable as Splats.extras "
                          "names (identifiers other than the Splats fields)", stacklevel=2)
        k = num_sh_coeffs(degree)
        kinds = {p.name: p.dtype.newbyteorder("=") for p in vertex.properties if p.name in extra_names}
        if header.is_binary:
            as_table = _table_maker(vertex)
            buffer = np.empty(min(n, max(end - first, 1)) * vertex.itemsize, np.uint8)
        else:
            lines = itertools.islice(_ascii_vertex_lines(f, header, vertex), first, None)
        for start in range(first, end, n):
            m = min(n, end - start)
            extras: dict[str, np.ndarray] = {}
            if header.is_binary:
                block = buffer[: m * vertex.itemsize]
                f.seek(offset + start * vertex.itemsize)
                if f.readinto(block) != len(block):
                    raise SplatFormatError(f"{path}: truncated while reading vertex {start}")
                records = block.view(vertex.dtype)
                extras = {name: records[name].astype(kind) for name, kind in kinds.items()}
                table = as_table(block, m)
            else:
                table = _ascii_table(list(itertools.islice(lines, m)), m, vertex, path)
                extras = {name: table[:, vertex.property_names.index(name)].astype(kind)
                          for name, kind in kinds.items()}
                with np.errstate(over="ignore"):
                    table = table.astype(np.float32)
            tensors, outputs = _empty_fields(m, k)
            invalid = _scatter(table, 0, columns[0], columns[1], columns[2], int(columns[3][0]), columns[4], *outputs)
            yield _finished(tensors, extras, invalid, f"{path}: splats {start}..{start + m - 1}", device, dtype)


def read_extra(path: str | os.PathLike, names: Sequence[str] | None = None) -> dict[str, np.ndarray]:
    """Vertex properties of a PLY file other than graphdeco's layout, without reading the splats.

    :func:`read` returns the same columns as ``Splats.extras``; this reads them from any PLY vertex element
    (the splat properties need not be there or be valid) and can pick some by name.

    Args:
        path: a PLY file (binary or ASCII).
        names: the properties wanted; default every property that is not a graphdeco splat property.

    Returns:
        name -> (N,) array in the file's type (native byte order).

    Raises:
        SplatFormatError: not a readable PLY file, no vertex element, or a requested property is missing.
    """
    path = os.fspath(path)
    with open(path, "rb") as f:
        header, vertex, offset = _open_vertex(f, path)
        present = vertex.property_names
        wanted = list(names) if names is not None else [p for p in present if p not in _LAYOUT]
        missing = [p for p in wanted if p not in present]
        if missing:
            raise SplatFormatError(f"{path}: no vertex properties {', '.join(map(repr, missing))}")
        if header.is_binary:
            f.seek(offset)
            records = np.frombuffer(f.read(vertex.count * vertex.itemsize), dtype=vertex.dtype, count=vertex.count)
            return {p: records[p].astype(records[p].dtype.newbyteorder("=")) for p in wanted}
        table = _read_ascii(f, header, vertex, path)
        index = {p: i for i, p in enumerate(present)}
        kinds = {p.name: p.dtype for p in vertex.properties}
        return {p: table[:, index[p]].astype(kinds[p].newbyteorder("=")) for p in wanted}


__all__ = ["ChunkWriter", "iter_chunks", "property_names", "read", "read_extra", "write"]
