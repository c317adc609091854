"""Niantic SPZ: files built here byte by byte from the specification (v1-v4) decode to the documented
values, round trips stay within the bit-depth bounds, the RUB <-> RDF frame conversion preserves
covariances and SH colours, the shared biker pair agrees, and bad input fails with SplatFormatError."""

from __future__ import annotations

import gzip
import math
import struct

import numpy as np
import pytest
import torch
import zstandard
from scipy.spatial import cKDTree

import splatfield as sf
from splatfield.errors import FormatRangeError, SplatFormatError
from splatfield.example import random_splats
from splatfield.io import compressed_ply, spz
from splatfield.sh import eval_sh
from splatfield.splats import Splats

MAGIC = b"NGSP"
F = np.diag([1.0, -1.0, -1.0])


# ------------------------------------------------------------------ a small independent SPZ builder
def _streams(n: int, degree: int, version: int, seed: int = 0) -> dict[str, np.ndarray]:
    """Random raw attribute bytes for n splats (positions as 24-bit integers, rotations per version)."""
    rng = np.random.default_rng(seed)
    quats = rng.normal(size=(n, 4))
    quats /= np.linalg.norm(quats, axis=1, keepdims=True)  # (x, y, z, w) as SPZ stores them
    return {
        "fixed": rng.integers(-(1 << 23), 1 << 23, size=(n, 3)),
        "alphas": rng.integers(0, 256, size=n),
        "colors": rng.integers(0, 256, size=(n, 3)),
        "scales": rng.integers(0, 256, size=(n, 3)),
        "quats": quats,
        "sh": rng.integers(0, 256, size=(n, (degree + 1) ** 2 - 1, 3)),
    }


def _pack_quat(q: np.ndarray, version: int) -> bytes:
    """One quaternion (x, y, z, w) in the version's rotation encoding, written out component by component."""
    if version < 3:
        q = q if q[3] >= 0 else -q
        return bytes(int(round(c * 127.5 + 127.5)) for c in q[:3])
    largest = int(np.argmax(np.abs(q)))
    q = q if q[largest] >= 0 else -q
    word = largest
    for i in range(4):
        if i != largest:
            word = (word << 10) | (int(q[i] < 0) << 9) | int(round(abs(q[i]) / math.sqrt(0.5) * 511))
    return struct.pack("<I", word)


def _raw_streams(st: dict[str, np.ndarray], version: int) -> list[bytes]:
    fixed = st["fixed"] & 0xFFFFFF
    if version == 1:
        positions = (st["fixed"] / 4096.0).astype("<f2").tobytes()
    else:
        positions = np.stack([fixed & 0xFF, (fixed >> 8) & 0xFF, fixed >> 16], -1).astype(np.uint8).tobytes()
    return [
        positions,
        st["alphas"].astype(np.uint8).tobytes(),
        st["colors"].astype(np.uint8).tobytes(),
        st["scales"].astype(np.uint8).tobytes(),
        b"".join(_pack_quat(q, version) for q in st["quats"]),
        st["sh"].astype(np.uint8).tobytes(),
    ]


def _legacy_file(st, version: int, degree: int, n: int | None = None, trailer: bytes = b"") -> bytes:
    n = len(st["alphas"]) if n is None else n
    header = MAGIC + struct.pack("<IIBBBB", version, n, degree, 12, 0, 0)
    return gzip.compress(header + b"".join(_raw_streams(st, version)) + trailer)


def _v4_file(st, degree: int, n: int | None = None, flags: int = 0, extension: bytes = b"") -> bytes:
    n = len(st["alphas"]) if n is None else n
    streams = [s for s in _raw_streams(st, 4) if s]
    frames = [zstandard.ZstdCompressor().compress(s) for s in streams]
    toc_offset = 32 + len(extension)
    header = MAGIC + struct.pack("<IIBBBBI", 4, n, degree, 12, flags, len(streams), toc_offset) + bytes(12)
    toc = b"".join(struct.pack("<QQ", len(f), len(s)) for f, s in zip(frames, streams, strict=True))
    return header + extension + toc + b"".join(frames)


def _expected(st: dict[str, np.ndarray], version: int) -> dict[str, np.ndarray]:
    """What a reader must return, frame as stored, from the specification's formulas."""
    q = st["quats"] * np.where(st["quats"][:, 3:] < 0, -1, 1)
    if version == 1:
        means = (st["fixed"] / 4096.0).astype(np.float16).astype(np.float64)
    else:
        means = st["fixed"] / 4096.0
    with np.errstate(divide="ignore"):
        a = st["alphas"] / 255.0
        logits = np.log(a) - np.log1p(-a)
    sh = np.concatenate([((st["colors"] / 255.0 - 0.5) / 0.15)[:, None], (st["sh"] - 128) / 128.0], axis=1)
    if version < 3:  # x, y, z bytes are exact; w follows from them
        xyz = np.round(q[:, :3] * 127.5 + 127.5) / 127.5 - 1
        q = np.concatenate([xyz, np.sqrt(np.maximum(0, 1 - (xyz * xyz).sum(-1, keepdims=True)))], axis=1)
    return {
        "means": means, "opacity_logits": logits, "log_scales": st["scales"] / 16.0 - 10.0, "sh": sh,
        "quats": q[:, [3, 0, 1, 2]],
    }


def _check(s: Splats, e: dict[str, np.ndarray], quat_tol: float) -> None:
    m = s.numpy()
    np.testing.assert_allclose(m["means"], e["means"], atol=1e-9)
    np.testing.assert_array_equal(m["opacity_logits"], e["opacity_logits"])
    np.testing.assert_allclose(m["log_scales"], e["log_scales"], atol=1e-12)
    np.testing.assert_allclose(m["sh"], e["sh"], atol=1e-12)
    q = m["quats"] * np.sign((m["quats"] * e["quats"]).sum(-1, keepdims=True))
    assert np.abs(q - e["quats"]).max() < quat_tol


@pytest.mark.parametrize("version", [1, 2, 3])
@pytest.mark.parametrize("degree", [0, 1, 3])
def test_read_legacy_versions(tmp_path, version, degree):
    st = _streams(50, degree, version)
    path = tmp_path / "a.spz"
    path.write_bytes(_legacy_file(st, version, degree))
    s = spz.read(path, frame="as_stored", dtype=torch.float64)
    assert len(s) == 50 and s.sh_degree == degree
    # v1-2 decode exactly to the stored bytes; v3 keeps 9 bits plus a sign of the three smallest
    _check(s, _expected(st, version), quat_tol=1e-12 if version < 3 else 2e-3)


@pytest.mark.parametrize("degree", [0, 2])
def test_read_v4_built_from_the_spec(tmp_path, degree):
    st = _streams(40, degree, 4, seed=1)
    path = tmp_path / "a.spz"
    path.write_bytes(_v4_file(st, degree))
    s = spz.read(path, frame="as_stored", dtype=torch.float64)
    _check(s, _expected(st, 4), quat_tol=2e-3)


def test_v4_degree_4_is_read_to_degree_3_and_extensions_are_skipped(tmp_path):
    st = _streams(10, 4, 4, seed=2)
    path = tmp_path / "a.spz"
    path.write_bytes(_v4_file(st, 4, flags=spz.FLAG_EXTENSIONS, extension=struct.pack("<II", 7, 0)))
    with pytest.warns(UserWarning) as record:
        s = spz.read(path, frame="as_stored", dtype=torch.float64)
    messages = [str(w.message) for w in record]
    assert any("extension records" in m for m in messages) and any("degree 4" in m for m in messages)
    assert s.sh_degree == 3
    np.testing.assert_allclose(s.sh[:, 1:].numpy(), (st["sh"][:, :15] - 128) / 128.0)


# ------------------------------------------------------------------ round trips
@pytest.mark.parametrize("version", [2, 3, 4])
def test_round_trip_within_quantisation_bounds(tmp_path, version):
    s = random_splats(2000, sh_degree=3, seed=3, extent=20.0, log_scale_range=(-6, 0))
    path = tmp_path / "r.spz"
    spz.write(s, path, version=version)
    r = spz.read(path, dtype=torch.float64)
    e = s.to(dtype=torch.float64)
    def err(a, b) -> float:
        return (a - b).abs().max().item()

    assert err(r.means, e.means) <= 0.5 / 4096 + 1e-6  # 12 fraction bits
    assert err(r.log_scales, e.log_scales) <= 0.5 / 16 + 1e-6
    assert err(r.opacities, e.opacities) <= 0.5 / 255 + 1e-9
    inside = (e.sh[:, 0].abs() < 3.3).all(-1)  # colour bytes clamp past (255 - 127.5) / (0.15 * 255)
    assert err(r.sh[inside, 0], e.sh[inside, 0]) <= 0.5 / (0.15 * 255) + 1e-6
    # 8-bit SH rounded to multiples of 8 (band 1, 5 bits) and 16 (bands 2-3, 4 bits), in steps of 1/128
    assert err(r.sh[:, 1:4], e.sh[:, 1:4]) <= (4 + 0.5) / 128 + 1e-6
    assert err(r.sh[:, 4:], e.sh[:, 4:]) <= (8 + 0.5) / 128 + 1e-6
    # v3+: 9 bits per smallest component, half a step of sqrt(1/2) / 511 each. v2: x, y, z in steps of
    # 1/127.5, so |xyz|^2 is off by up to 2 * sqrt(3) / 255 and w = sqrt(1 - |xyz|^2) by up to its root
    q, qe = r.unit_quats.numpy(), e.unit_quats.numpy()
    q *= np.sign((q * qe).sum(-1, keepdims=True))
    assert np.abs(q - qe).max() <= (math.sqrt(2 * math.sqrt(3) / 255) if version == 2 else 2.5e-3)
    if version >= 3:
        rel = (r.covariances - e.covariances).norm(dim=(1, 2)) / e.covariances.norm(dim=(1, 2))
        assert rel.max() < 0.15  # dominated by the log-scale step: exp(2 * 1/32) - 1 = 6.5% per axis


def test_sh_bits_options_quantise_to_buckets(tmp_path):
    s = random_splats(200, sh_degree=2, seed=4, higher_sh_std=0.5)
    spz.write(s, tmp_path / "a.spz", sh1_bits=8, sh_rest_bits=2, frame="as_stored")
    r = spz.read(tmp_path / "a.spz", frame="as_stored")
    band1, rest = (r.sh[:, 1:4] * 128 + 128).round(), (r.sh[:, 4:] * 128 + 128).round()
    inside = s.sh[:, 1:4].abs() < 0.98  # the 8-bit range ends at (255 - 128) / 128
    assert (r.sh[:, 1:4] - s.sh[:, 1:4])[inside].abs().max() <= 0.5 / 128 + 1e-6
    assert ((rest % 64 == 0) | (rest == 255)).all() and not (band1 % 2 == 0).all()


def test_opacity_one_and_zero(tmp_path):
    s = random_splats(4, seed=5)
    s.opacity_logits[:] = torch.tensor([math.inf, -math.inf, 50.0, 0.0])
    spz.write(s, tmp_path / "o.spz")
    r = spz.read(tmp_path / "o.spz")
    logits = r.opacity_logits.numpy()
    assert logits[0] == np.inf and logits[1] == -np.inf and logits[2] == np.inf and not np.isnan(logits).any()
    assert r.opacities[0] == 1.0
    r.validate()


def test_empty_and_dispatch(tmp_path):
    sf.save(Splats.empty(sh_degree=1), tmp_path / "e.spz")
    assert len(sf.load(tmp_path / "e.spz")) == 0
    spz.write(random_splats(3), tmp_path / "g.spz", version=3)
    assert sf.io.detect_format(tmp_path / "g.spz") == "spz"
    assert len(sf.load(tmp_path / "g.spz", frame="as_stored")) == 3


def test_header_fields(tmp_path):
    spz.write(random_splats(7, sh_degree=1), tmp_path / "h.spz", antialiased=True, fractional_bits=10)
    data = (tmp_path / "h.spz").read_bytes()
    magic, version, n, degree, bits, flags, streams, toc = struct.unpack_from("<4sIIBBBBI", data)
    assert (magic, version, n, degree, bits, flags, streams, toc) == (MAGIC, 4, 7, 1, 10, 1, 6, 32)
    assert data[20:32] == bytes(12)


def test_write_rejects_bad_options_and_far_positions(tmp_path):
    s = random_splats(3)
    with pytest.raises(ValueError, match="version 5"):
        spz.write(s, tmp_path / "a.spz", version=5)
    with pytest.raises(ValueError, match="frame"):
        spz.write(s, tmp_path / "a.spz", frame="rub")
    with pytest.raises(ValueError, match="fractional_bits must be in 0..23"):
        spz.write(s, tmp_path / "a.spz", fractional_bits=24)
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------ frames
def test_flip_preserves_covariance_and_sh_colour():
    s = random_splats(500, sh_degree=3, seed=6, higher_sh_std=0.5).to(dtype=torch.float64)
    m = s.numpy()
    means, quats, sh = spz.flip_frame(m["means"], m["quats"], m["sh"])
    flipped = Splats.from_numpy(means=means, quats=quats, log_scales=m["log_scales"],
                                opacity_logits=m["opacity_logits"], sh=sh, dtype=torch.float64)
    # the world turned by F = diag(1, -1, -1): Sigma -> F Sigma F, x -> F x
    np.testing.assert_allclose(flipped.covariances.numpy(), F @ s.covariances.numpy() @ F, atol=1e-12)
    np.testing.assert_allclose(flipped.means.numpy(), m["means"] @ F, atol=0)
    # seen along F d, a flipped splat shows the colour the original shows along d
    dirs = torch.nn.functional.normalize(torch.randn(500, 3, dtype=torch.float64), dim=-1)
    np.testing.assert_allclose(
        eval_sh(flipped.sh, dirs @ torch.from_numpy(F)).numpy(), eval_sh(s.sh, dirs).numpy(), atol=1e-12
    )
    # and the flip is its own inverse
    back = spz.flip_frame(means, quats, sh)
    for a, b in zip(back, (m["means"], m["quats"], m["sh"]), strict=True):
        np.testing.assert_array_equal(a, b)


def test_sh_signs_follow_the_basis():
    d = torch.nn.functional.normalize(torch.tensor([[0.3, 0.5, 0.8]], dtype=torch.float64), dim=-1)
    from splatfield.sh import sh_basis

    ratio = (sh_basis(3, d * torch.tensor([1.0, -1.0, -1.0])) / sh_basis(3, d))[0, 1:]
    np.testing.assert_allclose(ratio.numpy(), spz.SH_FLIP_SIGNS, atol=1e-12)


def test_read_and_write_frames(tmp_path):
    s = random_splats(300, sh_degree=1, seed=7)
    spz.write(s, tmp_path / "rdf.spz")
    spz.write(s, tmp_path / "raw.spz", frame="as_stored")
    as_rdf = spz.read(tmp_path / "rdf.spz").numpy()
    stored = spz.read(tmp_path / "rdf.spz", frame="as_stored")
    raw = spz.read(tmp_path / "raw.spz", frame="as_stored")
    # position rounding is symmetric, so quantising the flipped splats and flipping back equals quantising
    # them; SH buckets round ties upwards, so a flipped coefficient may land one bucket (8/128) away
    np.testing.assert_array_equal(as_rdf["means"], raw.means.numpy())
    np.testing.assert_array_equal(as_rdf["sh"][:, 0], raw.sh[:, 0].numpy())
    np.testing.assert_allclose(as_rdf["sh"], raw.sh.numpy(), atol=8 / 128 + 1e-6)
    q, q_raw = as_rdf["quats"], raw.quats.numpy()
    np.testing.assert_array_equal(q * np.sign((q * q_raw).sum(-1, keepdims=True)), q_raw)  # up to -q ~ q
    np.testing.assert_array_equal(stored.means.numpy(), raw.means.numpy() @ F)
    np.testing.assert_allclose(stored.covariances.numpy(), F @ raw.covariances.numpy() @ F, atol=1e-7)
    with pytest.raises(ValueError, match="frame"):
        spz.read(tmp_path / "rdf.spz", frame="RUB")


def test_biker_spz_matches_compressed_ply(shared_scene):
    """The shared pair: the SPZ in RUB, read into RDF, matches the compressed PLY splat by splat."""
    a = spz.read(shared_scene("biker.spz"), dtype=torch.float64)
    b = compressed_ply.read(shared_scene("biker.compressed.ply"), dtype=torch.float64)
    assert len(a) == len(b) == 152_746 and a.sh_degree == b.sh_degree == 0
    A, B = a.numpy(), b.numpy()

    def features(m):  # each attribute scaled by its quantisation step
        alpha = 1 / (1 + np.exp(-m["opacity_logits"]))
        scaled = [m["means"] / 2e-4, m["sh"][:, 0] / 0.02, m["log_scales"] / 0.05, alpha[:, None] / 0.01]
        return np.concatenate(scaled, axis=1)

    # orders differ: match each SPZ splat to the most similar of its 8 nearest compressed-PLY splats
    # (for a random fifth of the SPZ splats, to keep the test fast)
    pick = np.random.default_rng(0).choice(len(a), len(a) // 5, replace=False)
    a, A = a[torch.from_numpy(pick)], {k: v[pick] for k, v in A.items()}
    _, near = cKDTree(B["means"]).query(A["means"], k=8)
    cost = np.linalg.norm(features(A)[:, None] - features(B)[near], axis=-1)
    match = near[np.arange(len(near)), cost.argmin(1)]
    assert len(np.unique(match)) > 0.999 * len(a)
    bm = b[torch.from_numpy(match)]
    pos = np.abs(A["means"] - bm.means.numpy())
    assert np.percentile(pos, 99.9) < 1.5e-4 and np.median(pos) < 1e-4  # SPZ: 1/8192 per axis
    dc = np.abs(A["sh"][:, 0] - bm.sh[:, 0].numpy())
    assert np.percentile(dc, 99.9) < 0.014  # SPZ: half of 1 / (0.15 * 255) = 0.013
    assert np.median(np.abs(A["log_scales"] - bm.log_scales.numpy())) < 0.02
    assert np.percentile((a.opacities - bm.opacities).abs().numpy(), 99.9) < 1e-6
    rot = np.linalg.norm(a.rotations.numpy() - bm.rotations.numpy(), axis=(1, 2))
    rel = ((a.covariances - bm.covariances).norm(dim=(1, 2)) / bm.covariances.norm(dim=(1, 2))).numpy()
    assert np.median(rel) < 0.04 and np.percentile(rel, 99) < 0.08
    assert np.percentile(rot, 99) < 0.01  # both keep ~10 bits per quaternion component
    # without the frame conversion the scene does not line up at all
    stored = spz.read(shared_scene("biker.spz"), frame="as_stored").means.numpy()
    assert np.median(cKDTree(B["means"]).query(stored)[0]) > 0.1


# ------------------------------------------------------------------ bad input
@pytest.fixture
def v4_bytes() -> bytes:
    return _v4_file(_streams(30, 1, 4, seed=8), 1)


def _read_bytes(tmp_path, data: bytes):
    path = tmp_path / "bad.spz"
    path.write_bytes(data)
    return spz.read(path)


def test_bad_magic_and_versions(tmp_path, v4_bytes):
    with pytest.raises(SplatFormatError, match="not an SPZ file"):
        _read_bytes(tmp_path, b"PLY!" + v4_bytes[4:])
    with pytest.raises(SplatFormatError, match="magic"):
        _read_bytes(tmp_path, gzip.compress(b"XXXX" + bytes(12)))
    with pytest.raises(SplatFormatError, match="unsupported SPZ version 5"):
        _read_bytes(tmp_path, v4_bytes[:4] + struct.pack("<I", 5) + v4_bytes[8:])
    with pytest.raises(SplatFormatError, match="version 3 with an uncompressed header"):
        _read_bytes(tmp_path, v4_bytes[:4] + struct.pack("<I", 3) + v4_bytes[8:])
    with pytest.raises(SplatFormatError, match="version 4 in a gzip file"):
        _read_bytes(tmp_path, gzip.compress(MAGIC + struct.pack("<IIBBBB", 4, 0, 0, 12, 0, 0)))
    with pytest.raises(SplatFormatError, match="SH degree 5"):
        _read_bytes(tmp_path, v4_bytes[:12] + b"\x05" + v4_bytes[13:])
    with pytest.raises(SplatFormatError, match="fractional bits"):
        _read_bytes(tmp_path, v4_bytes[:13] + b"\x1e" + v4_bytes[14:])


@pytest.mark.parametrize("cut", [3, 20, 40, 100, -1])
def test_truncated_v4(tmp_path, v4_bytes, cut):
    with pytest.raises(SplatFormatError, match="truncated|table of contents|not an SPZ|corrupt|decompresses"):
        _read_bytes(tmp_path, v4_bytes[:cut])


def test_v4_header_promising_more_points(tmp_path, v4_bytes):
    # the table of contents no longer matches the count
    with pytest.raises(SplatFormatError, match="stream 0 holds 270 bytes.*need 9000"):
        _read_bytes(tmp_path, v4_bytes[:8] + struct.pack("<I", 1000) + v4_bytes[12:])
    # a count of 2^32 - 1 with a table of contents that agrees: the streams run short, nothing is allocated
    n = 0xFFFFFFFF
    st = _streams(1, 1, 4)
    sizes = [9 * n, n, 3 * n, 3 * n, 4 * n, 9 * n]
    frames = [zstandard.ZstdCompressor().compress(s) for s in _raw_streams(st, 4)]
    header = MAGIC + struct.pack("<IIBBBBI", 4, n, 1, 12, 0, 6, 32) + bytes(12)
    toc = b"".join(struct.pack("<QQ", len(f), s) for f, s in zip(frames, sizes, strict=True))
    with pytest.raises(SplatFormatError, match="stream 0 decompresses to 9 bytes"):
        _read_bytes(tmp_path, header + toc + b"".join(frames))


def test_v4_structure_errors(tmp_path, v4_bytes):
    with pytest.raises(SplatFormatError, match="5 streams, expected 6"):
        _read_bytes(tmp_path, v4_bytes[:15] + b"\x05" + v4_bytes[16:])
    with pytest.raises(SplatFormatError, match="table of contents"):
        _read_bytes(tmp_path, v4_bytes[:16] + struct.pack("<I", 10**6) + v4_bytes[20:])
    with pytest.raises(SplatFormatError, match="bytes after the last stream"):
        _read_bytes(tmp_path, v4_bytes + b"\x00")


def test_corrupt_zstd(tmp_path, v4_bytes):
    data = bytearray(v4_bytes)
    start = 32 + 6 * 16
    data[start : start + 8] = b"\xff" * 8  # the first frame's magic and header
    with pytest.raises(SplatFormatError, match="stream 0: corrupt zstd data"):
        _read_bytes(tmp_path, bytes(data))


def test_legacy_bad_input(tmp_path):
    st = _streams(30, 1, 3, seed=9)
    good = _legacy_file(st, 3, 1)
    with pytest.raises(SplatFormatError, match="promises 31 splats"):
        _read_bytes(tmp_path, _legacy_file(st, 3, 1, n=31))
    with pytest.raises(SplatFormatError, match="promises 4294967295 splats"):
        _read_bytes(tmp_path, _legacy_file(st, 3, 1, n=0xFFFFFFFF))
    with pytest.raises(SplatFormatError, match="more than the"):
        _read_bytes(tmp_path, _legacy_file(st, 3, 1, n=1, trailer=bytes(2 << 20)))
    with pytest.raises(SplatFormatError, match="truncated gzip"):
        _read_bytes(tmp_path, good[: len(good) // 2])
    with pytest.raises(SplatFormatError, match="less than a header"):
        _read_bytes(tmp_path, gzip.compress(MAGIC + b"\x03"))
    corrupt = bytearray(good)
    corrupt[-8] ^= 0xFF  # the CRC
    with pytest.raises(SplatFormatError, match="corrupt gzip"):
        _read_bytes(tmp_path, bytes(corrupt))
    corrupt = bytearray(good)
    corrupt[20:30] = b"\xff" * 10  # deflate data
    with pytest.raises(SplatFormatError, match="corrupt gzip|truncated"):
        _read_bytes(tmp_path, bytes(corrupt))


# ------------------------------------------------------------------ position range: fractional bits
def _scaled(s: Splats, factor: float) -> Splats:
    return s.replace(means=s.means * factor)


def _header_bits(path) -> int:
    return spz.read_header(path).fractional_bits


@pytest.mark.parametrize(("largest", "bits"), [(0.0, 12), (2047.0, 12), (2048.0, 11), (6000.0, 10),
                                               (8_000_000.0, 0)])
def test_fractional_bits_follow_the_scene_extent(tmp_path, largest, bits):
    s = random_splats(50, seed=11)
    s = _scaled(s, largest / float(s.means.abs().max())) if largest else Splats.empty()
    path = tmp_path / "a.spz"
    spz.write(s, path)
    assert _header_bits(path) == bits
    # the reader decodes with the header's bits: positions within half a step of 2^-bits
    err = (spz.read(path, dtype=torch.float64).means - s.means.double()).abs().numpy().max(initial=0.0)
    assert err <= 0.5 / (1 << bits) * (1 + 1e-6)


def test_small_scenes_keep_the_reference_default_bytes(tmp_path):
    s = random_splats(300, sh_degree=1, seed=12)
    spz.write(s, tmp_path / "auto.spz")
    spz.write(s, tmp_path / "twelve.spz", fractional_bits=spz.DEFAULT_FRACTIONAL_BITS)
    assert (tmp_path / "auto.spz").read_bytes() == (tmp_path / "twelve.spz").read_bytes()


@pytest.mark.parametrize("version", [2, 3, 4])
def test_forced_fractional_bits_are_written_and_honoured(tmp_path, version):
    s = random_splats(200, seed=13, extent=3.0)
    path = tmp_path / "a.spz"
    spz.write(s, path, version=version, fractional_bits=20)
    assert spz.read_header(path) == spz.SpzHeader(version, 200, 0, 20, 0)
    assert (spz.read(path, dtype=torch.float64).means - s.means.double()).abs().max() <= 0.5 / (1 << 20) + 1e-7


def test_positions_beyond_the_forced_or_any_range_are_a_typed_error(tmp_path):
    far = _scaled(random_splats(20, seed=14), 1.0)
    far = far.replace(means=far.means + torch.tensor([3000.0, 0, 0]))
    with pytest.raises(FormatRangeError, match=r"beyond the \+-2,048 that SPZ holds with 12 fractional bits; "
                                               r"at most 11 fit"):
        spz.write(far, tmp_path / "a.spz", fractional_bits=12)
    huge = far.replace(means=far.means * 3000)
    with pytest.raises(FormatRangeError, match="beyond SPZ's 24-bit fixed-point range"):
        spz.write(huge, tmp_path / "a.spz")
    assert list(tmp_path.iterdir()) == []


def test_read_header_of_every_version_without_reading_the_streams(tmp_path):
    s = random_splats(30, sh_degree=2, seed=15)
    for version in (2, 3, 4):
        spz.write(s, tmp_path / f"v{version}.spz", version=version, antialiased=True)
        assert spz.read_header(tmp_path / f"v{version}.spz") == spz.SpzHeader(version, 30, 2, 12, 1)
    data = (tmp_path / "v3.spz").read_bytes()
    (tmp_path / "cut.spz").write_bytes(data[: len(data) // 2])  # the header survives, the streams do not
    assert spz.read_header(tmp_path / "cut.spz").count == 30
    (tmp_path / "tiny.spz").write_bytes(data[:12])
    with pytest.raises(SplatFormatError, match="less than a header"):
        spz.read_header(tmp_path / "tiny.spz")


def test_splat_transform_reads_our_fractional_bits(tmp_path, splat_transform):
    import subprocess

    s = random_splats(500, seed=16, extent=1.0)
    s = s.replace(means=s.means * 9000.0)  # |x| up to ~9000: 9 bits
    path = tmp_path / "far.spz"
    spz.write(s, path, frame="as_stored")  # splat-transform keeps SPZ coordinates as stored
    assert _header_bits(path) == 9
    subprocess.run([str(splat_transform), "-w", "-q", str(path), str(tmp_path / "back.ply")], check=True,
                   capture_output=True, timeout=300)
    back = sf.load(tmp_path / "back.ply")
    assert (back.means.double() - s.means.double()).abs().max() <= 0.5 / (1 << 9) + 1e-3
