"""PlayCanvas SOG v2: round trips within the format's quantisation bounds, codebooks and texels identical to
splat-transform 3.7's for the same scene, files that load in splat-transform with the values we decode,
splat-transform's files decoded as it decodes them, and damaged files failing with one-line SplatFormatErrors.
"""

from __future__ import annotations

import io
import json
import math
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

import splatfield as sf
from splatfield._atomic import atomic_write_files
from splatfield.errors import SplatFormatError
from splatfield.example import random_splats
from splatfield.io import _quantize, sog
from splatfield.io.dispatch import detect_format
from splatfield.morton import morton_order
from splatfield.splats import Splats


def _convert(exe: Path, src: Path, dst: Path) -> None:
    subprocess.run([str(exe), "-w", "-q", "-g", "cpu", str(src), str(dst)], check=True, capture_output=True,
                   timeout=600)


def _arrays(splats: Splats) -> dict[str, np.ndarray]:
    return {k: v.astype(np.float64) for k, v in splats.numpy().items()}


def _sigmoid(x: np.ndarray) -> np.ndarray:
    with np.errstate(over="ignore"):
        return 1.0 / (1.0 + np.exp(-x))


def _assert_same_decode(ours: Splats, theirs: Splats) -> None:
    """Equal decodes, up to splat-transform's float32 PLY and its 1e-6 opacity clamp."""
    a, b = _arrays(ours), _arrays(theirs)
    assert len(ours) == len(theirs) and ours.sh_degree == theirs.sh_degree
    np.testing.assert_allclose(a["means"], b["means"], rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(a["quats"], b["quats"], atol=1e-7)
    np.testing.assert_allclose(a["log_scales"], b["log_scales"], rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(_sigmoid(a["opacity_logits"]), _sigmoid(b["opacity_logits"]), atol=1.01e-6)
    np.testing.assert_allclose(a["sh"], b["sh"], rtol=1e-6, atol=1e-7)


def _texels(folder: Path, name: str, n: int) -> np.ndarray:
    return np.asarray(Image.open(folder / name).convert("RGBA")).reshape(-1, 4)[:n].astype(np.int64)


# ------------------------------------------------------------------ round trips
def test_round_trip_within_quantisation_bounds(tmp_path):
    splats = random_splats(3000, sh_degree=3, seed=4, extent=5.0)
    sog.write(splats, tmp_path / "s.sog")
    back = sog.read(tmp_path / "s.sog", dtype=torch.float64)
    assert len(back) == 3000 and back.sh_degree == 3
    src = _arrays(splats)
    order = morton_order(src["means"])  # the file holds the splats in Morton order
    src = {k: v[order] for k, v in src.items()}
    got = _arrays(back)

    # positions: half a 16-bit step of sign(x) ln(|x| + 1), mapped back through the inverse's slope
    n = sog.log_transform(src["means"])
    step = (n.max(0) - n.min(0)) / 65535
    bound = 0.5 * step * np.exp(np.abs(n) + step) + 1e-6
    assert (np.abs(got["means"] - src["means"]) <= bound).all()

    # quaternions: the three smaller components to within half a byte step (1 / (255 sqrt 2)), up to sign
    q = src["quats"] / np.linalg.norm(src["quats"], axis=1, keepdims=True)
    q *= np.sign((q * got["quats"]).sum(1))[:, None]
    small = np.abs(q) < np.abs(q).max(1, keepdims=True)
    assert np.abs(got["quats"] - q)[small].max() <= 1 / (255 * math.sqrt(2)) + 1e-6
    assert np.abs(got["quats"] - q).max() < 0.02 and np.allclose(np.linalg.norm(got["quats"], axis=1), 1)

    # codebook attributes: every value decodes to its nearest codebook entry
    meta = json.loads(zipfile.ZipFile(tmp_path / "s.sog").read("meta.json"))
    for key, value, decoded in (("scales", src["log_scales"], got["log_scales"]),
                                ("sh0", src["sh"][:, 0], got["sh"][:, 0])):
        codebook = np.array(meta[key]["codebook"], np.float32).astype(np.float64)
        nearest = np.abs(value.astype(np.float32)[..., None] - codebook).min(-1)
        np.testing.assert_allclose(np.abs(decoded - value.astype(np.float32)), nearest, atol=1e-6)
    assert np.abs(_sigmoid(got["opacity_logits"]) - _sigmoid(src["opacity_logits"])).max() <= 0.5 / 255 + 1e-9

    # SH bands 1-3: a palette of 2048 centroids for 3000 random vectors keeps the error well under their spread
    assert meta["shN"]["count"] == 2048 == _quantize.palette_size(3000)
    err = np.sqrt(((got["sh"][:, 1:] - src["sh"][:, 1:]) ** 2).mean())
    assert err < 0.6 * src["sh"][:, 1:].std()


def test_small_alphabets_round_trip_exactly(tmp_path):
    """Attributes drawn from at most 256 values (and SH from few vectors) have exact codebooks and palette."""
    rng = np.random.default_rng(0)
    n = 2000
    means = rng.uniform(-1, 1, (n, 3))
    quats = rng.normal(size=(n, 4))
    log_scales = rng.choice(np.linspace(-6, -1, 40), (n, 3))
    alpha = rng.integers(1, 255, n) / 255
    opacity_logits = np.log(alpha) - np.log1p(-alpha)
    dc = rng.choice(np.linspace(-2, 2, 50), (n, 3))
    vectors = rng.choice(np.linspace(-0.5, 0.5, 30), (12, 15, 3))  # 12 distinct band 1-3 vectors
    sh = np.concatenate([dc[:, None], vectors[rng.integers(0, 12, n)]], axis=1)
    splats = Splats.from_numpy(means=means, quats=quats, log_scales=log_scales, opacity_logits=opacity_logits,
                               sh=sh)
    (tmp_path / "a").mkdir()
    sog.write(splats, tmp_path / "a" / "meta.json")
    back = _arrays(sog.read(tmp_path / "a", dtype=torch.float64))
    src = _arrays(splats)
    order = morton_order(src["means"])
    f32 = lambda x: x.astype(np.float32).astype(np.float64)  # noqa: E731
    np.testing.assert_array_equal(back["log_scales"], f32(src["log_scales"][order]))
    np.testing.assert_array_equal(back["sh"], f32(src["sh"][order]))
    # opacities that are multiples of 1/255 are stored exactly too
    np.testing.assert_allclose(_sigmoid(back["opacity_logits"]), alpha[order], atol=1e-12)
    meta = json.loads((tmp_path / "a" / "meta.json").read_text())
    assert meta["shN"]["count"] == 12  # one centroid per distinct vector


def test_sh_free_and_degree_one_scenes(tmp_path):
    for degree in (0, 1):
        splats = random_splats(500, sh_degree=degree, seed=degree)
        sog.write(splats, tmp_path / f"d{degree}.sog")
        back = sog.read(tmp_path / f"d{degree}.sog")
        names = set(zipfile.ZipFile(tmp_path / f"d{degree}.sog").namelist())
        assert back.sh_degree == degree and len(back) == 500
        assert ("shN_labels.webp" in names) == (degree > 0)
        # the bundle is an uncompressed ZIP with meta.json last, as splat-transform writes it
        infos = zipfile.ZipFile(tmp_path / f"d{degree}.sog").infolist()
        assert all(i.compress_type == zipfile.ZIP_STORED for i in infos) and infos[-1].filename == "meta.json"


def test_texture_size_and_palette_size_rules():
    assert sog.texture_size(1) == (4, 4)
    assert sog.texture_size(4721) == (72, 68)  # splat-transform's fruit_drops images
    assert sog.texture_size(1_000_000) == (1000, 1000)
    assert [_quantize.palette_size(n) for n in (1, 3, 1023, 4721, 14051, 152_746, 1_000_000)] == [
        1, 2, 512, 4096, 8192, 65536, 65536]


def test_writes_are_deterministic_and_atomic(tmp_path):
    splats = random_splats(800, sh_degree=2, seed=3)
    sog.write(splats, tmp_path / "a.sog")
    sog.write(splats, tmp_path / "b.sog")
    assert (tmp_path / "a.sog").read_bytes() == (tmp_path / "b.sog").read_bytes()
    bad = Splats.from_numpy(**{k: v.copy() for k, v in splats.numpy().items()})
    bad.means[0, 0] = float("nan")
    before = (tmp_path / "a.sog").read_bytes()
    with pytest.raises(sf.errors.SplatValidationError):
        sog.write(bad, tmp_path / "a.sog")
    assert (tmp_path / "a.sog").read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.sog", "b.sog"]


def test_folder_form_needs_an_existing_folder(tmp_path):
    for name in ("meta.json", "s.sog"):
        with pytest.raises(FileNotFoundError, match="missing does not exist"):
            sog.write(random_splats(10), tmp_path / "missing" / name)
    assert list(tmp_path.iterdir()) == []


def test_atomic_write_files_leaves_targets_alone_on_failure(tmp_path):
    (tmp_path / "one").write_bytes(b"old")
    with pytest.raises(TypeError):
        atomic_write_files(tmp_path, {"one": b"new", "two": "not bytes"})  # type: ignore[dict-item]
    assert (tmp_path / "one").read_bytes() == b"old" and sorted(p.name for p in tmp_path.iterdir()) == ["one"]
    atomic_write_files(tmp_path, {"one": b"new", "two": b"2"})
    assert (tmp_path / "one").read_bytes() == b"new" and (tmp_path / "two").read_bytes() == b"2"


# ------------------------------------------------------------------ codebooks and palette
def test_quantize_1d_known_answers():
    codebook, labels = _quantize.quantize_1d(np.array([[3.0, 1.0], [2.0, 1.0]]))
    assert codebook[:3].tolist() == [1.0, 2.0, 3.0] and (codebook[3:] == 3.0).all()
    # ties go to the upper entry, as in splat-transform's binary search: 3 takes the last of the padding
    assert labels.tolist() == [[255, 0], [1, 0]]
    codebook, labels = _quantize.quantize_1d(np.full(10, 0.25))
    assert (codebook == np.float32(0.25)).all() and (labels == 0).all()
    x = np.random.default_rng(1).normal(size=50_000)
    codebook, labels = _quantize.quantize_1d(x)
    assert np.all(np.diff(codebook) >= 0)
    # each value's label is its nearest entry (ties to the upper one)
    nearest = np.abs(x.astype(np.float32)[:, None] - codebook[None]).min(1)
    np.testing.assert_allclose(np.abs(codebook[labels] - x.astype(np.float32)), nearest, atol=1e-7)


def test_inverted_file_finds_the_centroid_a_point_sits_on():
    rng = np.random.default_rng(2)
    c = rng.normal(size=(4096, 45)).astype(np.float32)
    truth = rng.integers(0, 4096, 20_000)
    x = (c[truth] + 1e-4 * rng.normal(size=(20_000, 45))).astype(np.float32)
    search = _quantize._InvertedFile(len(c), torch.Generator().manual_seed(0))
    # a point and its centroid share a group unless they sit on a boundary between two group centres
    assert (search.nearest(x, c, None) == truth).mean() > 0.999


def test_inverted_file_is_exact_when_probing_every_group(monkeypatch):
    rng = np.random.default_rng(3)
    c = rng.normal(size=(1024, 45)).astype(np.float32)
    x = rng.normal(size=(5000, 45)).astype(np.float32)
    monkeypatch.setattr(_quantize, "PROBES", 10_000)
    search = _quantize._InvertedFile(len(c), torch.Generator().manual_seed(0))
    exact = _quantize._nearest_exact(torch.from_numpy(x), torch.from_numpy(c)).numpy()
    found = search.nearest(x, c, None)
    d = lambda i: ((x - c[i]) ** 2).sum(1)  # noqa: E731
    assert (found == exact).mean() > 0.999 and np.allclose(d(found), d(exact), rtol=1e-5)


def test_inverted_file_never_moves_a_point_farther():
    rng = np.random.default_rng(4)
    c = rng.normal(size=(4096, 45)).astype(np.float32)
    x = rng.normal(size=(20_000, 45)).astype(np.float32)
    previous = _quantize._nearest_exact(torch.from_numpy(x), torch.from_numpy(c)).numpy()
    found = _quantize._InvertedFile(len(c), torch.Generator().manual_seed(0)).nearest(x, c, previous)
    d = lambda i: ((x - c[i]) ** 2).sum(1)  # noqa: E731
    assert (d(found) <= d(previous) + 1e-5).all()


def test_kmeans_search_modes_agree_in_error():
    rng = np.random.default_rng(5)
    blobs = rng.normal(size=(300, 45))
    x = torch.from_numpy((blobs[rng.integers(0, 300, 30_000)] + 0.2 * rng.normal(size=(30_000, 45)))
                         .astype(np.float32))
    errors = {}
    for exact in (True, False):
        passes: list[tuple[int, int]] = []
        c, labels = _quantize.kmeans(x, 1024, iterations=6, seed=0, exact=exact,
                                     progress=lambda done, total, passes=passes: passes.append((done, total)))
        assert passes == [(i, 7) for i in range(1, 8)] and c.shape == (1024, 45) and labels.shape == (30_000,)
        errors[exact] = float(((x - c[labels]) ** 2).sum(1).mean())
    assert errors[False] <= 1.02 * errors[True]


def test_kmeans_with_few_distinct_rows_is_exact():
    x = torch.tensor([[0.0, 1.0], [2.0, 3.0]]).repeat(50, 1)
    c, labels = _quantize.kmeans(x, 8)
    assert torch.equal(c[labels], x) and len(c) == 2


# ------------------------------------------------------------------ splat-transform 3.7
def test_same_texels_and_codebooks_as_splat_transform(tmp_path, shared_scene, splat_transform):
    """Same scene, same settings: same Morton order, codebooks and codes; we round where it truncates."""
    src = shared_scene("fruit_drops_sh3.ply")
    theirs, ours = tmp_path / "theirs", tmp_path / "ours"
    theirs.mkdir()
    ours.mkdir()
    _convert(splat_transform, src, theirs / "meta.json")
    with pytest.warns(sf.errors.DataLossWarning, match="transform"):  # the PLY's extra column
        sog.write(sf.load(src), ours / "meta.json")
    mt, mo = (json.loads((d / "meta.json").read_text()) for d in (theirs, ours))
    n = mt["count"]
    assert mo["count"] == n and mt["version"] == mo["version"] == 2
    for key in ("scales", "sh0"):
        assert np.array_equal(np.float32(mo[key]["codebook"]), np.float32(mt[key]["codebook"])), key
    np.testing.assert_allclose(mo["means"]["mins"], mt["means"]["mins"], rtol=1e-12)
    np.testing.assert_allclose(mo["means"]["maxs"], mt["means"]["maxs"], rtol=1e-12)
    assert mo["shN"]["bands"] == mt["shN"]["bands"] == 3

    code = lambda d: _texels(d, "means_l.webp", n)[:, :3] + 256 * _texels(d, "means_u.webp", n)[:, :3]  # noqa: E731
    assert set(np.unique(code(ours) - code(theirs))) <= {0, 1}  # the same splat in every texel, rounded
    qt, qo = _texels(theirs, "quats.webp", n), _texels(ours, "quats.webp", n)
    assert np.array_equal(qt[:, 3], qo[:, 3]) and set(np.unique(qo[:, :3] - qt[:, :3])) <= {0, 1}
    assert np.array_equal(_texels(ours, "scales.webp", n), _texels(theirs, "scales.webp", n))
    st, so = _texels(theirs, "sh0.webp", n), _texels(ours, "sh0.webp", n)
    visible = st[:, 3] > 0  # libwebp's default encoder drops the colour of texels whose alpha is 0
    assert np.array_equal(st[visible, :3], so[visible, :3]) and set(np.unique(so[:, 3] - st[:, 3])) <= {0, 1}


@pytest.mark.parametrize("form", ["bundle", "folder"])
def test_our_files_load_in_splat_transform(tmp_path, splat_transform, form):
    splats = random_splats(2500, sh_degree=3, seed=7, extent=3.0)
    path = tmp_path / "s.sog" if form == "bundle" else tmp_path / "meta.json"
    sog.write(splats, path)
    _convert(splat_transform, path, tmp_path / "st.ply")
    _assert_same_decode(sog.read(path), sf.load(tmp_path / "st.ply", dtype=torch.float64))


@pytest.mark.parametrize("name", ["fruit_drops_sh3.ply", "tile_lod1_sh3.ply"])
def test_splat_transform_files_decode_as_it_decodes_them(tmp_path, shared_scene, splat_transform, name):
    _convert(splat_transform, shared_scene(name), tmp_path / "st.sog")
    _convert(splat_transform, tmp_path / "st.sog", tmp_path / "st.ply")
    theirs = sf.load(tmp_path / "st.ply", dtype=torch.float64)
    _assert_same_decode(sf.load(tmp_path / "st.sog", dtype=torch.float64), theirs)
    assert len(theirs) == len(sf.load(shared_scene(name)))


def test_splat_transform_folder_form_decodes_as_it_decodes_it(tmp_path, shared_scene, splat_transform):
    (tmp_path / "st").mkdir()
    _convert(splat_transform, shared_scene("fruit_drops_sh3.ply"), tmp_path / "st" / "meta.json")
    _convert(splat_transform, tmp_path / "st" / "meta.json", tmp_path / "st.ply")
    theirs = sf.load(tmp_path / "st.ply", dtype=torch.float64)
    for path in (tmp_path / "st", tmp_path / "st" / "meta.json"):
        _assert_same_decode(sf.load(path, dtype=torch.float64), theirs)


# ------------------------------------------------------------------ dispatch and damaged files
@pytest.fixture(scope="module")
def scene(tmp_path_factory) -> tuple[Path, Path]:
    folder = tmp_path_factory.mktemp("sog")
    splats = random_splats(600, sh_degree=2, seed=9)
    sog.write(splats, folder / "s.sog")
    (folder / "dir").mkdir()
    sog.write(splats, folder / "dir" / "meta.json")
    return folder / "s.sog", folder / "dir"


def test_dispatch_detects_every_form(scene, tmp_path):
    bundle, folder = scene
    renamed = tmp_path / "scene.bin"
    renamed.write_bytes(bundle.read_bytes())
    for path in (bundle, folder, folder / "meta.json", renamed):
        assert detect_format(path) == "sog"
        assert len(sf.load(path)) == 600
    sf.save(sf.load(bundle), tmp_path / "again.sog")
    assert detect_format(tmp_path / "again.sog") == "sog"
    (tmp_path / "empty").mkdir()
    with pytest.raises(SplatFormatError, match="Is a directory, without the meta.json"):
        detect_format(tmp_path / "empty")


def _members(bundle: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(bundle) as z:
        return {name: z.read(name) for name in z.namelist()}


def _bundle(path: Path, members: dict[str, bytes]) -> Path:
    with zipfile.ZipFile(path, "w") as z:
        for name, data in members.items():
            z.writestr(name, data)
    return path


def _with_meta(members: dict[str, bytes], edit) -> dict[str, bytes]:
    meta = json.loads(members["meta.json"])
    edit(meta)
    return {**members, "meta.json": json.dumps(meta).encode()}


def _webp(rgba: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    Image.fromarray(rgba.astype(np.uint8), "RGBA").save(buffer, "WEBP", lossless=True, exact=True)
    return buffer.getvalue()


def _damaged(members: dict[str, bytes]) -> dict[str, dict[str, bytes]]:
    quats = np.asarray(Image.open(io.BytesIO(members["quats.webp"])).convert("RGBA")).copy()
    quats[0, 5, 3] = 7
    return {
        "no meta": {k: v for k, v in members.items() if k != "meta.json"},
        "meta not json": {**members, "meta.json": b"{not json"},
        "version 1": _with_meta(members, lambda m: m.pop("version")),
        "no codebook": _with_meta(members, lambda m: m["scales"].pop("codebook")),
        "short codebook": _with_meta(members, lambda m: m["sh0"].__setitem__("codebook", [0.0] * 10)),
        "count too big": _with_meta(members, lambda m: m.__setitem__("count", 10_000)),
        "escaping name": _with_meta(members, lambda m: m["quats"].__setitem__("files", ["../quats.webp"])),
        "missing image": {k: v for k, v in members.items() if k != "scales.webp"},
        "image not webp": {**members, "sh0.webp": b"RIFF\x00\x00\x00\x00WEBPjunk"},
        "bad quat tag": {**members, "quats.webp": _webp(quats)},
        "label past palette": _with_meta(members, lambda m: m["shN"].__setitem__("count", 3)),
        "wrong palette width": {**members, "shN_centroids.webp": _webp(np.zeros((2, 17, 4)))},
    }


_EXPECTED = {
    "no meta": "meta.json: no such member", "meta not json": "not valid JSON", "version 1": "version",
    "no codebook": "'scales.codebook'", "short codebook": "'sh0.codebook'", "count too big": "means_l.webp",
    "escaping name": "outside the scene", "missing image": "scales.webp", "image not webp": "sh0.webp",
    "bad quat tag": "quats.webp", "label past palette": "shN_labels.webp",
    "wrong palette width": "shN_centroids.webp",
}


@pytest.mark.parametrize("case", sorted(_EXPECTED))
def test_damaged_bundles_fail_with_one_line_naming_the_part(scene, tmp_path, case):
    path = _bundle(tmp_path / "bad.sog", _damaged(_members(scene[0]))[case])
    with pytest.raises(SplatFormatError, match=_EXPECTED[case]) as err:
        sf.load(path)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("cut", [0.3, 0.9])
def test_truncated_bundle(scene, tmp_path, cut):
    data = scene[0].read_bytes()
    (tmp_path / "cut.sog").write_bytes(data[: int(len(data) * cut)])
    with pytest.raises(SplatFormatError, match="ZIP"):
        sf.load(tmp_path / "cut.sog")


def test_corrupt_member_bytes(scene, tmp_path):
    data = bytearray(scene[0].read_bytes())
    start = data.index(b"RIFF", data.index(b"quats.webp"))  # inside the stored quats image
    data[start + 100] ^= 0xFF
    (tmp_path / "crc.sog").write_bytes(bytes(data))
    with pytest.raises(SplatFormatError, match="quats.webp: corrupt member"):
        sf.load(tmp_path / "crc.sog")


def test_damaged_folder(scene, tmp_path):
    folder = tmp_path / "f"
    folder.mkdir()
    for p in scene[1].iterdir():
        if p.name != "means_u.webp":
            (folder / p.name).write_bytes(p.read_bytes())
    with pytest.raises(SplatFormatError, match="means_u.webp: file not found"):
        sf.load(folder)
