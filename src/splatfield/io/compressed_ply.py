"""SuperSplat / PlayCanvas "compressed PLY": splats quantised in chunks of 256.

Layout (as written by @playcanvas/splat-transform's ``write-compressed-ply.ts`` and read by its
``read-ply.ts``), binary little-endian:

* ``chunk`` element, one record per 256 splats, float32 ``min_x min_y min_z max_x max_y max_z``,
  ``min_scale_x..z max_scale_x..z`` (log-scales) and, in files newer than SuperSplat's first version,
  ``min_r min_g min_b max_r max_g max_b`` (colour ranges). Older files have only the first 12 floats; their
  colours are stored directly in [0, 1].
* ``vertex`` element, 4 uint32 per splat:
  ``packed_position`` 11-10-11 bits (x in the top bits) within the chunk's box;
  ``packed_rotation`` 2 bits (top) naming the largest component of the unit quaternion (w, x, y, z), made
  positive, then the other three in order, 10 bits each, as ``v * sqrt(2)/2 + 0.5``;
  ``packed_scale`` 11-10-11 within the chunk's log-scale range;
  ``packed_color`` 8-8-8-8, r in the top byte: colour ``f_dc * C0 + 0.5`` within the chunk's range, then
  alpha = sigmoid(opacity).
* optional ``sh`` element: uchar ``f_rest_0..`` in graphdeco's channel-major order, byte
  ``trunc((sh / 8 + 0.5) * 256)``; decoded as ``((b + 0.5) / 256 - 0.5) * 8`` except that 0 and 255 decode to
  the range ends -4 and 4.

Alpha 255 decodes to opacity exactly 1 (logit +inf) and alpha 0 to opacity 0 (logit -inf).

Writing sorts the splats into Morton (Z-curve) order of their positions before chunking, as splat-transform
does: chunks then cover small boxes, which is what makes the quantisation accurate. The file's order therefore
differs from the input's; pass ``morton=False`` to keep the input order (larger boxes, coarser positions).
"""

from __future__ import annotations

import functools
import os
from collections.abc import Iterator

import numpy as np
import torch

from .._atomic import atomic_write
from ..errors import SplatFormatError
from ..geometry import from_smallest_three, smallest_three
from ..morton import morton_order
from ..sh import C0, num_sh_coeffs
from ..splats import Splats
from ._plyheader import PlyHeader, read_header
from ._writing import SUB_BLOCK, ChunkedWriter, check_range, checked_for_writing, in_blocks, warn_extras_dropped

CHUNK_SIZE = 256

_POSITION_BOUNDS = ("min_x", "min_y", "min_z", "max_x", "max_y", "max_z")
_SCALE_BOUNDS = ("min_scale_x", "min_scale_y", "min_scale_z", "max_scale_x", "max_scale_y", "max_scale_z")
_COLOR_BOUNDS = ("min_r", "min_g", "min_b", "max_r", "max_g", "max_b")
CHUNK_PROPERTIES = _POSITION_BOUNDS + _SCALE_BOUNDS + _COLOR_BOUNDS
VERTEX_PROPERTIES = ("packed_position", "packed_rotation", "packed_scale", "packed_color")

# f_rest count per colour channel -> SH degree, for the optional sh element
_DEGREE_OF_REST_COUNT = {9: 1, 24: 2, 45: 3}

# splat-transform clamps the log-scale ranges: trained scenes sometimes hold log-scales of -inf.
_SCALE_LIMIT = 20.0
# Ranges narrower than this are stored as a single value (every splat quantises to the minimum).
_MIN_RANGE = 1e-5
_ROT_NORM = np.sqrt(2.0) * 0.5


# ---------------------------------------------------------------------------------------------- reading
def _unorm(bits_value: np.ndarray, shift: int, bits: int) -> np.ndarray:
    """The ``bits``-bit field at ``shift`` of uint32 words as a float in [0, 1]."""
    top = (1 << bits) - 1
    return ((bits_value >> np.uint32(shift)) & np.uint32(top)).astype(np.float64) / top


def _lerp(lo: np.ndarray, hi: np.ndarray, t: np.ndarray) -> np.ndarray:
    # the reader's formula, lo*(1-t) + hi*t, so that decoded values agree with splat-transform to the bit
    return lo * (1.0 - t) + hi * t


def _decode_unorm3(words: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """11-10-11 packed words (N,) -> (N, 3) values within per-splat ranges lo, hi (N, 3)."""
    t = np.stack([_unorm(words, 21, 11), _unorm(words, 11, 10), _unorm(words, 0, 11)], axis=-1)
    return _lerp(lo, hi, t)


def _decode_rotation(words: np.ndarray) -> np.ndarray:
    """Smallest-three packed words (N,) -> (N, 4) unit quaternions (w, x, y, z)."""
    rest = np.stack([(_unorm(words, s, 10) - 0.5) / _ROT_NORM for s in (20, 10, 0)], axis=-1)
    return from_smallest_three((words >> np.uint32(30)).astype(np.int64), rest)


def _alpha_to_logit(alpha: np.ndarray) -> np.ndarray:
    """Logit of alpha in [0, 1]; exactly 0 and 1 give -inf and +inf."""
    with np.errstate(divide="ignore"):
        return np.log(alpha) - np.log1p(-alpha)


def _check_element(header: PlyHeader, name: str, path: str, required: tuple[str, ...]) -> np.dtype:
    element = header.element(name)
    if element is None:
        raise SplatFormatError(f"{path}: compressed PLY has no {name!r} element")
    missing = [p for p in required if p not in element.property_names]
    if missing:
        raise SplatFormatError(f"{path}: the {name!r} element lacks {', '.join(missing)}")
    return element.dtype


def _element_records(data: bytes, header: PlyHeader, name: str, path: str) -> np.ndarray:
    element = header.element(name)
    offset = header.data_offset(name)
    size = element.count * element.itemsize
    if offset + size > len(data):
        raise SplatFormatError(
            f"{path}: truncated: the {name!r} element needs {size} bytes at offset {offset}, "
            f"the file has {len(data)} bytes"
        )
    return np.frombuffer(data, dtype=element.dtype, count=element.count, offset=offset)


def _checked_header(path: str) -> PlyHeader:
    header = read_header(path)
    if header.format != "binary_little_endian":
        raise SplatFormatError(f"{path}: compressed PLY must be binary_little_endian, not {header.format}")
    _check_element(header, "chunk", path, _POSITION_BOUNDS + _SCALE_BOUNDS)
    _check_element(header, "vertex", path, VERTEX_PROPERTIES)
    return header


def _check_chunk_count(num_chunks: int, n: int, path: str) -> None:
    if num_chunks < -(-n // CHUNK_SIZE):
        raise SplatFormatError(
            f"{path}: {n} splats need {-(-n // CHUNK_SIZE)} chunks of {CHUNK_SIZE}, the file has {num_chunks}"
        )


def _check_sh_element(element, n: int, path: str) -> None:
    rest = [p for p in element.property_names if p.startswith("f_rest_")]
    if len(rest) not in _DEGREE_OF_REST_COUNT:
        raise SplatFormatError(f"{path}: the 'sh' element has {len(rest)} f_rest properties, expected 9, 24 or 45")
    if element.count != n:
        raise SplatFormatError(f"{path}: the 'sh' element has {element.count} records for {n} splats")
    missing = [f"f_rest_{i}" for i in range(len(rest)) if f"f_rest_{i}" not in rest]
    if missing:
        raise SplatFormatError(f"{path}: the 'sh' element lacks {', '.join(missing)}")


def read(path: str | os.PathLike, device: str | torch.device = "cpu", dtype: torch.dtype = torch.float32) -> Splats:
    """Read a compressed PLY file.

    Args:
        path: the file.
        device, dtype: of the returned tensors.

    Raises:
        SplatFormatError: not a binary little-endian PLY, missing elements or properties, too few chunks for
            the splat count, an ``sh`` element of the wrong size, or a truncated body.
    """
    path = os.fspath(path)
    header = _checked_header(path)
    with open(path, "rb") as f:
        data = f.read()
    chunks = _element_records(data, header, "chunk", path)
    vertices = _element_records(data, header, "vertex", path)
    _check_chunk_count(len(chunks), len(vertices), path)
    sh = header.element("sh")
    if sh is not None:
        _check_sh_element(sh, len(vertices), path)
    return _decode(chunks, vertices, _element_records(data, header, "sh", path) if sh is not None else None,
                   device, dtype)


def _decode(chunks: np.ndarray, vertices: np.ndarray, sh_records: np.ndarray | None,
            device: str | torch.device, dtype: torch.dtype) -> Splats:
    """Splats from chunk records, the vertex records they cover (from the first chunk's first splat) and the
    matching ``sh`` records (or None)."""
    n = len(vertices)

    def bounds(names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
        b = np.stack([chunks[p].astype(np.float64) for p in names], axis=-1)[np.arange(n) // CHUNK_SIZE]
        return b[:, :3], b[:, 3:]

    def word(name: str) -> np.ndarray:
        return vertices[name].astype(np.uint32)

    means = _decode_unorm3(word("packed_position"), *bounds(_POSITION_BOUNDS))
    log_scales = _decode_unorm3(word("packed_scale"), *bounds(_SCALE_BOUNDS))
    quats = _decode_rotation(word("packed_rotation"))

    color_words = word("packed_color")
    rgb = np.stack([_unorm(color_words, s, 8) for s in (24, 16, 8)], axis=-1)
    if all(p in chunks.dtype.names for p in _COLOR_BOUNDS):
        rgb = _lerp(*bounds(_COLOR_BOUNDS), rgb)
    opacity_logits = _alpha_to_logit(_unorm(color_words, 0, 8))

    sh = _decode_sh(sh_records, n)
    sh[:, 0] = (rgb - 0.5) / C0
    return Splats.from_numpy(means=means, quats=quats, log_scales=log_scales, opacity_logits=opacity_logits, sh=sh,
                             device=device, dtype=dtype)


def _decode_rows(chunks: np.ndarray, vertices: np.ndarray, sh_records: np.ndarray | None,
                 device: str | torch.device, dtype: torch.dtype, start: int, stop: int) -> Splats:
    """:func:`_decode` of rows ``start..stop`` (``start`` a multiple of 256) of a run of records."""
    return _decode(chunks[start // CHUNK_SIZE : -(-stop // CHUNK_SIZE)], vertices[start:stop],
                   None if sh_records is None else sh_records[start:stop], device, dtype)


def _decode_sh(records: np.ndarray | None, n: int) -> np.ndarray:
    """(N, K, 3) SH with the DC left zero, from checked ``sh`` element records (None: degree 0)."""
    if records is None:
        return np.zeros((n, 1, 3))
    num_rest = sum(p.startswith("f_rest_") for p in records.dtype.names)
    b = np.stack([records[f"f_rest_{i}"].astype(np.float64) for i in range(num_rest)], axis=-1)
    unit = np.where(b == 0, 0.0, np.where(b == 255, 1.0, (b + 0.5) / 256))
    per_channel = num_rest // 3
    sh = np.zeros((n, per_channel + 1, 3))
    # channel-major in the file: all red coefficients, then green, then blue
    sh[:, 1:] = ((unit - 0.5) * 8).reshape(n, 3, per_channel).transpose(0, 2, 1)
    return sh


# ---------------------------------------------------------------------------------------------- writing
def _normalize(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """x mapped to [0, 1] within [lo, hi], with the writer's rules for values at or past the ends."""
    rng = hi - lo
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (x - lo) / rng
    t = np.where(rng < _MIN_RANGE, 0.0, t)
    t = np.where(x >= hi, 1.0, t)
    return np.where(x <= lo, 0.0, t)


def _pack_unorm(t: np.ndarray, bits: int) -> np.ndarray:
    top = (1 << bits) - 1
    return np.clip(np.floor(t * top + 0.5), 0, top).astype(np.uint32)


def _pack_111011(t: np.ndarray) -> np.ndarray:
    """(..., 3) values in [0, 1] -> 11-10-11 uint32 words."""
    return (
        (_pack_unorm(t[..., 0], 11) << np.uint32(21))
        | (_pack_unorm(t[..., 1], 10) << np.uint32(11))
        | _pack_unorm(t[..., 2], 11)
    )


def _pack_rotation(quats: np.ndarray) -> np.ndarray:
    """(N, 4) quaternions (w, x, y, z) -> smallest-three uint32 words (a zero quaternion stores the identity)."""
    largest, rest = smallest_three(quats)
    words = largest.astype(np.uint32)
    for k in range(3):
        words = (words << np.uint32(10)) | _pack_unorm(rest[:, k] * _ROT_NORM + 0.5, 10)
    return words


def _chunk_bounds(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-chunk min and max of (C, 256, 3) values -> (C, 1, 3) each."""
    return values.min(1, keepdims=True), values.max(1, keepdims=True)


def _header_text(num_splats: int, num_rest: int) -> bytes:
    lines = [
        "ply",
        "format binary_little_endian 1.0",
        "comment Generated by splatfield",
        f"element chunk {-(-num_splats // CHUNK_SIZE)}",
        *(f"property float {p}" for p in CHUNK_PROPERTIES),
        f"element vertex {num_splats}",
        *(f"property uint {p}" for p in VERTEX_PROPERTIES),
    ]
    if num_rest:
        lines += [f"element sh {num_splats}", *(f"property uchar f_rest_{i}" for i in range(num_rest))]
    return ("\n".join(lines) + "\nend_header\n").encode("ascii")


def _pack(s: Splats, morton: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Chunk records (C, 18) float32, vertex words (N, 4) uint32 and SH bytes (N, R) of checked splats."""
    arrays = {k: v.astype(np.float64) for k, v in s.numpy().items()}
    n = len(s)
    order = morton_order(arrays["means"]) if morton else np.arange(n)
    num_chunks = -(-n // CHUNK_SIZE)
    # the last chunk is filled up with copies of the last splat, which leaves its bounds unchanged
    padded = np.concatenate([order, np.full(num_chunks * CHUNK_SIZE - n, order[-1] if n else 0)])

    def chunked(name: str) -> np.ndarray:
        v = arrays[name][padded]
        return v.reshape(num_chunks, CHUNK_SIZE, *v.shape[1:])

    positions = chunked("means")
    pos_lo, pos_hi = _chunk_bounds(positions)
    log_scales = chunked("log_scales")
    scale_lo, scale_hi = (np.clip(b, -_SCALE_LIMIT, _SCALE_LIMIT) for b in _chunk_bounds(log_scales))
    # colours are rounded to float32 before their bounds are taken, as in splat-transform's Float32Array
    colors = (chunked("sh")[:, :, 0] * C0 + 0.5).astype(np.float32).astype(np.float64)
    color_lo, color_hi = _chunk_bounds(colors)
    with np.errstate(over="ignore"):
        alpha = 1.0 / (1.0 + np.exp(-chunked("opacity_logits")))

    color_t = _normalize(colors, color_lo, color_hi)
    vertex = np.stack(
        [
            _pack_111011(_normalize(positions, pos_lo, pos_hi)),
            _pack_rotation(chunked("quats").reshape(-1, 4)).reshape(num_chunks, CHUNK_SIZE),
            _pack_111011(_normalize(log_scales, scale_lo, scale_hi)),
            (_pack_unorm(color_t[..., 0], 8) << np.uint32(24))
            | (_pack_unorm(color_t[..., 1], 8) << np.uint32(16))
            | (_pack_unorm(color_t[..., 2], 8) << np.uint32(8))
            | _pack_unorm(alpha, 8),
        ],
        axis=-1,
    ).reshape(-1, 4)[:n]
    chunk_data = np.concatenate(
        [pos_lo, pos_hi, scale_lo, scale_hi, color_lo, color_hi], axis=-1
    ).reshape(num_chunks, len(CHUNK_PROPERTIES))

    per_channel = num_sh_coeffs(s.sh_degree) - 1
    sh_rest = arrays["sh"][order, 1:].transpose(0, 2, 1).reshape(n, 3 * per_channel)
    sh_bytes = np.clip(np.trunc((sh_rest / 8 + 0.5) * 256), 0, 255).astype(np.uint8)
    return chunk_data.astype("<f4"), vertex.astype("<u4"), sh_bytes


def write(splats: Splats, path: str | os.PathLike, morton: bool = True) -> None:
    """Write ``splats`` as a compressed PLY file (atomically), packed exactly as splat-transform packs them.

    Args:
        splats: the splats; values are taken as float32, as splat-transform holds them.
        path: the target file.
        morton: sort the splats into Morton order first (the default, as splat-transform does; the file's
            order then differs from ``splats``). With False the input order is kept, at the cost of larger
            chunk boxes and so coarser positions.

    Raises:
        SplatValidationError: the splats hold NaN, Inf outside opacity, or zero-length quaternions
            (checked before anything is written).
    """
    s = checked_for_writing(splats)
    warn_extras_dropped(s, path, "compressed PLY")
    chunk_data, vertex, sh_bytes = _pack(s, morton)
    with atomic_write(path) as f:
        f.write(_header_text(len(s), sh_bytes.shape[1]))
        f.write(chunk_data.tobytes())
        f.write(vertex.tobytes())
        f.write(sh_bytes.tobytes())


class ChunkWriter(ChunkedWriter):
    """Write a compressed PLY file a chunk of splats at a time (the streaming twin of :func:`write`).

    The file's three elements (chunk bounds, vertex words, SH bytes) have sizes fixed by the count and SH
    degree, so each appended chunk is written straight into its place in all three. Every chunk but the last
    must hold a multiple of 256 splats. With ``morton`` (the default) each appended chunk is sorted into
    Morton order on its own: appending the whole scene at once gives :func:`write`'s file, and smaller chunks
    of a spatially shuffled scene give larger boxes (coarser positions) than one global sort.
    """

    def __init__(self, path: str | os.PathLike, count: int, sh_degree: int, morton: bool = True) -> None:
        if not 0 <= sh_degree <= 3:
            raise ValueError(f"SH degree must be 0..3, got {sh_degree}")
        super().__init__(path, count, sh_degree)
        self.morton = morton
        num_rest = 3 * (num_sh_coeffs(sh_degree) - 1)
        header = _header_text(count, num_rest)
        self._file.write(header)
        chunks_at = len(header)
        vertices_at = chunks_at + -(-count // CHUNK_SIZE) * len(CHUNK_PROPERTIES) * 4
        self._offsets = [chunks_at, vertices_at, vertices_at + count * len(VERTEX_PROPERTIES) * 4]
        self._file.truncate(self._offsets[2] + count * num_rest)

    def _write(self, s: Splats) -> None:
        if self.written % CHUNK_SIZE:
            raise ValueError(f"{self.path}: only the last chunk may hold a number of splats that is not a "
                             f"multiple of {CHUNK_SIZE}")
        if self.written == 0:
            warn_extras_dropped(s, self.path, "compressed PLY")
        if self.morton:  # sorted whole, packed in blocks of whole 256-splat chunks: the same bytes
            s = s[torch.from_numpy(morton_order(s.means.numpy().astype(np.float64)))]
        for start in range(0, len(s), SUB_BLOCK):
            for i, part in enumerate(_pack(s[start : start + SUB_BLOCK], morton=False)):
                data = part.tobytes()
                self._file.seek(self._offsets[i])
                self._file.write(data)
                self._offsets[i] += len(data)


def iter_chunks(path: str | os.PathLike, n: int = 1 << 20, device: str | torch.device = "cpu",
                dtype: torch.dtype = torch.float32, start: int = 0, stop: int | None = None) -> Iterator[Splats]:
    """Read a compressed PLY file about ``n`` splats at a time (``n`` rounded up to whole 256-splat chunks),
    in file order: each chunk is the matching rows of :func:`read`'s result. ``start`` / ``stop`` read only
    splats ``start .. stop - 1``.

    Raises:
        SplatFormatError: as :func:`read`, raised before the first chunk.
    """
    if n < 1:
        raise ValueError(f"chunk size must be >= 1, got {n}")
    path = os.fspath(path)
    header = _checked_header(path)
    rows = -(-n // CHUNK_SIZE) * CHUNK_SIZE
    vertex = header.element("vertex")
    count = vertex.count
    sh = header.element("sh")
    with open(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        for name in ("chunk", "vertex", "sh"):
            element = header.element(name)
            if element is not None and header.data_offset(name) + element.count * element.itemsize > size:
                raise SplatFormatError(f"{path}: truncated: the {name!r} element runs past the end of the file")
        _check_chunk_count(header.element("chunk").count, count, path)
        if sh is not None:
            _check_sh_element(sh, count, path)

        def records(name: str, start: int, m: int) -> np.ndarray:
            element = header.element(name)
            f.seek(header.data_offset(name) + start * element.itemsize)
            return np.frombuffer(f.read(m * element.itemsize), dtype=element.dtype, count=m)

        first, end = check_range(start, stop, count)
        aligned = first - first % CHUNK_SIZE  # reading starts at a chunk's first splat
        for begin in range(aligned, end, rows):
            m = min(rows, end - begin)
            chunks = records("chunk", begin // CHUNK_SIZE, -(-m // CHUNK_SIZE))
            vertices = records("vertex", begin, m)
            sh_records = records("sh", begin, m) if sh is not None else None
            splats = in_blocks(m, functools.partial(_decode_rows, chunks, vertices, sh_records, device, dtype))
            yield splats[first - begin :] if begin < first else splats


__all__ = ["CHUNK_SIZE", "ChunkWriter", "iter_chunks", "read", "write"]
