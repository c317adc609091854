"""Entropy coders: exact round trips, sizes against the empirical entropy, malformed data."""

from __future__ import annotations

import numpy as np
import pytest

from splatfield.compress.entropy import (
    EntropyError,
    Reader,
    decode_ints,
    empirical_entropy_bits,
    encode_ints,
    pack_bits,
    unpack_bits,
    unzigzag,
    write_varint,
    zigzag,
)


@pytest.mark.parametrize("coder", ["zstd", "rans", "auto"])
def test_round_trip_with_contexts(coder):
    rng = np.random.default_rng(0)
    ctx = rng.integers(0, 5, 20000)
    values = np.round(rng.normal(ctx * 40 - 90, 3 + ctx)).astype(np.int64)  # each context its own range
    data = encode_ints(values, ctx, 5, coder=coder)
    np.testing.assert_array_equal(decode_ints(data, len(values), ctx, 5), values)


def test_constant_and_single_symbol_contexts():
    values = np.array([7, 7, 7, -3, -3, 9])
    ctx = np.array([0, 0, 0, 1, 1, 2])
    for coder in ("zstd", "rans"):
        data = encode_ints(values, ctx, 4, coder=coder)  # context 3 is empty
        np.testing.assert_array_equal(decode_ints(data, 6, ctx, 4), values)
    assert encode_ints(np.zeros(0, dtype=np.int64)) == b""
    assert decode_ints(b"", 0).shape == (0,)


def test_rans_size_is_the_empirical_entropy_plus_its_table():
    rng = np.random.default_rng(1)
    p = np.array([0.5, 0.25, 0.125, 0.0625, 0.0625])
    values = rng.choice(5, 100_000, p=p)
    h = empirical_entropy_bits(values)
    data = encode_ints(values, coder="rans")
    # 1 coder byte + varint + compressed table (a few dozen bytes) + words; the words within 0.1% of entropy
    assert 8 * len(data) < h * 1.001 + 8 * 64
    assert 8 * len(data) >= h  # no coder beats the entropy of an i.i.d. source
    # auto never picks worse than the smaller of the two
    assert len(encode_ints(values)) == min(len(encode_ints(values, coder="zstd")), len(data))


def test_wide_values_fall_back_to_zstd():
    values = np.array([0, 1 << 40, -(1 << 40), 5])
    data = encode_ints(values)
    assert data[0] == 0  # zstd
    np.testing.assert_array_equal(decode_ints(data, 4), values)
    with pytest.raises(ValueError, match="2\\^24"):
        encode_ints(values, coder="rans")


def test_malformed_blocks_raise_entropy_error():
    values = np.arange(1000) % 17
    data = encode_ints(values, coder="rans")
    with pytest.raises(EntropyError):
        decode_ints(data[:-5], 1000)  # words cut mid-way
    with pytest.raises(EntropyError, match="coder id"):
        decode_ints(b"\x09" + data[1:], 1000)
    with pytest.raises(EntropyError):
        decode_ints(encode_ints(values, coder="zstd")[:-3], 1000)
    with pytest.raises(EntropyError, match="more than"):
        decode_ints(encode_ints(values, coder="zstd"), 10)  # claims more than 10 symbols' bytes


def test_varints_and_zigzag():
    for v in [0, 1, -1, 63, -64, 1 << 35, -(1 << 40)]:
        assert unzigzag(zigzag(v)) == v
        out = bytearray()
        write_varint(out, zigzag(v))
        assert Reader(bytes(out)).varint() == zigzag(v)
    with pytest.raises(EntropyError):
        Reader(b"\x80\x80").varint()


def test_raw_bits_round_trip_and_length_check():
    rng = np.random.default_rng(2)
    nbits = rng.integers(0, 40, 5000)
    values = (rng.integers(0, 1 << 62, 5000).astype(np.uint64) & ((np.uint64(1) << nbits.astype(np.uint64))
                                                                 - np.uint64(1)))
    data = pack_bits(values, nbits)
    assert len(data) == (int(nbits.sum()) + 7) // 8  # exactly the bits, padded to a byte
    np.testing.assert_array_equal(unpack_bits(data, nbits), values)
    with pytest.raises(EntropyError, match="expected"):
        unpack_bits(data + b"\x00", nbits)
