"""Interoperability with @playcanvas/splat-transform (3.7), a real client.

Both directions: files we write are converted by splat-transform to a graphdeco .ply, which is parsed here
with a few lines of numpy (independent of our readers) and compared with what we wrote; files
splat-transform writes are read by our readers. splat-transform keeps SPZ coordinates as stored, so SPZ is
compared in our ``frame="as_stored"`` terms (or flipped explicitly). Skipped when splat-transform is absent.
"""

from __future__ import annotations

import importlib
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest
import torch
import zstandard

from splatfield.example import random_splats
from splatfield.io import compressed_ply, ply, spz
from splatfield.morton import morton_order
from splatfield.sh import C0
from splatfield.splats import Splats


def _convert(exe: Path, src: Path, dst: Path) -> None:
    subprocess.run([str(exe), "-w", "-q", str(src), str(dst)], check=True, capture_output=True, timeout=300)


def _ply_columns(path: Path) -> dict[str, np.ndarray]:
    """Columns of a binary little-endian PLY with one element of scalar float properties."""
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    lines = data[:end].decode("ascii").splitlines()
    assert lines[1] == "format binary_little_endian 1.0"
    elements = [line.split() for line in lines if line.startswith("element")]
    assert len(elements) == 1 and elements[0][1] == "vertex", elements
    names = [line.split()[2] for line in lines if line.startswith("property")]
    assert all(line.split()[1] == "float" for line in lines if line.startswith("property"))
    table = np.frombuffer(data, dtype="<f4", offset=end).reshape(int(elements[0][2]), len(names))
    return {name: table[:, i].astype(np.float64) for i, name in enumerate(names)}


def _fields(cols: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Our five fields from graphdeco-named columns (f_rest channel-major)."""
    n = len(cols["x"])
    num_rest = sum(name.startswith("f_rest_") for name in cols)
    k = num_rest // 3
    rest = np.stack([cols[f"f_rest_{i}"] for i in range(num_rest)] or [np.zeros(n)], -1)[:, :num_rest]
    rest = rest.reshape(n, 3, k).transpose(0, 2, 1)
    dc = np.stack([cols[f"f_dc_{i}"] for i in range(3)], -1)[:, None]
    return {
        "means": np.stack([cols[c] for c in "xyz"], -1),
        "quats": np.stack([cols[f"rot_{i}"] for i in range(4)], -1),
        "log_scales": np.stack([cols[f"scale_{i}"] for i in range(3)], -1),
        "opacity_logits": cols["opacity"],
        "sh": np.concatenate([dc, rest], axis=1),
    }


def _write_ply(splats: Splats, path: Path) -> None:
    """Minimal graphdeco PLY (float32) as input for splat-transform."""
    m = splats.numpy()
    n, k = len(splats), m["sh"].shape[1] - 1
    names = ["x", "y", "z", "f_dc_0", "f_dc_1", "f_dc_2", *(f"f_rest_{i}" for i in range(3 * k)),
             "opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"]
    table = np.concatenate([m["means"], m["sh"][:, 0], m["sh"][:, 1:].transpose(0, 2, 1).reshape(n, 3 * k),
                            m["opacity_logits"][:, None], m["log_scales"], m["quats"]], axis=1)
    header = f"ply\nformat binary_little_endian 1.0\nelement vertex {n}\n"
    header += "".join(f"property float {p}\n" for p in names) + "end_header\n"
    path.write_bytes(header.encode("ascii") + table.astype("<f4").tobytes())


def _compare(got: dict[str, np.ndarray], want: Splats, tol: dict[str, float]) -> None:
    """Fields within tolerance: opacities compared as sigmoid, quaternions normalised and up to sign."""
    w = {k: v.astype(np.float64) for k, v in want.numpy().items()}
    assert len(got["means"]) == len(want)
    np.testing.assert_allclose(got["means"], w["means"], atol=tol["means"], rtol=0)
    np.testing.assert_allclose(got["log_scales"], w["log_scales"], atol=tol["log_scales"], rtol=0)
    sigmoid = lambda x: 1 / (1 + np.exp(-x))  # noqa: E731
    with np.errstate(over="ignore"):
        np.testing.assert_allclose(sigmoid(got["opacity_logits"]), sigmoid(w["opacity_logits"]),
                                   atol=tol["opacity"], rtol=0)
    q = got["quats"] / np.linalg.norm(got["quats"], axis=1, keepdims=True)
    qw = w["quats"] / np.linalg.norm(w["quats"], axis=1, keepdims=True)
    np.testing.assert_allclose(q * np.sign((q * qw).sum(1, keepdims=True)), qw, atol=tol["quats"], rtol=0)
    np.testing.assert_allclose(got["sh"][:, 0], w["sh"][:, 0], atol=tol["dc"], rtol=0)
    k = got["sh"].shape[1]
    if k > 1 and "sh" in tol:
        assert k == w["sh"].shape[1]
        np.testing.assert_allclose(got["sh"][:, 1:], w["sh"][:, 1:], atol=tol["sh"], rtol=0)


# ------------------------------------------------------------------ splat-transform decodes what we decode
@pytest.mark.parametrize("name", ["tiny_sh3.compressed.ply", "biker.compressed.ply"])
def test_compressed_ply_decode_agrees(tmp_path, shared_scene, splat_transform, name):
    _convert(splat_transform, shared_scene(name), tmp_path / "st.ply")
    theirs = _fields(_ply_columns(tmp_path / "st.ply"))
    ours = compressed_ply.read(shared_scene(name), dtype=torch.float64)
    # both decode with the same formulas; they differ only by splat-transform's float32 output
    _compare(theirs, ours, {"means": 1e-6, "log_scales": 2e-6, "opacity": 1e-7, "quats": 1e-6, "dc": 1e-6,
                            "sh": 1e-6})
    np.testing.assert_array_equal(np.isinf(theirs["opacity_logits"]), np.isinf(ours.opacity_logits.numpy()))


def test_spz_decode_agrees(tmp_path, shared_scene, splat_transform):
    _convert(splat_transform, shared_scene("biker.spz"), tmp_path / "st.ply")
    theirs = _fields(_ply_columns(tmp_path / "st.ply"))
    ours = spz.read(shared_scene("biker.spz"), frame="as_stored", dtype=torch.float64)
    # splat-transform clamps alpha to [1e-6, 1 - 1e-6] where we decode 0 and 255 to opacity 0 and 1
    _compare(theirs, ours, {"means": 1e-6, "log_scales": 1e-6, "opacity": 1.1e-6, "quats": 1e-6, "dc": 1e-6})


# ------------------------------------------------------------------ our files load in splat-transform
def _random(n: int, degree: int, seed: int) -> Splats:
    """Random float32 splats whose colours stay inside every format's range (.splat clamps to [0, 1])."""
    s = random_splats(n, sh_degree=degree, seed=seed)
    s.sh[:, 0] *= 0.3
    return s


def _colleague_writer(fmt: str):
    try:
        return importlib.import_module(f"splatfield.io.{fmt}").write
    except (ImportError, AttributeError):
        return None


_CASES = {
    # name: (suffix, writer options, SH degree, tolerances)
    "compressed_ply": (".compressed.ply", {"morton": False}, 3, {
        # 500 splats in 2 chunks spanning the [-1, 1] cube: half a step of 2/2047 (x, z), 2/1023 (y)
        "means": 1 / 1023 + 1e-6, "log_scales": 2.5 / 1023 + 1e-6, "opacity": 0.5 / 255 + 1e-6,
        "quats": 2.5e-3, "dc": 4.5 / C0 / 2 / 255 + 1e-6, "sh": 4 / 256 + 1e-6}),
    "spz_v4": (".spz", {"frame": "as_stored", "version": 4}, 3, {
        "means": 0.5 / 4096 + 1e-6, "log_scales": 0.5 / 16 + 1e-6, "opacity": 0.5 / 255 + 1e-6,
        "quats": 2.5e-3, "dc": 0.5 / (0.15 * 255) + 1e-6, "sh": 8.5 / 128 + 1e-6}),
    "spz_v3_rdf": (".spz", {"version": 3}, 2, {
        "means": 0.5 / 4096 + 1e-6, "log_scales": 0.5 / 16 + 1e-6, "opacity": 0.5 / 255 + 1e-6,
        "quats": 2.5e-3, "dc": 0.5 / (0.15 * 255) + 1e-6, "sh": 8.5 / 128 + 1e-6}),
    "ply": (".ply", {}, 3, {"means": 1e-6, "log_scales": 1e-6, "opacity": 1e-7, "quats": 1e-6, "dc": 1e-6,
                            "sh": 1e-6}),
    "splat": (".splat", {}, 0, {"means": 1e-6, "log_scales": 1e-5, "opacity": 0.5 / 255 + 1e-6,
                                "quats": 0.012, "dc": 0.5 / C0 / 255 + 1e-6}),
}


@pytest.mark.parametrize("case", list(_CASES))
def test_our_files_load_in_splat_transform(tmp_path, splat_transform, case):
    suffix, options, degree, tol = _CASES[case]
    fmt = case.split("_v")[0]
    write = {"compressed_ply": compressed_ply.write, "spz": spz.write}.get(fmt) or _colleague_writer(fmt)
    if write is None:
        pytest.skip(f"splatfield.io.{fmt} has no writer yet")
    s = _random(500, degree, seed=11)
    path = tmp_path / f"ours{suffix}"
    write(s, path, **options)
    _convert(splat_transform, path, tmp_path / "st.ply")
    theirs = _fields(_ply_columns(tmp_path / "st.ply"))
    if case == "spz_v3_rdf":  # written in SPZ's RUB frame, which splat-transform reads as stored
        theirs["means"], theirs["quats"], theirs["sh"] = spz.flip_frame(theirs["means"], theirs["quats"],
                                                                         theirs["sh"])
    _compare(theirs, s, tol)


def test_splat_transform_keeps_our_extra_columns(tmp_path, splat_transform):
    s = _random(300, 3, seed=12).with_extras(
        label=torch.arange(300, dtype=torch.int32) * 7, lod=(torch.arange(300) % 4).to(torch.uint8),
        significance=torch.rand(300, generator=torch.Generator().manual_seed(1)),
        weight=torch.linspace(0, 1, 300, dtype=torch.float64),
    )
    ply.write(s, tmp_path / "ours.ply")
    _convert(splat_transform, tmp_path / "ours.ply", tmp_path / "st.ply")
    theirs = ply.read(tmp_path / "st.ply")
    _compare(theirs.numpy(), s, _CASES["ply"][3])
    # splat-transform 3.7 stores every integer column as uint and doubles as float; the values survive.
    assert list(theirs.extras) == ["label", "lod", "significance", "weight"]
    assert {n: c.dtype for n, c in theirs.extras.items()} == {
        "label": torch.uint32, "lod": torch.uint32, "significance": torch.float32, "weight": torch.float32}
    assert torch.equal(theirs.extras["label"].long(), s.extras["label"].long())
    assert torch.equal(theirs.extras["lod"].long(), s.extras["lod"].long())
    assert torch.equal(theirs.extras["significance"], s.extras["significance"])
    assert torch.equal(theirs.extras["weight"], s.extras["weight"].float())


# ------------------------------------------------------------------ splat-transform's files, our readers
def _elements(path: Path) -> dict[str, np.ndarray]:
    from splatfield.io._plyheader import read_header

    header, data = read_header(path), path.read_bytes()
    return {e.name: np.frombuffer(data, dtype=e.dtype, count=e.count, offset=header.data_offset(e.name))
            for e in header.elements}


def _spz_streams(path: Path) -> list[bytes]:
    data = path.read_bytes()
    _, version, _, _, _, _, num_streams, toc = struct.unpack_from("<IIIBBBBI", data)
    assert version == 4
    offset, out = toc + 16 * num_streams, []
    for i in range(num_streams):
        compressed, size = struct.unpack_from("<QQ", data, toc + 16 * i)
        out.append(zstandard.ZstdDecompressor().decompress(data[offset : offset + compressed], max_output_size=size))
        offset += compressed
    return out


def test_splat_transform_files_read_and_match_our_encoding(tmp_path, splat_transform):
    s = _random(1500, 3, seed=12)
    _write_ply(s, tmp_path / "in.ply")
    _convert(splat_transform, tmp_path / "in.ply", tmp_path / "st.compressed.ply")
    _convert(splat_transform, tmp_path / "in.ply", tmp_path / "st.spz")

    # our writers pack the same splats to the same bits (chunk bounds, packed words, SH bytes, SPZ streams)
    compressed_ply.write(s, tmp_path / "ours.compressed.ply")
    theirs, ours = _elements(tmp_path / "st.compressed.ply"), _elements(tmp_path / "ours.compressed.ply")
    assert theirs.keys() == ours.keys() == {"chunk", "vertex", "sh"}
    for name in theirs:
        np.testing.assert_array_equal(theirs[name], ours[name], err_msg=name)
    spz.write(s, tmp_path / "ours.spz", frame="as_stored")
    assert _spz_streams(tmp_path / "st.spz") == _spz_streams(tmp_path / "ours.spz")

    # and our readers read splat-transform's files back to the splats, within quantisation error
    r = compressed_ply.read(tmp_path / "st.compressed.ply", dtype=torch.float64)
    order = torch.from_numpy(morton_order(s.means.double().numpy()))
    _compare(r.numpy(), s[order], _CASES["compressed_ply"][3] | {"means": 2e-3})
    r = spz.read(tmp_path / "st.spz", frame="as_stored", dtype=torch.float64)
    _compare(r.numpy(), s, _CASES["spz_v4"][3])
