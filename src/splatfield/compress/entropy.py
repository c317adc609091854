"""Entropy coding of integer symbol arrays: zstd, or a static range coder (rANS via ``constriction``) with one
categorical model per context; and raw bit packing for bits that no model can predict.

A *symbol block* (the bytes :func:`encode_ints` returns, laid out byte by byte in docs/FORMAT-SFZ.md) starts
with one byte naming its coder:

* ``0`` zstd: varint zigzag(min), u8 byte width w, then a zstd frame of the values minus min as unsigned
  w-byte integers stored byte plane by byte plane (all low bytes, then the next ...), which zstd compresses
  far better than interleaved bytes;
* ``1`` rANS: varint length of a zstd-compressed table, the table (per context: varint alphabet size A, and
  when A > 0 varint zigzag(min) and A varint counts), then the rANS words (u32 little-endian). Symbols of
  context 0 are coded first, then context 1, ...: the decoder knows every symbol's context, so it needs no
  per-context counts beyond the table's.

``coder="auto"`` (the default) builds both and keeps the smaller: zstd wins on tiny streams (no table) and on
streams with repeats a memoryless model cannot see, rANS on large i.i.d.-like streams (within 0.1% of the
empirical entropy plus its table, measured in tests/compress/test_entropy.py).
"""

from __future__ import annotations

import numpy as np
import zstandard

CODER_ZSTD = 0
CODER_RANS = 1
CODERS = ("auto", "zstd", "rans")
ZSTD_LEVEL = 16  # within 1% of level 19 on quantised splat attributes, several times faster


class EntropyError(ValueError):
    """A symbol block cannot be decoded (the container turns it into a SplatFormatError naming the stream)."""


# ------------------------------------------------------------------------------------------- varints
def zigzag(v: int) -> int:
    return 2 * v if v >= 0 else -2 * v - 1


def unzigzag(u: int) -> int:
    return u // 2 if u % 2 == 0 else -(u + 1) // 2


def write_varint(out: bytearray, u: int) -> None:
    """Append unsigned ``u`` as LEB128 (7 bits per byte, low first, high bit = more follows)."""
    if u < 0:
        raise ValueError(f"varint of a negative number {u}")
    while True:
        b = u & 0x7F
        u >>= 7
        if u:
            out.append(b | 0x80)
        else:
            out.append(b)
            return


class Reader:
    """Sequential reads from a bytes object; every read past the end raises :class:`EntropyError`."""

    def __init__(self, data: bytes | memoryview, pos: int = 0) -> None:
        self.data = memoryview(data)
        self.pos = pos

    def take(self, n: int) -> memoryview:
        if n < 0 or self.pos + n > len(self.data):
            raise EntropyError(f"needs {n} bytes at offset {self.pos}, only {len(self.data) - self.pos} left")
        out = self.data[self.pos:self.pos + n]
        self.pos += n
        return out

    def u8(self) -> int:
        return int(self.take(1)[0])

    def varint(self) -> int:
        u, shift = 0, 0
        while True:
            b = self.u8()
            u |= (b & 0x7F) << shift
            if not b & 0x80:
                return u
            shift += 7
            if shift > 70:
                raise EntropyError("varint longer than 10 bytes")

    def rest(self) -> memoryview:
        return self.take(len(self.data) - self.pos)


def encode_varints(values: np.ndarray) -> bytes:
    """Non-negative integers as concatenated LEB128 varints."""
    out = bytearray()
    for v in np.asarray(values).tolist():
        write_varint(out, int(v))
    return bytes(out)


# ------------------------------------------------------------------------------------------- symbol blocks
def _contexts(count: int, contexts: np.ndarray | None, n_contexts: int) -> np.ndarray:
    if contexts is None:
        return np.zeros(count, dtype=np.int64)
    ctx = np.asarray(contexts, dtype=np.int64)
    if ctx.shape != (count,):
        raise ValueError(f"contexts have shape {ctx.shape}, expected ({count},)")
    if count and (ctx.min() < 0 or ctx.max() >= n_contexts):
        raise ValueError(f"contexts must lie in [0, {n_contexts})")
    return ctx


def _zstd_block(v: np.ndarray) -> bytes:
    lo = int(v.min())
    span = int(v.max()) - lo
    width = 1 if span < 1 << 8 else 2 if span < 1 << 16 else 4 if span < 1 << 32 else 8
    planes = (v - lo).astype(f"<u{width}").view(np.uint8).reshape(-1, width).T.copy()
    out = bytearray([CODER_ZSTD])
    write_varint(out, zigzag(lo))
    out.append(width)
    out += zstandard.ZstdCompressor(level=ZSTD_LEVEL).compress(planes.tobytes())
    return bytes(out)


def _rans_block(v: np.ndarray, ctx: np.ndarray, n_contexts: int) -> bytes:
    import constriction

    table = bytearray()
    groups = []
    order = np.argsort(ctx, kind="stable")
    bounds = np.searchsorted(ctx[order], np.arange(n_contexts + 1))
    for c in range(n_contexts):
        sym = v[order[bounds[c]:bounds[c + 1]]]
        if len(sym) == 0:
            write_varint(table, 0)
            continue
        lo = int(sym.min())
        counts = np.bincount(sym - lo)
        write_varint(table, len(counts))
        write_varint(table, zigzag(lo))
        table += encode_varints(counts)
        if len(counts) > 1:  # a one-symbol context needs no bits (and no model: rANS cannot hold p = 1)
            groups.append((sym - lo, counts))
    coder = constriction.stream.stack.AnsCoder()
    for sym, counts in reversed(groups):  # a stack: the last group pushed is the first one popped
        model = constriction.stream.model.Categorical(counts.astype(np.float64), perfect=False)
        coder.encode_reverse(sym.astype(np.int32), model)
    words = coder.get_compressed().astype("<u4")
    packed = zstandard.ZstdCompressor(level=ZSTD_LEVEL).compress(bytes(table))
    out = bytearray([CODER_RANS])
    write_varint(out, len(packed))
    return bytes(out) + packed + words.tobytes()


def encode_ints(values: np.ndarray, contexts: np.ndarray | None = None, n_contexts: int = 1,
                coder: str = "auto") -> bytes:
    """Entropy-code integers (any shape, flattened in C order); empty input gives empty bytes.

    Args:
        values: integers; rANS needs each context's values to span fewer than 2^24 symbols.
        contexts: (values.size,) context of each value in [0, n_contexts), known to the decoder; each context
            gets its own model. None: one context.
        coder: "auto" (the smaller of the two), "zstd" or "rans".
    """
    if coder not in CODERS:
        raise ValueError(f"unknown coder {coder!r}; use one of {', '.join(CODERS)}")
    v = np.asarray(values).astype(np.int64).reshape(-1)
    if v.size == 0:
        return b""
    ctx = _contexts(v.size, contexts, n_contexts)
    blocks = []
    if coder in ("auto", "zstd"):
        blocks.append(_zstd_block(v))
    if coder in ("auto", "rans"):
        span_ok = all(np.ptp(v[ctx == c]) < 1 << 24 for c in np.unique(ctx))
        if span_ok:
            blocks.append(_rans_block(v, ctx, n_contexts))
        elif coder == "rans":
            raise ValueError("rANS needs each context's values to span fewer than 2^24 symbols")
    return min(blocks, key=len)


def decode_ints(data: bytes | memoryview, count: int, contexts: np.ndarray | None = None,
                n_contexts: int = 1) -> np.ndarray:
    """Inverse of :func:`encode_ints`: (count,) int64. Raises :class:`EntropyError` on malformed data."""
    if count == 0:
        if len(data):
            raise EntropyError(f"{len(data)} bytes for zero symbols")
        return np.zeros(0, dtype=np.int64)
    ctx = _contexts(count, contexts, n_contexts)
    r = Reader(data)
    kind = r.u8()
    if kind == CODER_ZSTD:
        return _decode_zstd(r, count)
    if kind == CODER_RANS:
        return _decode_rans(r, count, ctx, n_contexts)
    raise EntropyError(f"unknown coder id {kind}")


def _decompress(data: memoryview | bytes, limit: int) -> bytes:
    """zstd-decompress at most ``limit`` bytes (so a forged frame cannot claim gigabytes)."""
    try:
        reader = zstandard.ZstdDecompressor().stream_reader(bytes(data))
        out = reader.read(limit + 1)
    except zstandard.ZstdError as e:
        raise EntropyError(f"zstd: {e}") from None
    if len(out) > limit:
        raise EntropyError(f"zstd data decompresses to more than the {limit} bytes expected")
    return out


def _decode_zstd(r: Reader, count: int) -> np.ndarray:
    lo = unzigzag(r.varint())
    width = r.u8()
    if width not in (1, 2, 4, 8):
        raise EntropyError(f"byte width {width} is not 1, 2, 4 or 8")
    raw = _decompress(r.rest(), count * width)
    if len(raw) != count * width:
        raise EntropyError(f"zstd data holds {len(raw)} bytes, expected {count * width}")
    planes = np.frombuffer(raw, dtype=np.uint8).reshape(width, count).T.copy()
    return planes.view(f"<u{width}").reshape(count).astype(np.int64) + lo


def _decode_rans(r: Reader, count: int, ctx: np.ndarray, n_contexts: int) -> np.ndarray:
    import constriction

    packed_len = r.varint()
    # a table holds at most a few varints per symbol of the alphabet; 64 MiB bounds any real one
    table = Reader(_decompress(r.take(packed_len), 1 << 26))
    words = r.rest()
    if len(words) % 4:
        raise EntropyError(f"rANS data of {len(words)} bytes is not a whole number of 32-bit words")
    order = np.argsort(ctx, kind="stable")
    bounds = np.searchsorted(ctx[order], np.arange(n_contexts + 1))
    out = np.empty(count, dtype=np.int64)
    coder = constriction.stream.stack.AnsCoder(np.frombuffer(words, dtype="<u4").astype(np.uint32))
    for c in range(n_contexts):
        size = table.varint()
        n = int(bounds[c + 1] - bounds[c])
        if size == 0:
            if n:
                raise EntropyError(f"context {c} has {n} symbols but no model")
            continue
        if size > 1 << 24:
            raise EntropyError(f"alphabet of {size} symbols")
        lo = unzigzag(table.varint())
        counts = np.array([table.varint() for _ in range(size)], dtype=np.float64)
        if not counts.sum() > 0:
            raise EntropyError(f"context {c} has an all-zero model")
        if size == 1:
            out[order[bounds[c]:bounds[c + 1]]] = lo
            continue
        model = constriction.stream.model.Categorical(counts, perfect=False)
        try:
            sym = coder.decode(model, n)
        except Exception as e:  # noqa: BLE001  (constriction raises its own types on exhausted data)
            raise EntropyError(f"rANS: {e}") from None
        out[order[bounds[c]:bounds[c + 1]]] = sym.astype(np.int64) + lo
    if table.pos != len(table.data):
        raise EntropyError("rANS table has trailing bytes")
    return out


# ------------------------------------------------------------------------------------------- raw bits
def pack_bits(values: np.ndarray, nbits: np.ndarray | int) -> bytes:
    """Concatenate the low ``nbits[i]`` bits of each ``values[i]`` (most significant first), padded to bytes.

    Args:
        values: (n,) non-negative integers below 2^63.
        nbits: (n,) or one bit count per value, 0..63.
    """
    v = np.asarray(values, dtype=np.uint64).reshape(-1)
    b = np.broadcast_to(np.asarray(nbits, dtype=np.int64), v.shape)
    if v.size == 0 or b.max(initial=0) == 0:
        return b""
    width = int(b.max())
    shifts = (b[:, None] - 1 - np.arange(width)[None, :])  # bit j of value i is bit (b_i - 1 - j)
    keep = shifts >= 0
    bits = (v[:, None] >> np.where(keep, shifts, 0).astype(np.uint64)) & np.uint64(1)
    return np.packbits(bits[keep].astype(np.uint8)).tobytes()


def unpack_bits(data: bytes | memoryview, nbits: np.ndarray) -> np.ndarray:
    """Inverse of :func:`pack_bits` for known per-value bit counts: (n,) uint64.

    Raises :class:`EntropyError` when ``data`` holds fewer or more bytes than the bit counts need.
    """
    b = np.asarray(nbits, dtype=np.int64).reshape(-1)
    total = int(b.sum())
    if len(data) != (total + 7) // 8:
        raise EntropyError(f"{len(data)} bytes of raw bits, expected {(total + 7) // 8} for {total} bits")
    if b.size == 0 or total == 0:
        return np.zeros(b.size, dtype=np.uint64)
    bits = np.unpackbits(np.frombuffer(data, dtype=np.uint8), count=total).astype(np.uint64)
    width = int(b.max())
    start = np.concatenate([[0], np.cumsum(b)[:-1]])
    j = np.arange(width)[None, :]
    keep = j < b[:, None]
    idx = np.where(keep, start[:, None] + j, 0)
    weights = np.where(keep, b[:, None] - 1 - j, 0).astype(np.uint64)
    return (np.where(keep, bits[idx], 0).astype(np.uint64) << weights).sum(1, dtype=np.uint64)


def empirical_entropy_bits(values: np.ndarray, contexts: np.ndarray | None = None) -> float:
    """Total empirical (order-0, per context) entropy of ``values`` in bits: the size a perfect static
    coder would reach without its table."""
    v = np.asarray(values).reshape(-1)
    ctx = np.zeros(v.size, dtype=np.int64) if contexts is None else np.asarray(contexts).reshape(-1)
    total = 0.0
    for c in np.unique(ctx):
        _, counts = np.unique(v[ctx == c], return_counts=True)
        p = counts / counts.sum()
        total -= float((counts * np.log2(p)).sum())
    return total
