"""encode_file / decode_file / reconstruct_file: the codec fed a chunk at a time gives what it gives whole."""

from __future__ import annotations

import pytest
import torch

import splatfield as sf
from splatfield import vae
from splatfield.example import random_splats
from splatfield.vae.files import decode_file, encode_file, reconstruct_file


@pytest.fixture(scope="module")
def codec():
    return vae.load("sfvae-sh0")


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    path = tmp_path_factory.mktemp("scene") / "scene.ply"
    sf.save(random_splats(700, 0, seed=3), path)
    return path


def test_reconstruct_file_streamed_equals_whole(codec, scene, tmp_path):
    whole = codec.reconstruct(sf.load(scene))
    seen = []
    info = reconstruct_file(codec, scene, tmp_path / "out.ply", chunk_size=256,
                            progress=lambda done, total: seen.append((done, total)))
    assert info.count == 700 and seen == [(256, 700), (512, 700), (700, 700)]
    assert sf.load(tmp_path / "out.ply") == whole
    reconstruct_file(codec, scene, tmp_path / "out.spz", chunk_size=256)  # the precision pass, then streamed
    sf.save(whole, tmp_path / "whole.spz")
    assert sf.load(tmp_path / "out.spz") == sf.load(tmp_path / "whole.spz")


def test_encode_file_then_decode_file(codec, scene, tmp_path):
    latents = encode_file(codec, scene, tmp_path / "z.npz", chunk_size=300)  # rounded up to 512
    expected = codec.encode(sf.load(scene))
    for name in ("centers", "log_size", "z"):
        torch.testing.assert_close(getattr(latents, name), getattr(expected, name), rtol=0, atol=0)
    loaded = vae.Latents.load(tmp_path / "z.npz")
    assert torch.equal(loaded.z, expected.z) and loaded.model_id == codec.model_id
    decode_file(codec, loaded, tmp_path / "d.compressed.ply", chunk_size=256)
    sf.save(codec.decode(expected), tmp_path / "whole.compressed.ply")
    got, want = sf.load(tmp_path / "d.compressed.ply"), sf.load(tmp_path / "whole.compressed.ply")
    assert len(got) == len(want) == 700
    # Morton-sorted per 256-splat chunk here, over the whole scene there: the same colours in another order
    torch.testing.assert_close(got.sh[:, 0].sort(0).values, want.sh[:, 0].sort(0).values, atol=0.05, rtol=0)


def test_a_whole_scene_format_goes_through_in_one_piece(codec, scene, tmp_path):
    sf.save(sf.load(scene), tmp_path / "scene.splat")
    info = reconstruct_file(codec, tmp_path / "scene.splat", tmp_path / "out.splat", chunk_size=256)
    assert info.count == 700
    expected = codec.reconstruct(sf.load(tmp_path / "scene.splat"))
    sf.save(expected, tmp_path / "expected.splat")
    assert (tmp_path / "out.splat").read_bytes() == (tmp_path / "expected.splat").read_bytes()
