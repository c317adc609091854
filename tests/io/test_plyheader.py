"""PLY header parser: elements, types, sizes and every malformed-header error."""

from __future__ import annotations

import io

import numpy as np
import pytest

from splatfield.errors import SplatFormatError
from splatfield.io._plyheader import parse_header, read_header

HEADER = (
    b"ply\n"
    b"format binary_little_endian 1.0\n"
    b"comment made by hand\n"
    b"obj_info some info\n"
    b"element chunk 2\n"
    b"property float min_x\n"
    b"property uchar flag\n"
    b"element vertex 3\n"
    b"property float x\n"
    b"property double y\n"
    b"property int16 z\n"
    b"element face 1\n"
    b"property list uchar int vertex_indices\n"
    b"end_header\n"
)


def test_parse_elements_types_and_size():
    h = parse_header(HEADER + b"\x00" * 100)
    assert h.format == "binary_little_endian" and h.version == "1.0" and h.is_binary
    assert h.header_size == len(HEADER)
    assert h.comments == ("made by hand", "some info")
    assert [e.name for e in h.elements] == ["chunk", "vertex", "face"]
    chunk, vertex, face = h.elements
    assert chunk.count == 2 and chunk.property_names == ("min_x", "flag") and chunk.itemsize == 5
    assert vertex.dtype == np.dtype([("x", "<f4"), ("y", "<f8"), ("z", "<i2")])
    assert vertex.itemsize == 14 and not vertex.has_lists
    assert face.has_lists and face.properties[0].count_dtype == np.dtype("u1")
    assert face.properties[0].dtype == np.dtype("<i4")
    assert h.element("vertex") is vertex and h.element("missing") is None
    assert h.data_offset("chunk") == len(HEADER)
    assert h.data_offset("vertex") == len(HEADER) + 2 * 5
    assert h.data_offset("face") == len(HEADER) + 10 + 3 * 14


def test_big_endian_ascii_and_crlf():
    data = b"ply\r\nformat binary_big_endian 1.0\r\nelement vertex 1\r\nproperty float x\r\nend_header\r\n"
    h = parse_header(data + b"\r\n\x00\x00")
    assert h.element("vertex").dtype == np.dtype([("x", ">f4")])
    assert h.header_size == len(data)
    a = parse_header(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty uint8 red\nend_header\n1\n")
    assert not a.is_binary and a.element("vertex").properties[0].dtype == np.dtype("u1")
    with pytest.raises(SplatFormatError, match="binary"):
        a.data_offset("vertex")


def test_list_element_before_has_no_fixed_offset():
    h = parse_header(
        b"ply\nformat binary_little_endian 1.0\nelement face 1\nproperty list uchar int idx\n"
        b"element vertex 1\nproperty float x\nend_header\n"
    )
    with pytest.raises(SplatFormatError, match="list properties"):
        h.data_offset("vertex")
    with pytest.raises(SplatFormatError, match="no element 'nothing'"):
        parse_header(HEADER).data_offset("nothing")


def test_read_header_from_path_and_file(tmp_path):
    path = tmp_path / "a.ply"
    path.write_bytes(HEADER + b"BODY")
    assert read_header(path).header_size == len(HEADER)
    with open(path, "rb") as f:
        f.read(7)
        h = read_header(f)
        assert f.read() == b"BODY" and h.header_size == len(HEADER)


def test_read_header_long_header_spans_reads(tmp_path):
    props = b"".join(b"property float p%d\n" % i for i in range(8000))
    data = b"ply\nformat binary_little_endian 1.0\nelement vertex 0\n" + props + b"end_header\n"
    assert len(data) > 65536
    path = tmp_path / "long.ply"
    path.write_bytes(data)
    assert len(read_header(path).element("vertex").properties) == 8000


def test_read_header_error_names_file(tmp_path):
    path = tmp_path / "bad.ply"
    path.write_bytes(b"PK\x03\x04 zip file")
    with pytest.raises(SplatFormatError, match="bad.ply.*not a PLY file"):
        read_header(path)


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (b"plz\nformat ascii 1.0\nend_header\n", "not a PLY file"),
        (b"", "not a PLY file"),
        (b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n", "no 'end_header'"),
        (b"ply\nformat binary_middle_endian 1.0\nend_header\n", "unsupported format 'binary_middle_endian'"),
        (b"ply\nformat ascii\nend_header\n", "expected 'format TYPE VERSION'"),
        (b"ply\nformat ascii 1.0\nformat ascii 1.0\nend_header\n", "second format line"),
        (b"ply\nelement vertex 1\nformat ascii 1.0\nend_header\n", "element before the format line"),
        (b"ply\nend_header\n", "no format line"),
        (b"ply\nformat ascii 1.0\nelement vertex -1\nend_header\n", "non-negative integer count"),
        (b"ply\nformat ascii 1.0\nelement vertex many\nend_header\n", "non-negative integer count"),
        (b"ply\nformat ascii 1.0\nproperty float x\nend_header\n", "property before any element"),
        (b"ply\nformat ascii 1.0\nelement v 1\nproperty half x\nend_header\n", "unknown type 'half'"),
        (b"ply\nformat ascii 1.0\nelement v 1\nproperty float\nend_header\n", "expected 'property TYPE NAME'"),
        (b"ply\nformat ascii 1.0\nelement v 1\nproperty list uchar x\nend_header\n", "property list"),
        (b"ply\nformat ascii 1.0\nelement v 1\nproperty list float int x\nend_header\n", "integer type"),
        (b"ply\nformat ascii 1.0\nelement v 1\nproperty float x\nproperty int x\nend_header\n", "duplicate"),
        (b"ply\nformat ascii 1.0\nvertex 3\nend_header\n", "unknown keyword 'vertex'"),
        (b"ply\nformat ascii 1.0\ncomment caf\xe9\nend_header\n", "non-ASCII"),
    ],
)
def test_malformed_headers(data, message):
    with pytest.raises(SplatFormatError, match=message):
        parse_header(data)


def test_stream_without_ply_magic_stops_reading():
    stream = io.BytesIO(b"\x00" * (1 << 22))
    with pytest.raises(SplatFormatError, match="not a PLY file"):
        read_header(stream)
    assert stream.tell() <= 1 << 17
