"""SuperSplat compressed PLY: hand-packed files decode to the documented values, round trips stay within
the bounds implied by the bit depths, Morton order, opacity 1, old 12-float chunks, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import splatfield as sf
from splatfield.errors import SplatFormatError
from splatfield.example import random_splats
from splatfield.io import compressed_ply
from splatfield.morton import morton_order
from splatfield.sh import C0
from splatfield.splats import Splats

CHUNK_FLOATS = [
    "min_x", "min_y", "min_z", "max_x", "max_y", "max_z",
    "min_scale_x", "min_scale_y", "min_scale_z", "max_scale_x", "max_scale_y", "max_scale_z",
    "min_r", "min_g", "min_b", "max_r", "max_g", "max_b",
]


def _file(
    path, chunks: np.ndarray, vertex: np.ndarray, sh: np.ndarray | None = None, chunk_names=CHUNK_FLOATS
) -> None:
    """Write a compressed PLY from raw chunk floats (C, F), vertex words (N, 4) and sh bytes (N, R)."""
    lines = ["ply", "format binary_little_endian 1.0", f"element chunk {len(chunks)}"]
    lines += [f"property float {p}" for p in chunk_names]
    lines += [f"element vertex {len(vertex)}"]
    lines += [f"property uint {p}" for p in ("packed_position", "packed_rotation", "packed_scale", "packed_color")]
    if sh is not None:
        lines += [f"element sh {len(sh)}"] + [f"property uchar f_rest_{i}" for i in range(sh.shape[1])]
    body = chunks.astype("<f4").tobytes() + vertex.astype("<u4").tobytes()
    if sh is not None:
        body += sh.astype(np.uint8).tobytes()
    path.write_bytes(("\n".join(lines) + "\nend_header\n").encode() + body)


def _words(x, y, z, bits=(11, 10, 11)) -> int:
    return (x << (bits[1] + bits[2])) | (y << bits[2]) | z


def test_hand_packed_file_decodes_to_the_layout(tmp_path):
    # chunk: positions in [-1, 3] x [0, 1] x [2, 4], log-scales in [-5, -1], colours in [0.2, 0.6]
    chunk = np.array([[-1, 0, 2, 3, 1, 4, -5, -5, -5, -1, -1, -1, 0.2, 0.2, 0.2, 0.6, 0.6, 0.6]])
    q_rest = 1023  # the largest stored value: (1 - 0.5) * sqrt(2) = 1/sqrt(2)
    vertex = np.array([
        # x at max, y at min, z at 1023/2047; rotation: largest = w (index 0), then x, y, z
        [_words(2047, 0, 1023), (0 << 30) | (512 << 20) | (300 << 10) | 700, _words(0, 1023, 2047),
         (255 << 24) | (0 << 16) | (51 << 8) | 255],
        # rotation with the largest component z (index 3): the rest are w, x, y
        [_words(0, 1023, 0), (3 << 30) | (q_rest << 20) | (511 << 10) | 511, _words(2047, 0, 0), 0],
    ], dtype=np.uint32)
    _file(tmp_path / "a.compressed.ply", chunk, vertex)
    s = compressed_ply.read(tmp_path / "a.compressed.ply", dtype=torch.float64)
    m = s.numpy()
    np.testing.assert_allclose(m["means"], [[3, 0, 2 + 2 * 1023 / 2047], [-1, 1, 2]], atol=1e-6)
    np.testing.assert_allclose(m["log_scales"], [[-5, -1, -1], [-1, -5, -5]], atol=1e-6)
    xyz = [(v / 1023 - 0.5) * math.sqrt(2) for v in (512, 300, 700)]
    np.testing.assert_allclose(m["quats"][0], [math.sqrt(1 - sum(v * v for v in xyz)), *xyz], atol=1e-6)
    r = math.sqrt(2) / 2
    c = (511 / 1023 - 0.5) * math.sqrt(2)
    np.testing.assert_allclose(m["quats"][1], [r, c, c, math.sqrt(1 - r * r - 2 * c * c)], atol=1e-6)
    rgb = 0.2 + 0.4 * np.array([1.0, 0.0, 51 / 255])
    np.testing.assert_allclose(m["sh"][0, 0], (rgb - 0.5) / C0, atol=1e-6)
    assert m["opacity_logits"][0] == np.inf and m["opacity_logits"][1] == -np.inf
    assert s.sh_degree == 0


def test_old_12_float_chunks_store_colours_directly(tmp_path):
    chunk = np.array([[0, 0, 0, 1, 1, 1, -3, -3, -3, -2, -2, -2]])
    vertex = np.array([[0, 0, 0, (255 << 24) | (102 << 16) | (0 << 8) | 128]], dtype=np.uint32)
    _file(tmp_path / "old.compressed.ply", chunk, vertex, chunk_names=CHUNK_FLOATS[:12])
    s = compressed_ply.read(tmp_path / "old.compressed.ply", dtype=torch.float64)
    np.testing.assert_allclose(s.colors.numpy()[0], [1.0, 0.4, 0.0], atol=1e-6)
    np.testing.assert_allclose(s.opacities.numpy(), [128 / 255], atol=1e-9)


def test_sh_bytes_decode_at_bucket_centres_and_ends(tmp_path):
    chunk = np.zeros((1, 18))
    vertex = np.zeros((1, 4), dtype=np.uint32)
    sh = np.zeros((1, 9), dtype=np.uint8)
    sh[0, :4] = [0, 255, 128, 3]  # red coefficients 1..3 and green coefficient 1 (channel-major)
    _file(tmp_path / "sh.compressed.ply", chunk, vertex, sh)
    s = compressed_ply.read(tmp_path / "sh.compressed.ply", dtype=torch.float64)
    assert s.sh_degree == 1
    np.testing.assert_allclose(s.sh[0, 1:, 0].numpy(), [-4.0, 4.0, (128.5 / 256 - 0.5) * 8])
    np.testing.assert_allclose(s.sh[0, 1:, 1].numpy(), [(3.5 / 256 - 0.5) * 8, -4.0, -4.0])


def _chunk_ranges(values: np.ndarray) -> np.ndarray:
    """Per-splat range (max - min) of its chunk of 256, for values (N, D) in file order."""
    n = len(values)
    chunks = np.arange(n) // 256
    lo = np.stack([values[chunks == c].min(0) for c in range(chunks[-1] + 1)])
    hi = np.stack([values[chunks == c].max(0) for c in range(chunks[-1] + 1)])
    return (hi - lo)[chunks]


@pytest.mark.parametrize("morton", [True, False])
def test_round_trip_within_quantisation_bounds(tmp_path, morton):
    s = random_splats(1000, sh_degree=3, seed=1)
    path = tmp_path / "r.compressed.ply"
    compressed_ply.write(s, path, morton=morton)
    r = compressed_ply.read(path, dtype=torch.float64)
    order = morton_order(s.means.numpy().astype(np.float64)) if morton else np.arange(len(s))
    e = s[torch.from_numpy(order)].to(dtype=torch.float64).numpy()
    m = r.numpy()
    # an 11-10-11 word quantises a chunk's range into 2047 / 1023 / 2047 steps: error <= half a step
    steps = np.array([2047, 1023, 2047])
    for field in ("means", "log_scales"):
        bound = _chunk_ranges(e[field]) / steps / 2 + 1e-6
        assert (np.abs(m[field] - e[field]) <= bound).all(), field
    rgb = e["sh"][:, 0] * C0 + 0.5
    assert (np.abs(r.colors.numpy() - rgb) <= _chunk_ranges(rgb) / 255 / 2 + 1e-6).all()
    assert np.abs(r.opacities.numpy() - s[torch.from_numpy(order)].opacities.numpy()).max() <= 0.5 / 255 + 1e-7
    # SH bytes are truncated, read back at bucket centres: |error| <= half of 8/256 inside (-4, 4)
    assert np.abs(m["sh"][:, 1:] - e["sh"][:, 1:]).max() <= 4 / 256 + 1e-6
    # smallest three: 10 bits over [-1/sqrt 2, 1/sqrt 2] per component, the largest rebuilt from them
    q, qe = r.unit_quats.numpy(), s[torch.from_numpy(order)].unit_quats.numpy().astype(np.float64)
    q = q * np.sign((q * qe).sum(-1, keepdims=True))
    assert np.abs(q - qe).max() <= 2.5e-3


def test_morton_order_makes_chunks_compact(tmp_path):
    s = random_splats(4096, seed=2)
    compressed_ply.write(s, tmp_path / "m.compressed.ply")
    compressed_ply.write(s, tmp_path / "k.compressed.ply", morton=False)
    m = compressed_ply.read(tmp_path / "m.compressed.ply")
    k = compressed_ply.read(tmp_path / "k.compressed.ply")
    # random points fill the cube: kept in order, every chunk spans it; in Morton order a chunk holds 1/16
    # of the points, though its boxes straddle octree cells
    volume = lambda x: _chunk_ranges(x.means.numpy()).prod(-1).mean()  # noqa: E731
    assert volume(m) < volume(k) / 4


def test_opacity_one_and_zero(tmp_path):
    s = random_splats(5, seed=3)
    s.opacity_logits[:] = torch.tensor([math.inf, -math.inf, 30.0, -30.0, 0.0])
    compressed_ply.write(s, tmp_path / "o.compressed.ply", morton=False)
    r = compressed_ply.read(tmp_path / "o.compressed.ply")
    logits = r.opacity_logits.numpy()
    assert not np.isnan(logits).any()
    assert logits[0] == np.inf and logits[2] == np.inf and logits[1] == -np.inf and logits[3] == -np.inf
    assert r.opacities.numpy()[0] == 1.0 and abs(logits[4]) < 0.02
    r.validate()


def test_empty_and_partial_chunks(tmp_path):
    compressed_ply.write(Splats.empty(sh_degree=2), tmp_path / "e.compressed.ply")
    assert len(compressed_ply.read(tmp_path / "e.compressed.ply")) == 0
    s = random_splats(257, sh_degree=1, seed=4)
    compressed_ply.write(s, tmp_path / "p.compressed.ply")
    r = sf.load(tmp_path / "p.compressed.ply")
    assert len(r) == 257 and r.sh_degree == 1


def test_save_and_load_dispatch(tmp_path):
    s = random_splats(300, seed=5)
    sf.save(s, tmp_path / "d.compressed.ply")
    assert sf.io.detect_format(tmp_path / "d.compressed.ply") == "compressed_ply"
    assert len(sf.load(tmp_path / "d.compressed.ply")) == 300


def test_tiny_sh3_shared_file(shared_scene):
    s = compressed_ply.read(shared_scene("tiny_sh3.compressed.ply"))
    assert len(s) == 64 and s.sh_degree == 3
    assert s.sh[:, 1:].abs().max() <= 4
    assert s.sh[:, 1:].abs().sum() > 0
    np.testing.assert_allclose(s.unit_quats.norm(dim=-1).numpy(), 1, atol=1e-6)
    assert not torch.isnan(s.opacity_logits).any()


def test_biker_shared_file(shared_scene):
    s = compressed_ply.read(shared_scene("biker.compressed.ply"))
    assert len(s) == 152_746 and s.sh_degree == 0
    assert torch.isfinite(s.means).all() and torch.isfinite(s.log_scales).all()


def test_truncated_body(tmp_path):
    path = tmp_path / "t.compressed.ply"
    _file(path, np.zeros((2, 18)), np.zeros((300, 4), dtype=np.uint32))
    path.write_bytes(path.read_bytes()[:-5])
    with pytest.raises(SplatFormatError, match="truncated.*'vertex'"):
        compressed_ply.read(path)


def test_too_few_chunks(tmp_path):
    path = tmp_path / "c.compressed.ply"
    _file(path, np.zeros((1, 18)), np.zeros((300, 4), dtype=np.uint32))
    with pytest.raises(SplatFormatError, match="300 splats need 2 chunks"):
        compressed_ply.read(path)


def test_sh_element_of_wrong_size(tmp_path):
    path = tmp_path / "s.compressed.ply"
    _file(path, np.zeros((1, 18)), np.zeros((4, 4), dtype=np.uint32), np.zeros((3, 9), dtype=np.uint8))
    with pytest.raises(SplatFormatError, match="3 records for 4 splats"):
        compressed_ply.read(path)
    _file(path, np.zeros((1, 18)), np.zeros((4, 4), dtype=np.uint32), np.zeros((4, 10), dtype=np.uint8))
    with pytest.raises(SplatFormatError, match="10 f_rest properties"):
        compressed_ply.read(path)


def test_missing_elements_and_properties(tmp_path):
    path = tmp_path / "m.compressed.ply"
    path.write_bytes(
        b"ply\nformat binary_little_endian 1.0\nelement vertex 0\nproperty uint packed_position\nend_header\n"
    )
    with pytest.raises(SplatFormatError, match="no 'chunk' element"):
        compressed_ply.read(path)
    _file(path, np.zeros((1, 6)), np.zeros((1, 4), dtype=np.uint32), chunk_names=CHUNK_FLOATS[:6])
    with pytest.raises(SplatFormatError, match="lacks min_scale_x"):
        compressed_ply.read(path)


def test_non_binary_and_non_ply(tmp_path):
    path = tmp_path / "a.compressed.ply"
    path.write_bytes(b"ply\nformat ascii 1.0\nelement chunk 0\nelement vertex 0\nend_header\n")
    with pytest.raises(SplatFormatError, match="binary_little_endian"):
        compressed_ply.read(path)
    path.write_bytes(b"NGSP\x04\x00\x00\x00")
    with pytest.raises(SplatFormatError, match="not a PLY"):
        compressed_ply.read(path)
