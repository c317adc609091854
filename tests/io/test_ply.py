"""graphdeco PLY: round trips, exact layout, other writers' layouts, ASCII / big-endian, bad input, atomicity."""

from __future__ import annotations

import contextlib
import os
import warnings

import numpy as np
import pytest
import torch

import splatfield as sf
from splatfield.errors import DataLossWarning, SplatFormatError, SplatValidationError
from splatfield.example import random_splats
from splatfield.io import ply
from splatfield.io._plyheader import PLY_TYPES

SCENES = {"fruit_drops_sh3.ply": 4721, "tile_lod1_sh3.ply": 14051, "tile_lod2_sh3.ply": 6831}


def columns_of(s: sf.Splats, normals: bool = True) -> dict[str, np.ndarray]:
    """The graphdeco properties of ``s`` by name, built independently of the writer."""
    a = s.numpy()
    k = a["sh"].shape[1]
    cols = {"x": a["means"][:, 0], "y": a["means"][:, 1], "z": a["means"][:, 2]}
    if normals:
        cols.update({name: np.zeros(len(s), np.float32) for name in ("nx", "ny", "nz")})
    cols.update({f"f_dc_{c}": a["sh"][:, 0, c] for c in range(3)})
    cols.update({f"f_rest_{c * (k - 1) + j}": a["sh"][:, 1 + j, c] for c in range(3) for j in range(k - 1)})
    cols["opacity"] = a["opacity_logits"]
    cols.update({f"scale_{i}": a["log_scales"][:, i] for i in range(3)})
    cols.update({f"rot_{i}": a["quats"][:, i] for i in range(4)})
    return cols


def write_custom(path, cols: dict[str, np.ndarray], fmt: str = "binary_little_endian",
                 types: dict[str, str] | None = None, header_extra: str = "", body_prefix: bytes = b"") -> None:
    """A PLY file with the properties of ``cols`` in dict order; ``types`` maps names to PLY types."""
    types = types or {}
    n = len(next(iter(cols.values())))
    lines = ["ply", f"format {fmt} 1.0", "comment written by test_ply"]
    lines += [header_extra] if header_extra else []
    lines += [f"element vertex {n}"] + [f"property {types.get(c, 'float')} {c}" for c in cols] + ["end_header"]
    header = ("\n".join(lines) + "\n").encode("ascii")
    if fmt == "ascii":
        rows = [" ".join(repr(v.item()) for v in values) for values in zip(*cols.values(), strict=True)]
        body = ("\n".join(rows) + "\n").encode("ascii")
    else:
        order = "<" if fmt == "binary_little_endian" else ">"
        rec = np.empty(n, dtype=[(c, order + PLY_TYPES[types.get(c, "float")]) for c in cols])
        for c, values in cols.items():
            rec[c] = values
        body = rec.tobytes()
    path.write_bytes(header + body_prefix + body)


def assert_same(a: sf.Splats, b: sf.Splats) -> None:
    for name, t in a.tensors().items():
        torch.testing.assert_close(getattr(b, name), t, rtol=0, atol=0, equal_nan=False, msg=name)


# ---------------------------------------------------------------------------------------------- round trips
@pytest.mark.parametrize("degree", [0, 1, 2, 3])
def test_round_trip_and_byte_identity(tmp_path, degree):
    s = random_splats(300, degree, seed=degree)
    a, b = tmp_path / "a.ply", tmp_path / "b.ply"
    ply.write(s, a)
    r = ply.read(a)
    assert r.sh_degree == degree and r.dtype == torch.float32
    assert_same(s, r)
    ply.write(r, b)
    assert a.read_bytes() == b.read_bytes()


@pytest.mark.parametrize("degree", [0, 3])
def test_writer_layout_is_graphdeco(tmp_path, degree):
    s = random_splats(50, degree, seed=1)
    ply.write(s, tmp_path / "ours.ply")
    write_custom(tmp_path / "hand.ply", columns_of(s))
    ours = (tmp_path / "ours.ply").read_bytes()
    hand = (tmp_path / "hand.ply").read_bytes().replace(b"comment written by test_ply\n", b"")
    assert ours == hand
    names = ply.property_names(degree)
    expected = "ply\nformat binary_little_endian 1.0\nelement vertex 50\n"
    expected += "".join(f"property float {n}\n" for n in names) + "end_header\n"
    assert ours.startswith(expected.encode())
    assert len(ours) == len(expected) + 50 * 4 * len(names) == len(expected) + 50 * 4 * (17 + 3 * (degree + 1) ** 2 - 3)


def test_property_names_counts():
    assert [len(ply.property_names(d)) for d in range(4)] == [17, 26, 41, 62]
    assert ply.property_names(1)[9:18] == [f"f_rest_{i}" for i in range(9)]


def test_sh_degree_option(tmp_path):
    s = random_splats(40, 3, seed=2)
    ply.write(s, tmp_path / "d1.ply", sh_degree=1)
    r = ply.read(tmp_path / "d1.ply")
    assert r.sh_degree == 1
    assert torch.equal(r.sh, s.sh[:, :4])
    s0 = random_splats(40, 0, seed=3)
    ply.write(s0, tmp_path / "d3.ply", sh_degree=3)
    r = ply.read(tmp_path / "d3.ply")
    assert r.sh_degree == 3 and torch.equal(r.sh[:, 0], s0.sh[:, 0]) and not r.sh[:, 1:].any()


def test_infinite_opacity_survives(tmp_path):
    s = random_splats(10, 1, seed=4)
    logits = s.opacity_logits.clone()
    logits[0], logits[1] = float("inf"), float("-inf")
    s = s.replace(opacity_logits=logits)
    ply.write(s, tmp_path / "inf.ply")
    r = ply.read(tmp_path / "inf.ply")
    assert r.opacity_logits[0] == float("inf") and r.opacity_logits[1] == float("-inf")
    assert r.opacities[0] == 1.0 and r.opacities[1] == 0.0
    assert_same(s, r)


def test_empty_and_float64_input(tmp_path):
    ply.write(sf.Splats.empty(2), tmp_path / "empty.ply")
    r = ply.read(tmp_path / "empty.ply")
    assert len(r) == 0 and r.sh_degree == 2
    s = random_splats(20, 1, seed=5)
    ply.write(s.to(dtype=torch.float64), tmp_path / "f64.ply")
    assert_same(s, ply.read(tmp_path / "f64.ply"))
    r64 = ply.read(tmp_path / "f64.ply", dtype=torch.float64)
    assert r64.dtype == torch.float64 and torch.equal(r64.means, s.means.double())


def test_load_save_dispatch(tmp_path):
    s = random_splats(30, 2, seed=6)
    sf.save(s, tmp_path / "scene.ply")
    assert sf.io.detect_format(tmp_path / "scene.ply") == "ply"
    assert_same(s, sf.load(tmp_path / "scene.ply"))


def test_many_blocks(tmp_path, monkeypatch):
    monkeypatch.setattr(ply, "_WHOLE_READ_BYTES", 0)  # stream even this small body
    monkeypatch.setattr(ply, "_BLOCK_BYTES", 1000)  # 4 records per block, a partial last block
    s = random_splats(1001, 3, seed=7)
    ply.write(s, tmp_path / "a.ply")
    assert_same(s, ply.read(tmp_path / "a.ply"))
    bad = columns_of(s)
    bad["z"][998] = np.nan
    write_custom(tmp_path / "bad.ply", bad)
    with pytest.raises(SplatFormatError, match=r"means: 1 of 1001 splats have NaN/Inf values \(first at index 998\)"):
        ply.read(tmp_path / "bad.ply")


# ------------------------------------------------------------------------------------ other writers' files
def test_splat_transform_order_without_normals(tmp_path):
    s = random_splats(64, 3, seed=8)
    cols = columns_of(s, normals=False)
    order = (["x", "y", "z"] + [f"rot_{i}" for i in range(4)] + [f"scale_{i}" for i in range(3)] + ["opacity"]
             + [f"f_dc_{i}" for i in range(3)] + [f"f_rest_{i}" for i in range(45)])
    write_custom(tmp_path / "st.ply", {c: cols[c] for c in order})
    assert_same(s, ply.read(tmp_path / "st.ply"))


def test_shuffled_order(tmp_path):
    s = random_splats(64, 2, seed=9)
    cols = columns_of(s)
    names = list(cols)
    rng = np.random.default_rng(0)
    write_custom(tmp_path / "shuffled.ply", {names[i]: cols[names[i]] for i in rng.permutation(len(names))})
    assert_same(s, ply.read(tmp_path / "shuffled.ply"))


def test_extra_properties_and_mixed_types(tmp_path):
    s = random_splats(64, 1, seed=10)
    cols = columns_of(s)
    cols["transform"] = np.full(64, 7.0, np.float32)
    cols["red"] = np.arange(64, dtype=np.uint8)
    cols["label"] = -np.arange(64, dtype=np.int32)
    types = {"x": "double", "y": "double", "z": "double", "f_rest_4": "double", "red": "uchar", "label": "int"}
    write_custom(tmp_path / "mixed.ply", cols, types=types)
    r = ply.read(tmp_path / "mixed.ply")
    assert_same(s, r)
    assert list(r.extras) == ["transform", "red", "label"]  # the normals belong to the layout: not extras
    for name, dtype in (("transform", torch.float32), ("red", torch.uint8), ("label", torch.int32)):
        assert r.extras[name].dtype == dtype and np.array_equal(r.extras[name].numpy(), cols[name])


# Every PLY type, with values at the ends of its range: (PLY type, numpy dtype, torch dtype read back).
PLY_EXTRAS = [
    ("char", np.int8, torch.int8), ("uchar", np.uint8, torch.uint8), ("short", np.int16, torch.int16),
    ("ushort", np.uint16, torch.uint16), ("int", np.int32, torch.int32), ("uint", np.uint32, torch.uint32),
    ("float", np.float32, torch.float32), ("double", np.float64, torch.float64),
]


def _extreme_values(dtype, n: int) -> np.ndarray:
    info = np.iinfo(dtype) if np.issubdtype(dtype, np.integer) else np.finfo(dtype)
    values = np.linspace(0, 1, n) * float(info.max) + float(info.min) * np.linspace(1, 0, n)
    values = values.astype(dtype)
    values[:2] = [info.min, info.max]
    if np.issubdtype(dtype, np.floating):
        values[2:5] = [np.nan, np.inf, info.tiny]  # extras are stored as they are, NaN included
    return values


@pytest.mark.parametrize("fmt", ["binary_little_endian", "binary_big_endian", "ascii"])
def test_extras_read_in_their_type(tmp_path, fmt):
    s = random_splats(40, 2, seed=34)
    extra = {f"e_{t}": _extreme_values(np_type, 40) for t, np_type, _ in PLY_EXTRAS}
    write_custom(tmp_path / "x.ply", {**columns_of(s), **extra}, fmt=fmt,
                 types={f"e_{t}": t for t, _, _ in PLY_EXTRAS})
    r = ply.read(tmp_path / "x.ply", dtype=torch.float64)
    assert r.dtype == torch.float64 and list(r.extras) == list(extra)
    for t, _, torch_dtype in PLY_EXTRAS:
        got = r.extras[f"e_{t}"]
        assert got.dtype == torch_dtype, t
        np.testing.assert_array_equal(got.numpy(), extra[f"e_{t}"], err_msg=t)


def test_extras_round_trip_byte_identical(tmp_path):
    n = 300
    g = torch.Generator().manual_seed(35)
    columns = {
        "label": torch.arange(n) % 7 - 3,  # int64: written as int, read back as int32
        "lod": torch.randint(0, 4, (n,), dtype=torch.uint8, generator=g),
        "weight": torch.rand(n, dtype=torch.float64, generator=g),
        "significance": torch.rand(n, generator=g),
        "keep": torch.arange(n) % 3 == 0,  # bool: written as uchar 0 / 1
        "segment": torch.arange(n, dtype=torch.int16) - 150,
        "normal": torch.randn(n, 3, generator=g),  # (N, 3): normal_0 normal_1 normal_2
    }
    s = random_splats(n, 3, seed=35).with_extras(**columns)
    a, b = tmp_path / "a.ply", tmp_path / "b.ply"
    ply.write(s, a)
    header = a.read_bytes()[:4000].split(b"end_header\n")[0].decode().splitlines()
    assert header[-9:] == ["property int label", "property uchar lod", "property double weight",
                           "property float significance", "property uchar keep", "property short segment",
                           "property float normal_0", "property float normal_1", "property float normal_2"]
    r = ply.read(a)
    assert_same(s, r)
    expected = {**columns, "label": columns["label"].int(), "keep": columns["keep"].to(torch.uint8)}
    del expected["normal"]
    expected.update({f"normal_{j}": columns["normal"][:, j] for j in range(3)})
    assert list(r.extras) == list(expected)
    for name, col in expected.items():
        assert r.extras[name].dtype == col.dtype and torch.equal(r.extras[name], col), name
    ply.write(r, b)
    assert a.read_bytes() == b.read_bytes()
    plain = tmp_path / "plain.ply"
    ply.write(s.without_extras(), plain)
    record = 4 + 1 + 8 + 4 + 1 + 2 + 3 * 4  # packed, in the columns' own types
    assert a.stat().st_size == plain.stat().st_size + len("".join(h + "\n" for h in header[-9:])) + n * record
    assert ply.read(plain).extras == {}


def test_extras_across_blocks(tmp_path, monkeypatch):
    monkeypatch.setattr(ply, "_WHOLE_READ_BYTES", 0)  # the prefetching reader, several blocks
    monkeypatch.setattr(ply, "_BLOCK_BYTES", 2048)
    s = random_splats(1001, 3, seed=31).with_extras(id=torch.arange(1001, dtype=torch.int32) * 1000003,
                                                     w=torch.linspace(0, 1, 1001, dtype=torch.float64))
    ply.write(s, tmp_path / "a.ply")
    assert ply.read(tmp_path / "a.ply") == s
    assert np.array_equal(ply.read_extra(tmp_path / "a.ply")["id"], np.arange(1001) * 1000003)


def test_read_extra(tmp_path):
    s = random_splats(30, 1, seed=30).with_extras(cluster=torch.arange(30, dtype=torch.int32) % 5,
                                                   weight=torch.linspace(0, 1, 30))
    path = tmp_path / "labelled.ply"
    ply.write(s, path)
    extra = ply.read_extra(path)
    assert list(extra) == ["cluster", "weight"] and extra["cluster"].dtype == np.int32
    np.testing.assert_array_equal(extra["weight"], s.extras["weight"].numpy())
    assert ply.read_extra(path, ["weight"]).keys() == {"weight"}
    with pytest.raises(SplatFormatError, match="'segment'"):
        ply.read_extra(path, ["segment"])
    ply.write(s.without_extras(), tmp_path / "plain.ply")
    assert ply.read_extra(tmp_path / "plain.ply") == {}


@pytest.mark.parametrize("fmt", ["binary_big_endian", "ascii"])
def test_read_extra_other_encodings(tmp_path, fmt):
    s = random_splats(20, 0, seed=32)
    cols = {**columns_of(s), "label": np.arange(20, dtype=np.int32), "red": np.arange(20, dtype=np.uint8)}
    write_custom(tmp_path / "x.ply", cols, fmt=fmt, types={"label": "int", "red": "uchar"})
    extra = ply.read_extra(tmp_path / "x.ply")
    assert list(extra) == ["label", "red"]
    assert extra["red"].dtype == np.uint8 and np.array_equal(extra["label"], np.arange(20))


def test_properties_that_cannot_be_extras_are_dropped_with_a_warning(tmp_path):
    s = random_splats(5, 0, seed=36)
    cols = {**columns_of(s), "my-label": np.ones(5, np.float32), "sh": np.ones(5, np.float32),
            "ok": np.ones(5, np.float32)}
    write_custom(tmp_path / "x.ply", cols)
    with pytest.warns(UserWarning, match="vertex properties my-label, sh dropped"):
        r = ply.read(tmp_path / "x.ply")
    assert list(r.extras) == ["ok"]


@pytest.mark.parametrize(("extras", "match"), [
    ({"scale": torch.zeros(4, 3)}, r"extras\['scale'\] would be written as vertex property 'scale_0', which graphdeco"),
    ({"nx": torch.zeros(4)}, "property 'nx', which graphdeco's layout uses"),
    ({"a": torch.zeros(4, 2), "a_1": torch.zeros(4)}, "'a_1', which another extras column uses"),
    ({"label": torch.full((4,), 2**40)}, "outside the int32 range; PLY has no 64-bit integers"),
    ({"phase": torch.zeros(4, dtype=torch.complex64)}, "dtype torch.complex64, which no PLY type holds"),
    ({"empty": torch.zeros(4, 0)}, r"shape \(4, 0\): no values"),
])
def test_write_rejects_extras_it_cannot_store(tmp_path, extras, match):
    with pytest.raises(SplatValidationError, match=match):
        ply.write(random_splats(4, 0, seed=33).with_extras(**extras), tmp_path / "bad.ply")
    assert not (tmp_path / "bad.ply").exists()


def test_half_precision_extras_are_written_as_float(tmp_path):
    s = random_splats(6, 0, seed=37).with_extras(h=torch.linspace(0, 1, 6, dtype=torch.float16),
                                                  b=torch.linspace(0, 1, 6, dtype=torch.bfloat16))
    ply.write(s, tmp_path / "h.ply")
    r = ply.read(tmp_path / "h.ply")
    assert r.extras["h"].dtype == torch.float32 and torch.equal(r.extras["h"], s.extras["h"].float())
    assert torch.equal(r.extras["b"], s.extras["b"].float())


def test_integer_typed_values_convert(tmp_path):
    s = random_splats(8, 0, seed=11)
    cols = columns_of(s)
    cols["rot_0"] = np.full(8, 2, np.int16)
    for i in (1, 2, 3):
        cols[f"rot_{i}"] = np.zeros(8, np.int16)
    write_custom(tmp_path / "int.ply", cols, types={f"rot_{i}": "short" for i in range(4)})
    r = ply.read(tmp_path / "int.ply")
    assert torch.equal(r.quats, torch.tensor([[2.0, 0, 0, 0]]).expand(8, 4))


@pytest.mark.parametrize("degree", [0, 3])
def test_all_double(tmp_path, degree):
    s = random_splats(33, degree, seed=12)
    cols = columns_of(s)
    write_custom(tmp_path / "f8.ply", cols, types=dict.fromkeys(cols, "double"))
    assert_same(s, ply.read(tmp_path / "f8.ply"))


@pytest.mark.parametrize("degree", [0, 1, 2, 3])
def test_big_endian(tmp_path, degree):
    s = random_splats(70, degree, seed=13)
    write_custom(tmp_path / "be.ply", columns_of(s), fmt="binary_big_endian")
    assert_same(s, ply.read(tmp_path / "be.ply"))


@pytest.mark.parametrize("degree", [0, 1, 2, 3])
def test_ascii(tmp_path, degree):
    s = random_splats(70, degree, seed=14)
    logits = s.opacity_logits.clone()
    logits[3] = float("inf")
    s = s.replace(opacity_logits=logits)
    cols = columns_of(s, normals=False)
    cols = {"transform": np.ones(70, np.float32), **dict(reversed(list(cols.items())))}
    write_custom(tmp_path / "ascii.ply", cols, fmt="ascii")
    assert_same(s, ply.read(tmp_path / "ascii.ply"))


def test_elements_before_vertex(tmp_path):
    s = random_splats(20, 1, seed=15)
    extra = "element chunk 2\nproperty float a\nproperty uchar b"
    write_custom(tmp_path / "bin.ply", columns_of(s), header_extra=extra, body_prefix=b"\x01" * 10)
    assert_same(s, ply.read(tmp_path / "bin.ply"))
    write_custom(tmp_path / "asc.ply", columns_of(s), fmt="ascii", header_extra=extra, body_prefix=b"1.5 3\n2 4\n")
    assert_same(s, ply.read(tmp_path / "asc.ply"))


# ---------------------------------------------------------------------------------------------- real scenes
@pytest.mark.parametrize("name", sorted(SCENES))
def test_real_scenes_match_gsply(shared_scene, name):
    gsply = pytest.importorskip("gsply")
    path = shared_scene(name)
    s = sf.load(path)
    assert len(s) == SCENES[name] and s.sh_degree == 3
    g = gsply.plyread(str(path))  # gsply: sh0 (N, 3) = f_dc; shN (N, 15, 3) from channel-major f_rest
    np.testing.assert_array_equal(s.means.numpy(), g.means)
    np.testing.assert_array_equal(s.quats.numpy(), g.quats)
    np.testing.assert_array_equal(s.log_scales.numpy(), g.scales)
    np.testing.assert_array_equal(s.opacity_logits.numpy(), g.opacities)
    np.testing.assert_array_equal(s.sh[:, 0].numpy(), g.sh0)
    np.testing.assert_array_equal(s.sh[:, 1:].numpy(), g.shN)


def test_fruit_drops_transform_column_survives_load_and_save(shared_scene, tmp_path):
    path = shared_scene("fruit_drops_sh3.ply")
    s = sf.load(path)
    assert list(s.extras) == ["transform"] and s.extras["transform"].dtype == torch.float32
    np.testing.assert_array_equal(s.extras["transform"].numpy(), ply.read_extra(path)["transform"])
    sf.save(s, tmp_path / "a.ply")
    # the file is graphdeco's layout (zero normals) plus `transform`, so our rewrite is the file itself
    assert (tmp_path / "a.ply").read_bytes() == path.read_bytes()
    sf.save(sf.load(tmp_path / "a.ply"), tmp_path / "b.ply")
    assert (tmp_path / "b.ply").read_bytes() == path.read_bytes()


def test_gsply_reads_our_file_with_float_extras(tmp_path):
    gsply = pytest.importorskip("gsply")
    # gsply 0.4.6 parses only `property float` lines, so non-float properties (ours or anyone's) shift its
    # records; float columns such as SuperSplat's `transform` it reads past (it keeps no extras).
    s = random_splats(200, 3, seed=38).with_extras(transform=torch.rand(200), significance=torch.rand(200))
    ply.write(s, tmp_path / "x.ply")
    g = gsply.plyread(str(tmp_path / "x.ply"))
    np.testing.assert_array_equal(g.means, s.means.numpy())
    np.testing.assert_array_equal(g.quats, s.quats.numpy())
    np.testing.assert_array_equal(g.scales, s.log_scales.numpy())
    np.testing.assert_array_equal(g.opacities, s.opacity_logits.numpy())
    np.testing.assert_array_equal(g.sh0, s.sh[:, 0].numpy())
    np.testing.assert_array_equal(g.shN, s.sh[:, 1:].numpy())


def test_real_scene_rewrites_identically(shared_scene, tmp_path):
    s = ply.read(shared_scene("tile_lod2_sh3.ply"))
    ply.write(s, tmp_path / "a.ply")
    ply.write(ply.read(tmp_path / "a.ply"), tmp_path / "b.ply")
    assert (tmp_path / "a.ply").read_bytes() == (tmp_path / "b.ply").read_bytes()
    assert_same(s, ply.read(tmp_path / "a.ply"))


# ---------------------------------------------------------------------------------------------- bad input
def _valid_file(tmp_path, n=12, degree=1):
    path = tmp_path / "v.ply"
    ply.write(random_splats(n, degree, seed=16), path)
    return path


def _expect_error(path, message):
    with pytest.raises(SplatFormatError, match=message) as info:
        ply.read(path)
    assert str(path) in str(info.value)


def test_truncated_body(tmp_path):
    path = _valid_file(tmp_path)
    path.write_bytes(path.read_bytes()[:-5])
    _expect_error(path, r"truncated: the header promises 12 vertices \(\d+ bytes\) but the file has \d+ bytes")


def test_huge_count_is_rejected_before_allocating(tmp_path):
    path = _valid_file(tmp_path)
    path.write_bytes(path.read_bytes().replace(b"element vertex 12\n", b"element vertex 999999999999\n"))
    _expect_error(path, "truncated: the header promises 999999999999 vertices")


def test_wrong_magic(tmp_path):
    path = tmp_path / "x.ply"
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + b"\x00" * 100)
    _expect_error(path, "not a PLY file")


def test_missing_properties_are_named(tmp_path):
    cols = columns_of(random_splats(5, 0, seed=17))
    del cols["opacity"], cols["rot_2"]
    write_custom(tmp_path / "m.ply", cols)
    _expect_error(tmp_path / "m.ply", "lacks required properties: opacity, rot_2")


def test_bad_f_rest_count_and_numbering(tmp_path):
    cols = columns_of(random_splats(5, 1, seed=18))
    cols["f_rest_9"] = cols["f_rest_0"]
    write_custom(tmp_path / "ten.ply", cols)
    _expect_error(tmp_path / "ten.ply", "10 f_rest_\\* properties; expected 0, 9, 24 or 45")
    cols = columns_of(random_splats(5, 1, seed=18))
    cols["f_rest_12"] = cols.pop("f_rest_8")
    write_custom(tmp_path / "gap.ply", cols)
    _expect_error(tmp_path / "gap.ply", "not numbered f_rest_0..f_rest_8")


def test_unsupported_format_line(tmp_path):
    path = _valid_file(tmp_path)
    path.write_bytes(path.read_bytes().replace(b"binary_little_endian", b"binary_pdp_endian"))
    _expect_error(path, "unsupported format 'binary_pdp_endian'")


def test_no_vertex_element_and_list_property(tmp_path):
    path = tmp_path / "face.ply"
    path.write_bytes(b"ply\nformat ascii 1.0\nelement face 0\nproperty list uchar int idx\nend_header\n")
    _expect_error(path, "no vertex element")
    path.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 0\nproperty list uchar float x\nend_header\n")
    _expect_error(path, "vertex element has list properties")


@pytest.mark.parametrize(
    ("name", "row", "value", "message"),
    [
        ("x", 3, np.nan, r"means: 1 of 12 splats have NaN/Inf values \(first at index 3\)"),
        ("z", 0, np.inf, "means: 1 of 12 splats have NaN/Inf"),
        ("scale_1", 5, -np.inf, "log_scales: 1 of 12 splats have NaN/Inf"),
        ("rot_3", 2, np.nan, "quats: 1 of 12 splats have NaN/Inf"),
        ("f_dc_2", 7, np.nan, "sh: 1 of 12 splats have NaN/Inf"),
        ("f_rest_5", 11, np.inf, r"sh: 1 of 12 splats have NaN/Inf values \(first at index 11\)"),
        ("opacity", 4, np.nan, "opacity_logits: 1 of 12 splats have NaN values"),
    ],
)
def test_non_finite_values(tmp_path, name, row, value, message):
    cols = columns_of(random_splats(12, 1, seed=19))
    cols[name][row] = value
    write_custom(tmp_path / "nf.ply", cols)
    _expect_error(tmp_path / "nf.ply", message)
    write_custom(tmp_path / "nf_ascii.ply", cols, fmt="ascii")
    _expect_error(tmp_path / "nf_ascii.ply", message)


def test_double_overflowing_float32_is_an_error(tmp_path):
    cols = columns_of(random_splats(4, 0, seed=20))
    cols["x"] = cols["x"].astype(np.float64)
    cols["x"][1] = 1e300
    write_custom(tmp_path / "big.ply", cols, types={"x": "double"})
    _expect_error(tmp_path / "big.ply", "means: 1 of 4 splats have NaN/Inf")


def test_zero_quaternion(tmp_path):
    cols = columns_of(random_splats(12, 0, seed=21))
    for i in range(4):
        cols[f"rot_{i}"][6] = 0.0
    write_custom(tmp_path / "q0.ply", cols)
    _expect_error(tmp_path / "q0.ply", "quats: 1 of 12 splats have a zero-length quaternion")


def test_ascii_truncated_and_malformed(tmp_path):
    s = random_splats(6, 0, seed=22)
    write_custom(tmp_path / "a.ply", columns_of(s), fmt="ascii")
    data = (tmp_path / "a.ply").read_bytes()
    (tmp_path / "short.ply").write_bytes(data[: data.rindex(b"\n", 0, -1) + 1])
    _expect_error(tmp_path / "short.ply", "truncated: the header promises 6 records of the vertex element")
    (tmp_path / "word.ply").write_bytes(data[:-3] + b"xyz\n")
    _expect_error(tmp_path / "word.ply", "malformed ASCII vertex data")
    (tmp_path / "cols.ply").write_bytes(data[:-1] + b" 1.0\n")
    _expect_error(tmp_path / "cols.ply", "malformed ASCII vertex data")


# ---------------------------------------------------------------------------------------------- atomic writes
def test_invalid_splats_leave_existing_file(tmp_path):
    path = _valid_file(tmp_path)
    before = path.read_bytes()
    s = random_splats(12, 1, seed=23)
    means = s.means.clone()
    means[4, 1] = float("nan")
    with pytest.raises(SplatValidationError, match="means"):
        ply.write(s.replace(means=means), path)
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ["v.ply"]


def test_failure_mid_write_leaves_existing_file(tmp_path, monkeypatch):
    path = _valid_file(tmp_path)
    before = path.read_bytes()
    real = ply.atomic_write

    class FailingFile:
        def __init__(self, f):
            self.f, self.calls = f, 0

        def write(self, data):
            self.calls += 1
            if self.calls == 3:
                raise OSError("disk full")
            return self.f.write(data)

    @contextlib.contextmanager
    def failing(target, *args, **kwargs):
        with real(target, *args, **kwargs) as f:
            yield FailingFile(f)

    monkeypatch.setattr(ply, "atomic_write", failing)
    monkeypatch.setattr(ply, "_BLOCK_BYTES", 4096)
    with pytest.raises(OSError, match="disk full"):
        ply.write(random_splats(500, 3, seed=24), path)
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ["v.ply"]


# ---------------------------------------------------------------------------------------------- extras elsewhere
@pytest.mark.parametrize(("ext", "fmt"), [(".spz", "SPZ"), (".splat", ".splat"), (".compressed.ply", "compressed PLY")])
def test_formats_without_extras_drop_them_with_one_warning(tmp_path, ext, fmt):
    s = random_splats(20, 0, seed=39).with_extras(label=torch.arange(20), mask=torch.ones(20, dtype=torch.bool))
    path = tmp_path / f"a{ext}"
    with pytest.warns(DataLossWarning) as record:
        sf.save(s, path)
    assert [str(w.message) for w in record] == [f"{path}: {fmt} cannot store per-splat extras; dropped: label, mask"]
    assert record[0].filename.endswith("dispatch.py")  # the warning points at the writer's caller
    assert sf.load(path).extras == {}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sf.save(s.without_extras(), tmp_path / f"b{ext}")  # nothing to drop, no warning
