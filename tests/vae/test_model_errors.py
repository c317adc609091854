"""Model files that cannot be used, and init models that do not fit, raise typed one-line errors."""

from __future__ import annotations

import json
import os

import pytest
import torch
from safetensors import safe_open
from safetensors.torch import save, save_file

from splatfield import vae
from splatfield.errors import ConfigMismatchError, ModelFileError, SplatfieldError
from splatfield.vae.model_file import PRETRAINED_DIR
from splatfield.vae.train import META_KEY, TrainConfig, load_model, save_model, train

TINY = dict(latent_dim=4, n_points=96, encoder_widths=[8, 8], decoder_width=8, batch_size=8, val_size=4,
            warmup_steps=1, steps=1, loss="chamfer")


def model_error(path) -> str:
    """The message of the ModelFileError that loading ``path`` raises (checked to be one line naming it)."""
    with pytest.raises(ModelFileError) as info:
        load_model(path)
    message = str(info.value)
    assert str(path) in message and "\n" not in message
    return message


@pytest.fixture
def tiny_model_file(tmp_path):
    torch.manual_seed(0)
    path = tmp_path / "tiny.safetensors"
    save_model(TrainConfig(**TINY).build_model(), path, step=0)
    return path


def rewrite(src, dst, tensors=None, metadata=None) -> None:
    """Copy the model file ``src`` to ``dst`` with its tensors and/or metadata replaced."""
    with safe_open(str(src), framework="pt") as f:
        old_tensors = {k: f.get_tensor(k) for k in f.keys()}
        old_metadata = f.metadata()
    dst.write_bytes(save(old_tensors if tensors is None else tensors,
                         metadata=old_metadata if metadata is None else metadata))


def test_model_file_error_is_a_splatfield_value_error():
    assert issubclass(ModelFileError, SplatfieldError) and issubclass(ModelFileError, ValueError)
    assert issubclass(ConfigMismatchError, SplatfieldError) and issubclass(ConfigMismatchError, ValueError)


def test_random_bytes_and_text_are_not_safetensors(tmp_path):
    noise = tmp_path / "noise.safetensors"
    noise.write_bytes(os.urandom(4096))
    assert "is not a readable safetensors file" in model_error(noise)
    empty = tmp_path / "empty.safetensors"
    empty.write_bytes(b"")
    assert "header too small" in model_error(empty)


@pytest.mark.parametrize("keep", [0.5, 0.999], ids=["half", "all-but-the-end"])
def test_truncated_shipped_model(tmp_path, keep):
    data = (PRETRAINED_DIR / "param-sh0.safetensors").read_bytes()
    cut = tmp_path / "cut.safetensors"
    cut.write_bytes(data[: int(len(data) * keep)])
    assert "is not a readable safetensors file (truncated or corrupt?)" in model_error(cut)


def test_foreign_safetensors_without_metadata(tmp_path):
    foreign = tmp_path / "foreign.safetensors"
    save_file({"embeddings.weight": torch.zeros(3, 2)}, foreign)
    assert model_error(foreign).endswith(f"is not a splatfield VAE model file: it has no '{META_KEY}' metadata")


@pytest.mark.parametrize(("meta", "why"), [
    ("{not json", "JSONDecodeError"),
    (json.dumps({"step": 0}), "KeyError: 'config'"),
    (json.dumps({"config": {"kind": "transformer"}}), "unknown model kind 'transformer'"),
    (json.dumps({"config": {"kind": "sfvae", "n_points": 33}}), "supports n_points in [96, 144], got 33"),
    (json.dumps({"config": {"kind": "param", "heads": 8}}), "unexpected keyword argument 'heads'"),
])
def test_metadata_that_builds_no_model(tiny_model_file, tmp_path, meta, why):
    bad = tmp_path / "bad_meta.safetensors"
    rewrite(tiny_model_file, bad, metadata={META_KEY: meta})
    message = model_error(bad)
    assert f"its '{META_KEY}' metadata does not describe a model" in message and why in message


def test_weights_that_do_not_fit_the_architecture(tiny_model_file, tmp_path):
    with safe_open(str(tiny_model_file), framework="pt") as f:
        tensors = {k: f.get_tensor(k) for k in f.keys()}
        meta = json.loads(f.metadata()[META_KEY])

    # the same weights described as a wider decoder: its 12 tensors that depend on decoder_width do not fit
    wider = tmp_path / "wider.safetensors"
    rewrite(tiny_model_file, wider, metadata={META_KEY: json.dumps({**meta, "config": {**meta["config"],
                                                                                      "decoder_width": 12}})})
    message = model_error(wider)
    assert message.endswith(
        "weights do not fit the sfvae architecture in its metadata: size mismatch for g_c.point_in.weight: "
        "copying a param with shape torch.Size([8, 3]) from checkpoint, the shape in current model is "
        "torch.Size([12, 3]); size mismatch for g_c.latent_in.weight: copying a param with shape "
        "torch.Size([8, 4]) from checkpoint, the shape in current model is torch.Size([12, 4]) and 10 more")

    dropped = sorted(tensors)[0]
    missing = tmp_path / "missing.safetensors"
    rewrite(tiny_model_file, missing, tensors={k: v for k, v in tensors.items() if k != dropped})
    assert model_error(missing).endswith(f"in its metadata: missing {dropped}")

    extra = tmp_path / "extra.safetensors"
    rewrite(tiny_model_file, extra, tensors={**tensors, "lm_head.weight": torch.zeros(2), "lm_head.b": torch.zeros(2)})
    assert model_error(extra).endswith("in its metadata: unexpected lm_head.b, lm_head.weight")


def test_loading_still_reads_good_files(tiny_model_file):
    model, meta = load_model(tiny_model_file)
    assert meta["step"] == 0 and model.config == TrainConfig(**TINY).build_model().config
    assert not model.training
    for name in vae.available_models():
        assert load_model(PRETRAINED_DIR / f"{name}.safetensors")[0].kind == name.split("-")[0]


def test_init_of_another_architecture_names_the_fields(tiny_model_file, tmp_path):
    cfg = TrainConfig(**{**TINY, "decoder_width": 16, "latent_dim": 6, "init": str(tiny_model_file)})
    with pytest.raises(ConfigMismatchError) as info:
        train(cfg, tmp_path / "run", progress=False)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"init model {str(tiny_model_file)!r} has another architecture: "
                              "differs in decoder_width, latent_dim (")
    assert "decoder_width: 16 in the config, 8 in the model" in message
    assert "latent_dim: 6 in the config, 4 in the model" in message
    assert not (tmp_path / "run" / "latest.json").exists()


def test_init_from_a_corrupt_file_is_a_model_file_error(tmp_path):
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(b"\x00" * 100)
    with pytest.raises(ModelFileError, match="bad.safetensors is not a readable safetensors file"):
        train(TrainConfig(**{**TINY, "init": str(bad)}), tmp_path / "run", progress=False)
