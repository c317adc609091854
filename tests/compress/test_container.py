"""The .sfz container: round trip, and every kind of damage gives a SplatFormatError naming what is bad."""

from __future__ import annotations

import pytest

from splatfield.compress import container
from splatfield.errors import SplatFormatError

STREAMS = [("levels", b"\x01\x02\x03"), ("scales", bytes(range(200))), ("positions", b"xyz" * 50)]


def _write(path, streams=STREAMS):
    container.write(path, 123, 2, "quantized", {"params": {"a": 1.5}, "preset": "small"}, streams)
    return path.read_bytes()


def test_round_trip(tmp_path):
    data = _write(tmp_path / "a.sfz")
    assert data[:4] == container.MAGIC
    with container.SfzReader(tmp_path / "a.sfz") as r:
        h = r.header
        assert (h.count, h.sh_degree, h.codec) == (123, 2, "quantized")
        assert h.settings == {"params": {"a": 1.5}, "preset": "small"}
        assert h.stream_bytes() == {name: len(b) for name, b in STREAMS}
        assert list(r.streams()) == STREAMS


@pytest.mark.parametrize("index", range(len(STREAMS)))
def test_a_corrupt_stream_is_named(tmp_path, index):
    path = tmp_path / "a.sfz"
    data = bytearray(_write(path))
    name, payload = STREAMS[index]
    offset = container.read_header_of(path).data_offset + sum(len(b) for _, b in STREAMS[:index])
    data[offset + len(payload) // 2] ^= 0x40
    path.write_bytes(bytes(data))
    with container.SfzReader(path) as r, pytest.raises(SplatFormatError, match=f"stream '{name}' is corrupt"):
        for _ in r.streams():
            pass


@pytest.mark.parametrize("index", range(len(STREAMS)))
def test_truncation_names_the_stream_cut_short(tmp_path, index):
    path = tmp_path / "a.sfz"
    data = _write(path)
    offset = container.read_header_of(path).data_offset + sum(len(b) for _, b in STREAMS[:index])
    path.write_bytes(data[: offset + 1])
    with pytest.raises(SplatFormatError, match=f"truncated: stream '{STREAMS[index][0]}'"):
        container.read_header_of(path)


def test_header_damage(tmp_path):
    path = tmp_path / "a.sfz"
    data = bytearray(_write(path))
    for i, what in [(30, "header is corrupt"), (0, "not an .sfz file")]:
        bad = bytearray(data)
        bad[i] ^= 0x01
        path.write_bytes(bytes(bad))
        with pytest.raises(SplatFormatError, match=what):
            container.read_header_of(path)
    path.write_bytes(bytes(data[:10]))
    with pytest.raises(SplatFormatError, match="truncated in the header"):
        container.read_header_of(path)
    bad = bytearray(data)
    bad[4] = 9  # version 9
    path.write_bytes(bytes(bad))
    with pytest.raises(SplatFormatError, match="version 9"):
        container.read_header_of(path)
    path.write_bytes(bytes(data) + b"junk")
    with pytest.raises(SplatFormatError, match="unexpected bytes"):
        container.read_header_of(path)


def test_streams_are_read_in_order_and_missing_ones_are_named(tmp_path):
    path = tmp_path / "a.sfz"
    _write(path)
    with container.SfzReader(path) as r:
        assert r.stream("scales") == STREAMS[1][1]  # skipping "levels" is allowed
        with pytest.raises(SplatFormatError, match="'levels' was asked for out of order"):
            r.stream("levels")
        with pytest.raises(SplatFormatError, match="'colors' is missing"):
            r.stream("colors")


def test_failed_write_leaves_nothing(tmp_path):
    with pytest.raises(ValueError):
        container.write(tmp_path / "b.sfz", 1, 0, "quantized", {}, [("", b"x")])
    assert not list(tmp_path.iterdir())
