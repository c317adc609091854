"""Niantic SPZ (nianticlabs/spz ``load-spz.cc``): versions 1-4 read, 2-4 written.

Version 4 (``NGSP`` header, 32 bytes little-endian: magic 0x5053474e, version, numPoints uint32, shDegree,
fractionalBits, flags (0x1 antialiased, 0x2 extensions), numStreams uint8, tocByteOffset uint32, 12 reserved
bytes; then optional extension records up to tocByteOffset; a table of contents of numStreams pairs of
uint64 (compressed size, uncompressed size); then the zstd-compressed streams back to back). Versions 1-3: the
whole file is gzip-compressed, holding a 16-byte header (the first 16 bytes of the v4 one) and the streams
uncompressed. In both, the streams are, per splat:

* positions: 3 x 24-bit signed fixed point with ``fractionalBits`` fraction bits (v1: 3 x float16);
* alphas: ``round(sigmoid(opacity) * 255)``;
* colours: ``round(f_dc * 0.15 * 255 + 127.5)``;
* scales: ``round((log s + 10) * 16)``;
* rotations, quaternion stored as (x, y, z, w): v1-2 three bytes ``round(127.5 * (xyz * sign(w)) + 127.5)``
  with w >= 0 derived; v3+ four bytes "smallest three": 2 bits (top) index of the largest component, then for
  the others in order a sign bit and 9 bits of ``|c| / sqrt(1/2)``, the largest made positive;
* SH (degree > 0): per coefficient then channel, ``round(x * 128) + 128``, rounded on write to 5 significant
  bits for band 1 and 4 bits for bands 2-3 (what the reference writer does for better compression).

Streams of zero bytes are left out of v4 files. Alpha 255 and 0 decode to opacity exactly 1 and 0 (logits
+-inf), so they survive a round trip; the reference loader clamps them to 254/255 and 1/255 instead.

Frames: the SPZ specification stores splats in the RUB frame (x right, y up, z back); our splats (like
graphdeco PLY) use RDF (x right, y down, z forward). With ``frame="rdf"`` (the default) reading turns the
stored splats 180 degrees about x into our frame and writing turns them back: positions ``(x, -y, -z)``,
quaternions ``(w, x, y, z) -> (w, x, -y, -z)`` (the rotation F R F with F = diag(1, -1, -1), so covariances
become F Sigma F), and the SH coefficients whose basis functions are odd under ``(x, y, z) -> (x, -y, -z)``
change sign. ``frame="as_stored"`` does no conversion, which is @playcanvas/splat-transform 3.7's convention.

SH of degree 4 (version 4 files may hold it) is read up to degree 3, with a warning; extension records are
skipped with a warning; the antialiased flag is not kept.
"""

from __future__ import annotations

import functools
import gzip
import io
import os
import shutil
import struct
import tempfile
import warnings
import zlib
from collections.abc import Iterator
from typing import NamedTuple

import numpy as np
import torch
import zstandard

from .._atomic import atomic_write
from ..errors import DataLossWarning, FormatRangeError, SplatFormatError
from ..geometry import from_smallest_three, smallest_three
from ..sh import num_sh_coeffs
from ..splats import Splats
from ._writing import SUB_BLOCK, ChunkedWriter, check_range, checked_for_writing, in_blocks, warn_extras_dropped

MAGIC = 0x5053474E  # b"NGSP" little-endian
LATEST_VERSION = 4
FLAG_ANTIALIASED = 0x1
FLAG_EXTENSIONS = 0x2
COLOR_SCALE = 0.15
FRAMES = ("rdf", "as_stored")

_V4_HEADER = struct.Struct("<IIIBBBBI12x")
_LEGACY_HEADER = struct.Struct("<IIIBBBB")
_TOC_ENTRY = struct.Struct("<QQ")
_MAX_FRACTIONAL_BITS = 23  # positions are 24-bit signed: more fraction bits leave no integer part
_MAX_FIXED = (1 << 23) - 1  # the largest magnitude of a 24-bit signed position
DEFAULT_FRACTIONAL_BITS = 12  # the reference writer's: 1/4096-unit steps within +-2048
_MAX_FILE_SH_DEGREE = 4
_ZSTD_LEVEL = 12  # the reference writer's level
# Decompressed data is produced in pieces of this size, so memory follows the data actually present and
# never a count read from the header.
_PIECE = 1 << 22
# Bytes tolerated after the streams of a v1-3 file (its extension records).
_LEGACY_TRAILER_LIMIT = 1 << 20
_SQRT1_2 = float(np.sqrt(0.5))

# Sign of each SH coefficient (k = 1..15, graphdeco order, see sh.py) under (x, y, z) -> (x, -y, -z): the
# basis functions are -y, z, -x; xy, yz, 2zz-xx-yy, xz, xx-yy; y(3xx-yy), xyz, y(4zz-xx-yy),
# z(2zz-3xx-3yy), x(4zz-xx-yy), z(xx-yy), x(xx-3yy).
SH_FLIP_SIGNS = np.array([-1, -1, 1, -1, 1, 1, -1, 1, -1, 1, -1, -1, 1, -1, 1], dtype=np.float64)


class SpzHeader(NamedTuple):
    """The fields of an SPZ header that describe its content."""

    version: int
    count: int
    sh_degree: int
    fractional_bits: int
    flags: int


def _check_frame(frame: str) -> None:
    if frame not in FRAMES:
        raise ValueError(f"unknown SPZ frame {frame!r}; use one of {', '.join(FRAMES)}")


def flip_frame(means: np.ndarray, quats: np.ndarray, sh: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Turn splats 180 degrees about x (RUB <-> RDF; the map is its own inverse).

    Args:
        means: (N, 3); quats: (N, 4) as (w, x, y, z); sh: (N, K, 3).
    """
    sign = np.array([1.0, -1.0, -1.0])
    signs = np.concatenate([[1.0], SH_FLIP_SIGNS[: sh.shape[1] - 1]])
    return means * sign, quats * np.array([1.0, 1.0, -1.0, -1.0]), sh * signs[:, None]


# ---------------------------------------------------------------------------------------------- reading
def _file_sh_dim(degree: int) -> int:
    """SH coefficients per channel beyond the DC stored for a file's SH degree (0-4)."""
    return (degree + 1) ** 2 - 1


def _stream_sizes(n: int, version: int, degree: int) -> list[int]:
    """Uncompressed byte sizes of positions, alphas, colours, scales, rotations, SH for n splats."""
    rotation = 4 if version >= 3 else 3
    return [n * (6 if version == 1 else 9), n, 3 * n, 3 * n, n * rotation, n * _file_sh_dim(degree) * 3]


def _bounded_output(pieces: Iterator[bytes], limit: int, what: str) -> bytes:
    """Join decompressed pieces, failing as soon as more than ``limit`` bytes appear."""
    out = bytearray()
    for piece in pieces:
        out += piece
        if len(out) > limit:
            raise SplatFormatError(f"{what} decompresses to more than the {limit} bytes the header implies")
    return bytes(out)


def _legacy_header(head: bytes, path: str) -> SpzHeader:
    """The fields of a v1-3 header (the first 16 decompressed bytes), checked."""
    magic, version, n, degree, fractional_bits, flags, _ = _LEGACY_HEADER.unpack_from(head)
    _check_magic_version(magic, version, path, legacy=True)
    _check_header(degree, fractional_bits, path)
    return SpzHeader(version, n, degree, fractional_bits, flags)


def _v4_header(data: bytes, path: str) -> tuple[SpzHeader, int, int]:
    """The fields of a v4 header, checked, with its stream count and table-of-contents offset."""
    if len(data) < _V4_HEADER.size:
        raise SplatFormatError(f"{path}: truncated: {len(data)} bytes, an SPZ v4 header has {_V4_HEADER.size}")
    magic, version, n, degree, fractional_bits, flags, num_streams, toc_offset = _V4_HEADER.unpack_from(data)
    _check_magic_version(magic, version, path, legacy=False)
    _check_header(degree, fractional_bits, path)
    return SpzHeader(version, n, degree, fractional_bits, flags), num_streams, toc_offset


def read_header(path: str | os.PathLike) -> SpzHeader:
    """The header of an SPZ file, checked, reading no more than it (of a v1-3 file: its first 16 bytes).

    Raises:
        SplatFormatError: not an SPZ file, an unsupported version or SH degree, or a truncated header.
    """
    path = os.fspath(path)
    with open(path, "rb") as f:
        start = f.read(_V4_HEADER.size)
        if start[:2] != b"\x1f\x8b":
            return _v4_header(start, path)[0]
        inflater = zlib.decompressobj(16 + zlib.MAX_WBITS)
        head, pending = b"", start
        try:
            while len(head) < _LEGACY_HEADER.size and not inflater.eof:
                pending = pending or f.read(1 << 16)
                if not pending:
                    break
                head += inflater.decompress(pending, _LEGACY_HEADER.size - len(head))
                pending = inflater.unconsumed_tail
        except zlib.error as e:
            raise SplatFormatError(f"{path}: corrupt gzip stream: {e}") from None
    if len(head) < _LEGACY_HEADER.size:
        raise SplatFormatError(f"{path}: truncated: the gzip stream holds {len(head)} bytes, less than a header")
    return _legacy_header(head, path)


def _read_legacy(data: bytes, path: str) -> tuple[SpzHeader, list[bytes]]:
    """Decompress a v1-3 file no further than its header allows and split it into its streams."""
    inflater = zlib.decompressobj(16 + zlib.MAX_WBITS)
    body = bytearray()
    limit = None
    tail = data
    try:
        while not inflater.eof:
            piece = inflater.decompress(tail, _PIECE)
            tail = inflater.unconsumed_tail
            if not piece and not tail:
                break
            body += piece
            if limit is None and len(body) >= _LEGACY_HEADER.size:
                header = _legacy_header(body, path)
                sizes = _stream_sizes(header.count, header.version, header.sh_degree)
                limit = _LEGACY_HEADER.size + sum(sizes) + _LEGACY_TRAILER_LIMIT
            if limit is not None and len(body) > limit:
                raise SplatFormatError(
                    f"{path}: the gzip stream decompresses to more than the {limit} bytes its header implies"
                )
    except zlib.error as e:
        raise SplatFormatError(f"{path}: corrupt gzip stream: {e}") from None
    if len(body) < _LEGACY_HEADER.size:
        raise SplatFormatError(f"{path}: truncated: the gzip stream holds {len(body)} bytes, less than a header")
    if not inflater.eof:
        raise SplatFormatError(f"{path}: truncated gzip stream (it ends before its end marker)")
    header = _legacy_header(body, path)
    sizes = _stream_sizes(header.count, header.version, header.sh_degree)
    need = _LEGACY_HEADER.size + sum(sizes)
    if len(body) < need:
        raise SplatFormatError(
            f"{path}: truncated: the header promises {header.count} splats needing {need} bytes, "
            f"the decompressed file holds {len(body)}"
        )
    streams, offset = [], _LEGACY_HEADER.size
    for size in sizes:
        streams.append(bytes(body[offset : offset + size]))
        offset += size
    return header, streams


def _check_magic_version(magic: int, version: int, path: str, legacy: bool) -> None:
    if magic != MAGIC:
        raise SplatFormatError(f"{path}: not an SPZ file: magic {magic:#010x}, expected {MAGIC:#010x} ('NGSP')")
    if legacy and not 1 <= version <= 3:
        raise SplatFormatError(f"{path}: unsupported SPZ version {version} in a gzip file (expected 1-3)")
    if not legacy and version != 4:
        hint = " (versions 1-3 are gzip-compressed files)" if 1 <= version <= 3 else ""
        raise SplatFormatError(f"{path}: unsupported SPZ version {version} with an uncompressed header{hint}")


def _check_header(degree: int, fractional_bits: int, path: str) -> None:
    if degree > _MAX_FILE_SH_DEGREE:
        raise SplatFormatError(f"{path}: unsupported SH degree {degree} (SPZ has 0-{_MAX_FILE_SH_DEGREE})")
    if fractional_bits > _MAX_FRACTIONAL_BITS:
        raise SplatFormatError(f"{path}: {fractional_bits} fractional bits, at most {_MAX_FRACTIONAL_BITS} fit")


def _unzstd(frame: bytes, size: int, what: str) -> bytes:
    reader = zstandard.ZstdDecompressor().stream_reader(io.BytesIO(frame))
    try:
        out = _bounded_output(iter(lambda: reader.read(_PIECE), b""), size, what)
    except zstandard.ZstdError as e:
        raise SplatFormatError(f"{what}: corrupt zstd data: {e}") from None
    if len(out) != size:
        raise SplatFormatError(f"{what} decompresses to {len(out)} bytes, the table of contents says {size}")
    return out


def _read_v4(data: bytes, path: str) -> tuple[SpzHeader, list[bytes]]:
    """Check a v4 file's header and table of contents and decompress its streams."""
    header, num_streams, toc_offset = _v4_header(data, path)
    n, version, degree, flags = header.count, header.version, header.sh_degree, header.flags
    sizes = _stream_sizes(n, version, degree)
    present = [i for i, s in enumerate(sizes) if s]
    if num_streams != len(present):
        raise SplatFormatError(
            f"{path}: {num_streams} streams, expected {len(present)} for {n} splats of SH degree {degree}"
        )
    toc_end = toc_offset + num_streams * _TOC_ENTRY.size
    if toc_offset < _V4_HEADER.size or toc_end > len(data):
        raise SplatFormatError(
            f"{path}: table of contents at {toc_offset}..{toc_end} lies outside the {len(data)}-byte file"
        )
    if flags & FLAG_EXTENSIONS and toc_offset > _V4_HEADER.size:
        warnings.warn(f"{path}: skipping SPZ extension records ({toc_offset - _V4_HEADER.size} bytes)",
                      DataLossWarning, stacklevel=3)
    streams = [b""] * len(sizes)
    offset = toc_end
    for k, i in enumerate(present):
        compressed, uncompressed = _TOC_ENTRY.unpack_from(data, toc_offset + k * _TOC_ENTRY.size)
        if uncompressed != sizes[i]:
            raise SplatFormatError(
                f"{path}: stream {k} holds {uncompressed} bytes by the table of contents, "
                f"{n} splats need {sizes[i]}"
            )
        if compressed > len(data) - offset:
            raise SplatFormatError(f"{path}: truncated: stream {k} ({compressed} bytes at {offset}) runs past the end")
        streams[i] = _unzstd(data[offset : offset + compressed], sizes[i], f"{path}: stream {k}")
        offset += compressed
    if offset != len(data):
        raise SplatFormatError(f"{path}: {len(data) - offset} bytes after the last stream")
    return header, streams


def _decode_positions(raw: bytes, n: int, version: int, fractional_bits: int) -> np.ndarray:
    if version == 1:
        return np.frombuffer(raw, dtype="<f2").reshape(n, 3).astype(np.float64)
    b = np.frombuffer(raw, dtype=np.uint8).reshape(n, 3, 3).astype(np.int32)
    fixed = b[..., 0] | (b[..., 1] << 8) | (b[..., 2] << 16)
    fixed = (fixed ^ 0x800000) - 0x800000  # sign-extend 24 bits
    return fixed * (1.0 / (1 << fractional_bits))


def _decode_rotations(raw: bytes, n: int, version: int) -> np.ndarray:
    """(N, 4) quaternions (w, x, y, z) from the stored (x, y, z, w) encodings."""
    if version < 3:
        xyz = np.frombuffer(raw, dtype=np.uint8).reshape(n, 3) / 127.5 - 1.0
        w = np.sqrt(np.maximum(0.0, 1.0 - (xyz * xyz).sum(-1)))
        return np.concatenate([w[:, None], xyz], axis=-1)
    words = np.frombuffer(raw, dtype="<u4").astype(np.uint32)
    # the three smaller components, 1 sign + 9 magnitude bits each, the first one (lowest index) at the top
    fields = [words >> np.uint32(10 * (2 - k)) for k in range(3)]
    rest = np.stack([np.where((f >> np.uint32(9)) & np.uint32(1) == 1, -1.0, 1.0)
                     * (f & np.uint32(0x1FF)).astype(np.float64) * (_SQRT1_2 / 0x1FF) for f in fields], axis=-1)
    q = from_smallest_three((words >> np.uint32(30)).astype(np.int64), rest)  # (x, y, z, w)
    return q[:, [3, 0, 1, 2]]


def _alpha_to_logit(alpha: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return np.log(alpha) - np.log1p(-alpha)


def read(
    path: str | os.PathLike,
    frame: str = "rdf",
    device: str | torch.device = "cpu",
    dtype: torch.dtype = torch.float32,
) -> Splats:
    """Read an SPZ file (versions 1-4).

    Args:
        path: the file.
        frame: ``"rdf"`` converts from SPZ's RUB frame into ours (the specification); ``"as_stored"`` keeps
            the stored coordinates (splat-transform 3.7).
        device, dtype: of the returned tensors.

    Raises:
        SplatFormatError: wrong magic, unsupported version or SH degree, truncated or corrupt data, or a
            header whose splat count does not match the data.
    """
    _check_frame(frame)
    path = os.fspath(path)
    with open(path, "rb") as f:
        data = f.read()
    if data[:2] == b"\x1f\x8b":
        header, streams = _read_legacy(data, path)
    elif len(data) >= 4 and struct.unpack_from("<I", data)[0] == MAGIC:
        header, streams = _read_v4(data, path)
    else:
        raise SplatFormatError(f"{path}: not an SPZ file: it starts with {data[:8]!r}, not gzip or 'NGSP'")
    return _decode_streams(streams, header, frame, path, device, dtype)


def _decode_streams(streams: list[bytes], header: SpzHeader, frame: str, path: str, device: str | torch.device,
                    dtype: torch.dtype) -> Splats:
    """Splats from the six streams' bytes of some number of splats (all of them, or a chunk)."""
    version, degree, fractional_bits = header.version, header.sh_degree, header.fractional_bits
    positions, alphas, colors, scales, rotations, sh_raw = streams
    n = len(alphas)
    means = _decode_positions(positions, n, version, fractional_bits)
    opacity_logits = _alpha_to_logit(np.frombuffer(alphas, dtype=np.uint8) / 255.0)
    log_scales = np.frombuffer(scales, dtype=np.uint8).reshape(n, 3) / 16.0 - 10.0
    quats = _decode_rotations(rotations, n, version)
    file_dim = _file_sh_dim(degree)
    if degree > 3:
        warnings.warn(f"{path}: SH degree {degree} read up to degree 3", DataLossWarning, stacklevel=3)
    sh = np.zeros((n, num_sh_coeffs(min(degree, 3)), 3))
    sh[:, 0] = (np.frombuffer(colors, dtype=np.uint8).reshape(n, 3) / 255.0 - 0.5) / COLOR_SCALE
    stored = (np.frombuffer(sh_raw, dtype=np.uint8).reshape(n, file_dim, 3) - 128.0) / 128.0
    sh[:, 1:] = stored[:, : sh.shape[1] - 1]
    if frame == "rdf":
        means, quats, sh = flip_frame(means, quats, sh)
    return Splats.from_numpy(means=means, quats=quats, log_scales=log_scales, opacity_logits=opacity_logits, sh=sh,
                             device=device, dtype=dtype)


# ---------------------------------------------------------------------------------------------- writing
def _round_half_away(x: np.ndarray) -> np.ndarray:
    """C's std::round (halves away from zero), which the reference writer uses."""
    return np.sign(x) * np.floor(np.abs(x) + 0.5)


def _to_uint8(x: np.ndarray) -> np.ndarray:
    return np.clip(_round_half_away(x), 0, 255).astype(np.uint8)


def _most_fractional_bits(largest: float) -> int | None:
    """The most fraction bits (0-23) with which a coordinate of magnitude ``largest`` fits the 24-bit fixed
    point, or None if it fits with none."""
    fitting = [b for b in range(_MAX_FRACTIONAL_BITS + 1) if _round_half_away(largest * float(1 << b)) <= _MAX_FIXED]
    return max(fitting, default=None)


def _fractional_bits(means: np.ndarray, requested: int | None) -> int:
    """The fraction bits to write ``means`` with: ``requested`` once checked to fit, or for None the
    default, lowered as far as the scene's extent requires."""
    largest = float(np.abs(means).max(initial=0.0))
    most = _most_fractional_bits(largest)
    if most is None:
        raise FormatRangeError(
            f"the largest |coordinate| is {largest:,.6g}, beyond SPZ's 24-bit fixed-point range "
            f"(+-{_MAX_FIXED:,} with 0 fractional bits)"
        )
    if requested is None:
        return min(DEFAULT_FRACTIONAL_BITS, most)
    if requested > most:
        raise FormatRangeError(
            f"the largest |coordinate| is {largest:,.6g}, beyond the +-{1 << (23 - requested):,} that SPZ holds "
            f"with {requested} fractional bits; at most {most} fit (or let the writer choose)"
        )
    return requested


def _encode_positions(means: np.ndarray, fractional_bits: int) -> bytes:
    """24-bit fixed-point positions; every coordinate must fit (see :func:`_fractional_bits`)."""
    fixed = _round_half_away(means * float(1 << fractional_bits)).astype(np.int64) & 0xFFFFFF
    b = np.stack([fixed & 0xFF, (fixed >> 8) & 0xFF, fixed >> 16], axis=-1)
    return b.astype(np.uint8).tobytes()


def _encode_rotations(quats: np.ndarray, version: int) -> bytes:
    """(N, 4) quaternions (w, x, y, z) -> the version's rotation stream."""
    norm = np.linalg.norm(quats, axis=-1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        q = np.where(norm > 0, quats / norm, np.array([1.0, 0.0, 0.0, 0.0]))[:, [1, 2, 3, 0]]  # x, y, z, w
    if version < 3:
        xyz = q[:, :3] * np.where(q[:, 3:] < 0, -127.5, 127.5) + 127.5
        return _to_uint8(xyz).tobytes()
    largest, rest = smallest_three(q)
    words = largest.astype(np.uint32)
    for k in range(3):
        mag = np.minimum(np.floor(0x1FF * (np.abs(rest[:, k]) / _SQRT1_2) + 0.5), 0x1FF).astype(np.uint32)
        words = (words << np.uint32(10)) | ((rest[:, k] < 0).astype(np.uint32) << np.uint32(9)) | mag
    return words.astype("<u4").tobytes()


def _quantize_sh(x: np.ndarray, bits: int) -> np.ndarray:
    """round(x * 128) + 128 rounded to a multiple of 2^(8 - bits) (so that 0 stays exact), as uint8."""
    bucket = 1 << (8 - bits)
    q = _round_half_away(x * 128.0) + 128.0
    q = np.floor((q + bucket // 2) / bucket) * bucket
    return np.clip(q, 0, 255).astype(np.uint8)


def _check_write_options(frame: str, version: int, fractional_bits: int | None, sh1_bits: int,
                         sh_rest_bits: int) -> None:
    _check_frame(frame)
    if version not in (2, 3, 4):
        raise ValueError(f"SPZ version {version} cannot be written; use 2, 3 or 4")
    if fractional_bits is not None and not 0 <= fractional_bits <= _MAX_FRACTIONAL_BITS:
        raise ValueError(f"fractional_bits must be in 0..{_MAX_FRACTIONAL_BITS}, got {fractional_bits}")
    if not (1 <= sh1_bits <= 8 and 1 <= sh_rest_bits <= 8):
        raise ValueError(f"SH bits must be in 1..8, got sh1_bits={sh1_bits}, sh_rest_bits={sh_rest_bits}")


def _encode_streams(arrays: dict[str, np.ndarray], version: int, fractional_bits: int, sh1_bits: int,
                    sh_rest_bits: int) -> list[bytes]:
    """The six streams' bytes (positions, alphas, colours, scales, rotations, SH) of float64 arrays already in
    the file's frame."""
    means, quats, sh = arrays["means"], arrays["quats"], arrays["sh"]
    with np.errstate(over="ignore"):
        alpha = 1.0 / (1.0 + np.exp(-arrays["opacity_logits"]))
    rest = sh[:, 1:]
    sh_bytes = np.concatenate(
        [_quantize_sh(rest[:, :3], sh1_bits), _quantize_sh(rest[:, 3:], sh_rest_bits)], axis=1
    )
    return [
        _encode_positions(means, fractional_bits),
        _to_uint8(alpha * 255.0).tobytes(),
        _to_uint8(sh[:, 0] * (COLOR_SCALE * 255.0) + 127.5).tobytes(),
        _to_uint8((arrays["log_scales"] + 10.0) * 16.0).tobytes(),
        _encode_rotations(quats, version),
        sh_bytes.tobytes(),
    ]


def _file_arrays(s: Splats, frame: str) -> dict[str, np.ndarray]:
    arrays = {k: v.astype(np.float64) for k, v in s.numpy().items()}
    if frame == "rdf":
        arrays["means"], arrays["quats"], arrays["sh"] = flip_frame(arrays["means"], arrays["quats"], arrays["sh"])
    return arrays


def write(
    splats: Splats,
    path: str | os.PathLike,
    frame: str = "rdf",
    version: int = LATEST_VERSION,
    fractional_bits: int | None = None,
    antialiased: bool = False,
    sh1_bits: int = 5,
    sh_rest_bits: int = 4,
) -> None:
    """Write an SPZ file (atomically).

    Args:
        splats: the splats.
        path: the target file.
        frame: ``"rdf"`` converts our frame to SPZ's RUB (the specification); ``"as_stored"`` writes the
            coordinates unchanged (splat-transform 3.7).
        version: 4 (zstd streams, default), 3 (gzip, smallest-three rotations) or 2 (gzip, 3-byte rotations).
        fractional_bits: fraction bits b of the 24-bit fixed-point positions: steps of 2^-b units within
            +-2^(23-b); the header records b and readers (ours, the reference, splat-transform 3.7) honour it.
            None (the default) chooses 12, the reference writer's default (1/4096 steps within +-2048), or for
            a scene reaching further the most bits at which every position fits. More than 12 bits fit
            smaller scenes but are not chosen: on the shared scenes (biker, fruit_drops, tile_lod1, all
            within +-4 units) 21 bits made files 14-24% larger to cut the position error from 7e-5 units rms
            (already ~2% of the median splat size, below the 1/16 log-step quantisation of the scales) to
            2e-7; keeping 12 also leaves existing outputs byte-identical.
        antialiased: set the header's antialiased flag (the splats were trained with antialiasing).
        sh1_bits, sh_rest_bits: significant bits (1-8) kept of the 8-bit SH of band 1 and of bands 2-3.

    Raises:
        SplatValidationError: the splats hold NaN, Inf outside opacity, or zero-length quaternions.
        FormatRangeError: positions beyond the fixed-point range of ``fractional_bits`` (or, if None, of 0).
        ValueError: a bad option.
    """
    _check_write_options(frame, version, fractional_bits, sh1_bits, sh_rest_bits)
    s = checked_for_writing(splats)
    warn_extras_dropped(s, path, "SPZ")
    arrays = _file_arrays(s, frame)
    n, degree = len(s), s.sh_degree
    fractional_bits = _fractional_bits(arrays["means"], fractional_bits)
    streams = _encode_streams(arrays, version, fractional_bits, sh1_bits, sh_rest_bits)
    flags = FLAG_ANTIALIASED if antialiased else 0
    if version == 4:
        compressor = zstandard.ZstdCompressor(level=_ZSTD_LEVEL)
        present = [s for s in streams if s]
        compressed = [compressor.compress(s) for s in present]
        parts = [_V4_HEADER.pack(MAGIC, version, n, degree, fractional_bits, flags, len(present), _V4_HEADER.size)]
        parts += [_TOC_ENTRY.pack(len(c), len(s)) for c, s in zip(compressed, present, strict=True)]
        payload = b"".join(parts + compressed)
    else:
        header = _LEGACY_HEADER.pack(MAGIC, version, n, degree, fractional_bits, flags, 0)
        payload = gzip.compress(header + b"".join(streams), mtime=0)
    with atomic_write(path) as f:
        f.write(payload)


class ChunkWriter(ChunkedWriter):
    """Write an SPZ file a chunk of splats at a time (the streaming twin of :func:`write`, same options).

    SPZ stores each attribute of every splat as one stream, so the chunks' stream bytes gather in temporary
    files beside the target (about 20 bytes per splat at SH 3) and are compressed into it at :meth:`close`.
    The position precision must hold for every chunk: with ``fractional_bits=None`` the writer takes
    ``largest_coordinate`` (the scene's largest |coordinate|, which a caller streaming a file learns in a
    first pass) to choose it as :func:`write` would; a chunk beyond the range raises FormatRangeError.
    The file decodes to the same splats as :func:`write`'s; its compressed bytes may differ.
    """

    def __init__(self, path: str | os.PathLike, count: int, sh_degree: int, frame: str = "rdf",
                 version: int = LATEST_VERSION, fractional_bits: int | None = None, antialiased: bool = False,
                 sh1_bits: int = 5, sh_rest_bits: int = 4, largest_coordinate: float = 0.0) -> None:
        _check_write_options(frame, version, fractional_bits, sh1_bits, sh_rest_bits)
        if not 0 <= sh_degree <= 3:
            raise ValueError(f"SH degree must be 0..3, got {sh_degree}")
        if fractional_bits is None:
            fractional_bits = _fractional_bits(np.array([largest_coordinate]), None)
        super().__init__(path, count, sh_degree)
        self.frame, self.version, self.fractional_bits = frame, version, fractional_bits
        self.flags = FLAG_ANTIALIASED if antialiased else 0
        self._bits = (sh1_bits, sh_rest_bits)
        folder = os.path.dirname(self.path) or "."
        self._streams = [tempfile.TemporaryFile(dir=folder) for _ in range(6)]

    def _write(self, s: Splats) -> None:
        if self.written == 0:
            warn_extras_dropped(s, self.path, "SPZ")
        for start in range(0, len(s), SUB_BLOCK):
            arrays = _file_arrays(s[start : start + SUB_BLOCK], self.frame)
            _fractional_bits(arrays["means"], self.fractional_bits)  # raises for a chunk beyond the range
            for stream, data in zip(self._streams, _encode_streams(arrays, self.version, self.fractional_bits,
                                                                   *self._bits), strict=True):
                stream.write(data)

    def _finish(self) -> None:
        f, n = self._file, self.count
        for stream in self._streams:
            stream.seek(0)
        if self.version == 4:
            present = [(stream, size) for stream, size in zip(self._streams, _stream_sizes(
                n, self.version, self.sh_degree), strict=True) if size]
            compressed = []
            for stream, size in present:
                packed = tempfile.TemporaryFile(dir=os.path.dirname(self.path) or ".")
                zstandard.ZstdCompressor(level=_ZSTD_LEVEL).copy_stream(stream, packed, size=size)
                compressed.append(packed)
            f.write(_V4_HEADER.pack(MAGIC, self.version, n, self.sh_degree, self.fractional_bits, self.flags,
                                    len(present), _V4_HEADER.size))
            for packed, (_, size) in zip(compressed, present, strict=True):
                f.write(_TOC_ENTRY.pack(packed.tell(), size))
            for packed in compressed:
                packed.seek(0)
                shutil.copyfileobj(packed, f, _PIECE)
                packed.close()
        else:
            with gzip.GzipFile(fileobj=f, mode="wb", mtime=0) as body:
                body.write(_LEGACY_HEADER.pack(MAGIC, self.version, n, self.sh_degree, self.fractional_bits,
                                               self.flags, 0))
                for stream in self._streams:
                    shutil.copyfileobj(stream, body, _PIECE)
        self._close_streams()

    def abort(self, error: BaseException | None = None) -> None:
        self._close_streams()
        super().abort(error)

    def _close_streams(self) -> None:
        for stream in self._streams:
            stream.close()


def _stream_readers(path: str, data_start: bytes) -> tuple[SpzHeader, list]:
    """The header and one reader per stream (``read(k)`` gives the next k bytes), each on its own file handle.

    v4: each stream is its own zstd frame at an offset the table of contents gives. v1-3: one gzip stream
    holds the streams back to back, so each reader decompresses from the start and skips to its stream.
    """
    if data_start[:2] == b"\x1f\x8b":
        header = read_header(path)
        sizes = _stream_sizes(header.count, header.version, header.sh_degree)
        readers, offset = [], _LEGACY_HEADER.size
        for size in sizes:
            reader = gzip.open(path, "rb")
            reader.seek(offset)  # decompresses and discards what lies before
            readers.append(reader)
            offset += size
        return header, readers
    header, num_streams, toc_offset = _v4_header(data_start, path)
    sizes = _stream_sizes(header.count, header.version, header.sh_degree)
    present = [i for i, size in enumerate(sizes) if size]
    if num_streams != len(present):
        raise SplatFormatError(f"{path}: {num_streams} streams, expected {len(present)} for {header.count} splats "
                               f"of SH degree {header.sh_degree}")
    with open(path, "rb") as f:
        f.seek(toc_offset)
        toc = f.read(num_streams * _TOC_ENTRY.size)
    if len(toc) != num_streams * _TOC_ENTRY.size:
        raise SplatFormatError(f"{path}: truncated table of contents")
    readers: list = [io.BytesIO(b"")] * len(sizes)
    offset = toc_offset + len(toc)
    for k, i in enumerate(present):
        compressed, uncompressed = _TOC_ENTRY.unpack_from(toc, k * _TOC_ENTRY.size)
        if uncompressed != sizes[i]:
            raise SplatFormatError(f"{path}: stream {k} holds {uncompressed} bytes by the table of contents, "
                                   f"{header.count} splats need {sizes[i]}")
        f = open(path, "rb")  # noqa: SIM115  (closed by the caller with the reader)
        f.seek(offset)
        readers[i] = zstandard.ZstdDecompressor().stream_reader(f, closefd=True)
        offset += compressed
    return header, readers


def _decode_rows(parts: list[bytes], per_splat: list[int], header: SpzHeader, frame: str, path: str,
                 device: str | torch.device, dtype: torch.dtype, start: int, stop: int) -> Splats:
    """:func:`_decode_streams` of splats ``start..stop`` of the streams' bytes ``parts``."""
    return _decode_streams([p[start * k : stop * k] for p, k in zip(parts, per_splat, strict=True)], header, frame,
                           path, device, dtype)


def _skip(reader, nbytes: int) -> None:
    """Read and drop ``nbytes`` of a decompressing reader, a piece at a time."""
    while nbytes > 0:
        got = len(reader.read(min(nbytes, _PIECE)))
        if got == 0:
            return  # the short stream shows as truncated at the first chunk
        nbytes -= got


def _stream_error(path: str, error: Exception, splat: int) -> SplatFormatError:
    if isinstance(error, EOFError):
        return SplatFormatError(f"{path}: truncated gzip stream (it ends before its end marker, near splat {splat})")
    return SplatFormatError(f"{path}: corrupt stream data near splat {splat}: {error}")


def iter_chunks(path: str | os.PathLike, n: int = 1 << 20, frame: str = "rdf", device: str | torch.device = "cpu",
                dtype: torch.dtype = torch.float32, start: int = 0, stop: int | None = None) -> Iterator[Splats]:
    """Read an SPZ file ``n`` splats at a time, in file order: each chunk is the matching rows of :func:`read`.

    Memory holds one chunk (and one decompressor per stream), whatever the file's size. ``start`` / ``stop``
    read only splats ``start .. stop - 1`` (the streams are decompressed from their beginning all the same).

    Raises:
        SplatFormatError: as :func:`read`, raised at the chunk where a problem shows.
    """
    _check_frame(frame)
    if n < 1:
        raise ValueError(f"chunk size must be >= 1, got {n}")
    path = os.fspath(path)
    with open(path, "rb") as f:
        head = f.read(_V4_HEADER.size)
    try:
        header, readers = _stream_readers(path, head)
    except (zlib.error, EOFError, gzip.BadGzipFile) as e:
        raise _stream_error(path, e, 0) from None
    per_splat = [size // max(header.count, 1) for size in _stream_sizes(max(header.count, 1), header.version,
                                                                        header.sh_degree)]
    begin, end = check_range(start, stop, header.count)
    try:
        for reader, k in zip(readers, per_splat, strict=True):
            _skip(reader, begin * k)
        for first in range(begin, end, n):
            m = min(n, end - first)
            try:
                parts = [reader.read(m * k) for reader, k in zip(readers, per_splat, strict=True)]
            except (zstandard.ZstdError, zlib.error, EOFError, gzip.BadGzipFile) as e:
                raise _stream_error(path, e, first) from None
            if any(len(p) != m * k for p, k in zip(parts, per_splat, strict=True)):
                raise SplatFormatError(f"{path}: truncated: the streams end before splat {first + m}")
            yield in_blocks(m, functools.partial(_decode_rows, parts, per_splat, header, frame, path, device, dtype))
    finally:
        for reader in readers:
            reader.close()


__all__ = ["DEFAULT_FRACTIONAL_BITS", "FRAMES", "SH_FLIP_SIGNS", "ChunkWriter", "SpzHeader", "flip_frame",
           "iter_chunks", "read", "read_header", "write"]
