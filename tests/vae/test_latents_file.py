"""The latents file: what `Latents.load` accepts, the typed error for everything else, and latents of
another model."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from splatfield import vae
from splatfield.errors import LatentsFormatError, LatentsModelError, SplatfieldError
from splatfield.vae.codec import Latents


def _arrays(n: int = 4, d: int = 8) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    return {"centers": rng.normal(size=(n, 3)).astype(np.float32), "log_size": np.zeros(n, np.float32),
            "z": rng.normal(size=(n, d)).astype(np.float32), "sh_degree": np.array(0),
            "model_id": np.array("m@1")}


def test_round_trip(tmp_path):
    lat = Latents(torch.randn(5, 3), torch.randn(5), torch.randn(5, 8), 3, "m@1")
    lat.save(tmp_path / "a.npz")
    back = Latents.load(tmp_path / "a.npz")
    assert torch.equal(back.z, lat.z) and back.sh_degree == 3 and back.model_id == "m@1"


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"z": None}, "missing arrays z$"),
        ({"centers": None, "model_id": None}, "missing arrays centers, model_id"),
        ({"z": np.zeros((4, 8), np.int64)}, "z is a 2-d int64 array, expected a 2-d float one"),
        ({"sh_degree": np.array([0, 1])}, "sh_degree is a 1-d int64 array, expected a 0-d integer one"),
        ({"model_id": np.array(3)}, "model_id is a 0-d int64 array, expected a 0-d string one"),
        ({"centers": np.zeros((4, 2), np.float32)}, r"shapes centers \(4, 2\), log_size \(4,\), z \(4, 8\) do not"),
        ({"log_size": np.zeros(3, np.float32)}, "do not agree"),
        ({"sh_degree": np.array(7)}, "sh_degree is 7, expected 0-3"),
        ({"z": np.full((4, 8), np.nan, np.float32)}, "z holds 32 NaN/Inf values"),
    ],
)
def test_malformed_arrays_are_named(tmp_path, change, message):
    arrays = _arrays()
    for name, value in change.items():
        if value is None:
            del arrays[name]
        else:
            arrays[name] = value
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(LatentsFormatError, match=message) as info:
        Latents.load(tmp_path / "bad.npz")
    assert str(tmp_path / "bad.npz") in str(info.value)


def test_files_that_are_not_latents_archives(tmp_path):
    (tmp_path / "text.npz").write_text("hello")
    np.save(tmp_path / "array.npy", np.zeros(3))
    np.savez(tmp_path / "objects.npz", **{**_arrays(), "z": np.array([None, 1], dtype=object)})
    data = (tmp_path / "objects.npz").read_bytes()
    (tmp_path / "cut.npz").write_bytes(data[: len(data) // 2])
    for name in ("text.npz", "array.npy", "cut.npz"):
        with pytest.raises(LatentsFormatError, match="not a latents file"):
            Latents.load(tmp_path / name)
    with pytest.raises(LatentsFormatError, match="cannot read the latents archive"):
        Latents.load(tmp_path / "objects.npz")
    with pytest.raises(FileNotFoundError):
        Latents.load(tmp_path / "missing.npz")


def test_latents_of_another_model_are_a_splatfield_error():
    codec = vae.load("param-sh0")
    lat = Latents(torch.zeros(2, 3), torch.zeros(2), torch.zeros(2, codec.latent_dim), 0, "param-sh3@0123")
    with pytest.raises(LatentsModelError, match="written by model 'param-sh3@0123'") as info:
        codec.decode(lat)
    assert isinstance(info.value, SplatfieldError)
    wrong_dim = Latents(lat.centers, lat.log_size, torch.zeros(2, codec.latent_dim + 1), 0, codec.model_id)
    with pytest.raises(LatentsModelError, match=f"dimension {codec.latent_dim + 1}"):
        codec.decode(wrong_dim)
