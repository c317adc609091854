"""graphdeco-inria Gaussian-splatting PLY: one ``vertex`` element with position, SH, opacity, scale, rotation.

Reading goes by property name, so other writers' orders (splat-transform: ``x y z rot_* scale_* opacity
f_dc_*``, no normals), extra properties (SuperSplat's ``transform``) and other numeric types (``double``,
integers) load too; ASCII, binary little- and big-endian bodies are read. The SH degree (0-3) follows from the
number of ``f_rest_*`` properties, which are channel-major: the first K-1 are red, then green, then blue.
``opacity`` is a logit, ``scale_*`` natural logs, ``rot_0..3`` the quaternion (w, x, y, z).

Writing produces exactly the layout of graphdeco-inria's ``save_ply`` (float32, binary little-endian,
``x y z nx ny nz f_dc_* f_rest_* opacity scale_* rot_*``, zero normals), so write -> read -> write is
byte-identical. An opacity of exactly 1 (logit +inf) is written as the float ``inf``.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor

import numba
import numpy as np
import torch
from numpy.lib.recfunctions import structured_to_unstructured

from .._atomic import atomic_write
from ..errors import SplatFormatError, SplatValidationError
from ..sh import num_sh_coeffs
from ..splats import Splats
from ._plyheader import PlyElement, PlyHeader, read_header
from ._writing import checked_for_writing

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


# Column maps by property-name tuple: files from one writer share a layout, so a load skips rebuilding it.
_COLUMNS_CACHE: dict[tuple[str, ...], tuple[int, tuple[np.ndarray, ...]]] = {}


def _source_columns(vertex: PlyElement, path: str) -> tuple[int, tuple[np.ndarray, ...]]:
    """SH degree and, per output field (means, quats, log_scales, opacity_logits, sh), the vertex property
    index of each of its (flattened) columns."""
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
    result = _COLUMNS_CACHE[names] = (degree, tuple(np.asarray(c, dtype=np.int64) for c in columns))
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


def _read_ascii(f, header: PlyHeader, vertex: PlyElement, path: str) -> np.ndarray:
    """(N, P) float64 table of the vertex records of an ASCII body (one record per line)."""
    before = 0
    for e in header.elements:
        if e is vertex:
            break
        before += e.count
    lines = f.read().decode("latin-1").splitlines()
    if len(lines) < before + vertex.count:
        raise SplatFormatError(
            f"{path}: truncated: the header promises {before + vertex.count} records before the end of the vertex "
            f"element but the body has {len(lines)} lines"
        )
    n_props = len(vertex.properties)
    if vertex.count == 0:
        return np.empty((0, n_props))
    try:
        table = np.loadtxt(lines[before : before + vertex.count], dtype=np.float64, comments=None, ndmin=2)
    except ValueError as e:
        raise SplatFormatError(f"{path}: malformed ASCII vertex data: {e}") from None
    if table.shape != (vertex.count, n_props):
        raise SplatFormatError(f"{path}: ASCII vertex records have {table.shape[1]} values, expected {n_props}")
    return table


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

    Args:
        path: the file.
        device, dtype: of the returned tensors (values are read as float32 first).

    Raises:
        SplatFormatError: not a PLY file, malformed or unsupported header, missing properties, an
            f_rest count that is not 0/9/24/45, a truncated body, or invalid values (NaN anywhere, Inf
            outside opacity, zero-length quaternions).
    """
    path = os.fspath(path)
    with open(path, "rb") as f:
        header, vertex, offset = _open_vertex(f, path)
        degree, columns = _source_columns(vertex, path)
        n = vertex.count
        if not header.is_binary:
            table = _read_ascii(f, header, vertex, path)

        k = num_sh_coeffs(degree)
        tensors = {
            "means": torch.empty(n, 3), "quats": torch.empty(n, 4), "log_scales": torch.empty(n, 3),
            "opacity_logits": torch.empty(n), "sh": torch.empty(n, k, 3),
        }
        # numpy views sharing memory with the tensors: filling them fills the result without copies.
        outputs = [t.numpy() for t in tensors.values()]
        outputs[-1] = outputs[-1].reshape(n, 3 * k)
        cols = columns
        invalid_rows = 0

        def fill(block_table: np.ndarray, start: int) -> None:
            nonlocal invalid_rows
            invalid_rows += _scatter(block_table, start, cols[0], cols[1], cols[2], int(cols[3][0]), cols[4], *outputs)

        if header.is_binary:
            _read_binary(f, offset, vertex, fill, path)
        else:
            with np.errstate(over="ignore"):
                table = table.astype(np.float32)
            fill(table, 0)

    splats = Splats(**tensors)
    if invalid_rows:
        try:
            splats.validate()
        except SplatValidationError as e:
            raise SplatFormatError(f"{path}: {e}") from None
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


def _read_binary(f, offset: int, vertex: PlyElement, fill, path: str) -> None:
    """Read the vertex records block by block, a helper thread reading the next block while ``fill`` runs."""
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


def _extra_columns(extra: Mapping[str, np.ndarray | torch.Tensor] | None, n: int,
                   taken: list[str]) -> dict[str, np.ndarray]:
    """Validated extra vertex properties: (N,) arrays as little-endian float32 or int32."""
    columns: dict[str, np.ndarray] = {}
    for name, values in (extra or {}).items():
        if not name.isidentifier() or name in taken:
            raise ValueError(f"extra property name {name!r} must be an identifier not among the splat properties")
        v = np.asarray(values.detach().cpu() if isinstance(values, torch.Tensor) else values)
        if v.shape != (n,):
            raise ValueError(f"extra property {name!r} needs shape ({n},), got {v.shape}")
        if v.dtype.kind in "biu":
            if v.size and (v.min() < np.iinfo(np.int32).min or v.max() > np.iinfo(np.int32).max):
                raise ValueError(f"extra property {name!r} has values outside the int32 range")
            columns[name] = v.astype("<i4")
        elif v.dtype.kind == "f":
            columns[name] = v.astype("<f4")
        else:
            raise ValueError(f"extra property {name!r} must be numeric, got dtype {v.dtype}")
    return columns


def write(splats: Splats, path: str | os.PathLike, sh_degree: int | None = None,
          extra: Mapping[str, np.ndarray | torch.Tensor] | None = None) -> None:
    """Write ``splats`` in graphdeco-inria's PLY layout (float32, binary little-endian), atomically.

    Args:
        splats: the splats; any device or floating dtype (stored as float32).
        path: destination; replaced only once the whole file is written.
        sh_degree: SH degree to store (truncating or zero-padding); default the splats' own degree.
        extra: per-splat properties appended after graphdeco's (name -> (N,) array; integers are stored
            as ``int``, floats as ``float``), e.g. cluster labels; read them back with :func:`read_extra`.
            Readers that go by property name ignore them.

    Raises:
        SplatValidationError: the splats hold NaN, Inf outside opacity, or zero-length quaternions
            (checked before anything is written).
        ValueError: an extra property with a bad name, shape or type.
    """
    s = checked_for_writing(splats, sh_degree)
    names = property_names(s.sh_degree)
    n = len(s)
    extras = _extra_columns(extra, n, names)
    ply_type = {"<i4": "int", "<f4": "float"}
    header = "".join(
        ["ply\n", "format binary_little_endian 1.0\n", f"element vertex {n}\n"]
        + [f"property float {name}\n" for name in names]
        + [f"property {ply_type[v.dtype.str]} {name}\n" for name, v in extras.items()]
        + ["end_header\n"]
    ).encode("ascii")

    means, quats, log_scales = s.means.numpy(), s.quats.numpy(), s.log_scales.numpy()
    opacity, sh = s.opacity_logits.numpy(), s.sh.numpy()
    per_channel = sh.shape[1] - 1
    rest = 9 + 3 * per_channel
    rows = max(1, _BLOCK_BYTES // (4 * (len(names) + len(extras))))
    buf = np.zeros((min(rows, max(n, 1)), len(names)), dtype="<f4")  # normals stay zero
    record = np.dtype([(name, "<f4") for name in names] + [(name, v.dtype) for name, v in extras.items()])
    with atomic_write(path) as f:
        f.write(header)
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
                f.write(b)
                continue
            rec = np.empty(stop - start, dtype=record)
            for i, name in enumerate(names):
                rec[name] = b[:, i]
            for name, v in extras.items():
                rec[name] = v[start:stop]
            f.write(rec.tobytes())


def read_extra(path: str | os.PathLike, names: Sequence[str] | None = None) -> dict[str, np.ndarray]:
    """Vertex properties of a PLY file other than the splat's own (e.g. labels written with ``extra``).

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
        own = set(property_names(3))
        wanted = list(names) if names is not None else [p for p in present if p not in own]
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


__all__ = ["property_names", "read", "read_extra", "write"]
