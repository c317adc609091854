"""Streaming: each format's iter_chunks / ChunkWriter against its whole-file reader and writer, and convert."""

from __future__ import annotations

import gzip

import numpy as np
import pytest
import torch

import splatfield as sf
from splatfield.errors import FormatRangeError, SplatFormatError, SplatValidationError
from splatfield.example import random_splats
from splatfield.io import _writing, compressed_ply, ply, spz
from splatfield.io.streaming import convert, iter_chunks, open_writer

pytestmark = pytest.mark.filterwarnings("ignore::splatfield.errors.DataLossWarning")


def _concat(chunks) -> sf.Splats:
    return sf.Splats.concat(list(chunks))


def _labelled(n: int, degree: int, seed: int) -> sf.Splats:
    s = random_splats(n, degree, seed=seed)
    return s.with_extras(label=torch.arange(n, dtype=torch.int32) % 7, weight=torch.rand(n, dtype=torch.float64))


# ---------------------------------------------------------------------------------------------- PLY
@pytest.mark.parametrize("n", [1, 7, 1000, 5000])
def test_ply_chunks_are_the_rows_of_read(tmp_path, n):
    s = _labelled(1003, 2, seed=1)
    ply.write(s, tmp_path / "a.ply")
    chunks = list(ply.iter_chunks(tmp_path / "a.ply", n))
    assert [len(c) for c in chunks[:-1]] == [n] * (len(chunks) - 1) and sum(map(len, chunks)) == 1003
    assert _concat(chunks) == ply.read(tmp_path / "a.ply")
    assert chunks[0].extras["label"].dtype == torch.int32 and chunks[0].extras["weight"].dtype == torch.float64


def test_ply_chunks_of_an_ascii_file(tmp_path):
    s = random_splats(50, 1, seed=2)
    ply.write(s, tmp_path / "bin.ply")
    whole = ply.read(tmp_path / "bin.ply")
    lines = [" ".join(repr(float(v)) for v in row) for row in np.lib.recfunctions.structured_to_unstructured(
        np.fromfile(tmp_path / "bin.ply", dtype=np.dtype([(f"p{i}", "<f4") for i in range(26)]),
                    offset=len((tmp_path / "bin.ply").read_bytes().split(b"end_header\n")[0]) + 11))]
    header = (tmp_path / "bin.ply").read_bytes().split(b"end_header\n")[0].replace(b"binary_little_endian", b"ascii")
    (tmp_path / "a.ply").write_bytes(header + b"end_header\n" + ("\n".join(lines) + "\n").encode())
    assert _concat(ply.iter_chunks(tmp_path / "a.ply", 16)) == ply.read(tmp_path / "a.ply") == whole


def test_ply_chunk_writer_writes_the_file_write_writes(tmp_path):
    s = _labelled(2500, 3, seed=3)
    ply.write(s, tmp_path / "whole.ply")
    with ply.ChunkWriter(tmp_path / "chunks.ply", len(s)) as out:
        for i in range(0, len(s), 700):
            out.append(s[i : i + 700])
    assert (tmp_path / "chunks.ply").read_bytes() == (tmp_path / "whole.ply").read_bytes()


def test_ply_chunk_writer_of_nothing(tmp_path):
    with ply.ChunkWriter(tmp_path / "empty.ply", 0, sh_degree=1):
        pass
    assert len(ply.read(tmp_path / "empty.ply")) == 0 and ply.read(tmp_path / "empty.ply").sh_degree == 1


def test_a_short_or_mismatched_stream_leaves_no_file(tmp_path):
    target = tmp_path / "t.ply"
    target.write_bytes(b"old")
    s = _labelled(100, 0, seed=4)
    with pytest.raises(SplatValidationError, match="99 splats written, 100 announced"), \
            ply.ChunkWriter(target, 100) as out:
        out.append(s[:99])
    with pytest.raises(SplatValidationError, match="extras"), ply.ChunkWriter(target, 100) as out:
        out.append(s[:50])
        out.append(s[50:].without_extras("label"))
    with pytest.raises(SplatValidationError, match="more than the 100"), ply.ChunkWriter(target, 100) as out:
        out.append(s)
        out.append(s[:1])
    bad = s.replace(means=s.means.clone().index_fill_(0, torch.tensor([3]), float("nan")))
    with pytest.raises(SplatValidationError, match="NaN"), ply.ChunkWriter(target, 100) as out:
        out.append(bad)
    assert target.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.ply"]


def test_ply_chunks_report_a_bad_file(tmp_path):
    ply.write(random_splats(600, 0, seed=5), tmp_path / "a.ply")
    data = (tmp_path / "a.ply").read_bytes()
    (tmp_path / "short.ply").write_bytes(data[:-100])
    with pytest.raises(SplatFormatError, match="truncated"):
        next(ply.iter_chunks(tmp_path / "short.ply", 100))
    nan = np.frombuffer(data, np.uint8).copy()
    start = data.index(b"end_header\n") + 11  # records of 17 floats: x of splat 400 made NaN
    nan[start + 400 * 17 * 4 : start + 400 * 17 * 4 + 4] = np.frombuffer(np.float32(np.nan).tobytes(), np.uint8)
    (tmp_path / "nan.ply").write_bytes(nan.tobytes())
    chunks = ply.iter_chunks(tmp_path / "nan.ply", 256)
    assert len(next(chunks)) == 256
    with pytest.raises(SplatFormatError, match="splats 256..511"):
        next(chunks)


# ---------------------------------------------------------------------------------------------- compressed PLY
@pytest.mark.parametrize("degree", [0, 3])
def test_compressed_ply_chunks_and_writer(tmp_path, degree):
    s = random_splats(3000, degree, seed=6)
    compressed_ply.write(s, tmp_path / "whole.compressed.ply")
    whole = compressed_ply.read(tmp_path / "whole.compressed.ply")
    chunks = list(compressed_ply.iter_chunks(tmp_path / "whole.compressed.ply", 300))  # rounded up to 512
    assert [len(c) for c in chunks] == [512] * 5 + [440]
    assert _concat(chunks) == whole
    # one chunk holding the whole scene: write's file; input order kept: the same file whatever the chunks
    with compressed_ply.ChunkWriter(tmp_path / "one.compressed.ply", len(s), degree) as out:
        out.append(s)
    assert (tmp_path / "one.compressed.ply").read_bytes() == (tmp_path / "whole.compressed.ply").read_bytes()
    compressed_ply.write(s, tmp_path / "kept.compressed.ply", morton=False)
    with compressed_ply.ChunkWriter(tmp_path / "parts.compressed.ply", len(s), degree, morton=False) as out:
        for i in range(0, len(s), 768):
            out.append(s[i : i + 768])
    assert (tmp_path / "parts.compressed.ply").read_bytes() == (tmp_path / "kept.compressed.ply").read_bytes()


def test_compressed_ply_writer_needs_whole_chunks(tmp_path):
    s = random_splats(600, 0, seed=7)
    with pytest.raises(ValueError, match="multiple of 256"), \
            compressed_ply.ChunkWriter(tmp_path / "x.compressed.ply", 600, 0) as out:
        out.append(s[:300])
        out.append(s[300:])
    assert not list(tmp_path.iterdir())


# ---------------------------------------------------------------------------------------------- SPZ
@pytest.mark.parametrize("version", [2, 3, 4])
@pytest.mark.parametrize("frame", ["rdf", "as_stored"])
def test_spz_chunks_and_writer(tmp_path, version, frame):
    s = random_splats(2000, 3, seed=8)
    spz.write(s, tmp_path / "whole.spz", version=version, frame=frame)
    whole = spz.read(tmp_path / "whole.spz", frame=frame)
    assert _concat(spz.iter_chunks(tmp_path / "whole.spz", 333, frame=frame)) == whole
    largest = float(s.means.abs().max())
    with spz.ChunkWriter(tmp_path / "chunks.spz", len(s), 3, frame=frame, version=version,
                         largest_coordinate=largest) as out:
        for i in range(0, len(s), 450):
            out.append(s[i : i + 450])
    assert spz.read(tmp_path / "chunks.spz", frame=frame) == whole
    assert spz.read_header(tmp_path / "chunks.spz") == spz.read_header(tmp_path / "whole.spz")


def test_spz_writer_precision_holds_for_every_chunk(tmp_path):
    s = random_splats(10, 0, seed=9)
    far = s.replace(means=s.means + 3000.0)
    with pytest.raises(FormatRangeError), spz.ChunkWriter(tmp_path / "x.spz", 20, 0) as out:  # 12 bits: +-2048
        out.append(s)
        out.append(far)
    with spz.ChunkWriter(tmp_path / "x.spz", 20, 0, largest_coordinate=float(far.means.abs().max())) as out:
        out.append(s)
        out.append(far)
    assert spz.read_header(tmp_path / "x.spz").fractional_bits == 11
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.spz"]  # the stream files are gone


def test_spz_chunks_of_a_truncated_file(tmp_path):
    spz.write(random_splats(3000, 1, seed=10), tmp_path / "a.spz", version=3)
    raw = gzip.decompress((tmp_path / "a.spz").read_bytes())
    (tmp_path / "short.spz").write_bytes(gzip.compress(raw)[:-2000])
    with pytest.raises(SplatFormatError, match="truncated gzip stream"):
        _concat(spz.iter_chunks(tmp_path / "short.spz", 500))


# ---------------------------------------------------------------------------------------------- convert
@pytest.mark.parametrize("target", ["out.ply", "out.spz", "out.compressed.ply", "out.splat"])
def test_convert_streamed_gives_what_load_and_save_give(tmp_path, target):
    s = _labelled(1500, 3, seed=11)
    ply.write(s, tmp_path / "src.ply")
    expected = tmp_path / f"expected_{target}"
    sf.save(s.with_sh_degree(2), expected)
    seen = []
    info = convert(tmp_path / "src.ply", tmp_path / target, sh_degree=2, chunk_size=256,
                   progress=lambda done, total: seen.append((done, total)))
    assert info.count == 1500 and seen[-1] == (1500, 1500)
    if target != "out.compressed.ply":
        assert sf.load(tmp_path / target) == sf.load(expected)
        assert len(seen) == (6 if target != "out.splat" else 1)
    else:  # Morton order per 256-splat chunk: the same splats, in another order, at another precision
        got, want = sf.load(tmp_path / target), sf.load(expected)
        assert len(got) == len(want) and got.sh_degree == 2
        assert torch.allclose(got.means.sort(0).values, want.means.sort(0).values, atol=0.05)


def test_convert_between_streaming_formats_and_back(tmp_path):
    s = random_splats(1200, 1, seed=12)
    spz.write(s, tmp_path / "a.spz")
    convert(tmp_path / "a.spz", tmp_path / "b.ply", chunk_size=300)
    assert ply.read(tmp_path / "b.ply") == spz.read(tmp_path / "a.spz")
    convert(tmp_path / "b.ply", tmp_path / "c.spz", chunk_size=300)
    spz.write(ply.read(tmp_path / "b.ply"), tmp_path / "d.spz")
    assert spz.read(tmp_path / "c.spz") == spz.read(tmp_path / "d.spz")


def test_open_writer_and_iter_chunks_name_the_formats_that_stream(tmp_path):
    sf.save(random_splats(10, 0, seed=13), tmp_path / "a.splat")
    with pytest.raises(SplatFormatError, match="read and written whole"):
        iter_chunks(tmp_path / "a.splat")
    with pytest.raises(SplatFormatError, match="read and written whole"):
        open_writer(tmp_path / "b.sog", 10, 0)
    with pytest.raises(FileNotFoundError):
        convert(tmp_path / "missing.ply", tmp_path / "x.ply")


def test_sub_blocks_inside_a_chunk_change_nothing(tmp_path, monkeypatch):
    s = random_splats(3000, 3, seed=14)
    spz.write(s, tmp_path / "a.spz")
    compressed_ply.write(s, tmp_path / "a.compressed.ply")
    whole_spz, whole_cply = spz.read(tmp_path / "a.spz"), compressed_ply.read(tmp_path / "a.compressed.ply")
    for module in (spz, compressed_ply, _writing):
        monkeypatch.setattr(module, "SUB_BLOCK", 512)
    assert _concat(spz.iter_chunks(tmp_path / "a.spz", 2000)) == whole_spz
    assert _concat(compressed_ply.iter_chunks(tmp_path / "a.compressed.ply", 2000)) == whole_cply
    with compressed_ply.ChunkWriter(tmp_path / "b.compressed.ply", len(s), 3) as out:
        out.append(s)
    assert (tmp_path / "b.compressed.ply").read_bytes() == (tmp_path / "a.compressed.ply").read_bytes()
    with spz.ChunkWriter(tmp_path / "b.spz", len(s), 3, largest_coordinate=float(s.means.abs().max())) as out:
        out.append(s)
    assert spz.read(tmp_path / "b.spz") == whole_spz


@pytest.mark.parametrize("name", ["r.ply", "r.compressed.ply", "r.spz"])
def test_a_range_of_splats_is_those_rows(tmp_path, name):
    s = random_splats(1500, 1, seed=15)
    sf.save(s, tmp_path / name)
    whole = sf.load(tmp_path / name)
    assert _concat(iter_chunks(tmp_path / name, 256, start=300, stop=1100)) == whole[300:1100]
    assert _concat(iter_chunks(tmp_path / name, 1 << 20, start=1000)) == whole[1000:]
    with pytest.raises(ValueError, match="outside the file's 0:1500"):
        next(iter_chunks(tmp_path / name, 256, start=10, stop=1600))
