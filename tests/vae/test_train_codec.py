"""Training loop (determinism, resume, overfit) and the codec (chunking, latents files, loading)."""

from __future__ import annotations

import csv
import json

import pytest
import torch
from safetensors.torch import load_file

from splatfield import vae
from splatfield.vae.data import random_training_splats
from splatfield.vae.losses import chamfer, kl_divergence
from splatfield.vae.models import SFVAE, ParamVAE
from splatfield.vae.train import TrainConfig, evaluate, lr_at, train

TINY = dict(latent_dim=8, n_points=96, encoder_widths=[16, 32], decoder_width=32, batch_size=8, val_size=8,
            val_every=3, ckpt_every=3, log_every=1, warmup_steps=2, steps=8, loss="chamfer")


def losses(out_dir) -> list[float]:
    with open(out_dir / "log.csv", newline="") as f:
        return [float(r["loss"]) for r in csv.DictReader(f)]


def test_config_json_round_trip(tmp_path):
    cfg = TrainConfig(model="param", sh_degree=3, lr=3e-4, encoder_widths=[8, 16])
    cfg.save(tmp_path / "c.json")
    assert TrainConfig.from_json(tmp_path / "c.json") == cfg
    (tmp_path / "bad.json").write_text(json.dumps({"lr": 1e-3, "lr_typo": 1}))
    with pytest.raises(ValueError, match="lr_typo"):
        TrainConfig.from_json(tmp_path / "bad.json")
    with pytest.raises(ValueError):
        TrainConfig(model="sfvae", loss="none")
    assert TrainConfig(samples=2500, batch_size=1000).total_steps == 3


def test_lr_schedule():
    cfg = TrainConfig(lr=1e-3, warmup_steps=10, steps=110, min_lr_ratio=0.1)
    assert lr_at(cfg, 0) == pytest.approx(1e-4)
    assert lr_at(cfg, 10) == pytest.approx(1e-3)
    assert lr_at(cfg, 60) == pytest.approx(1e-3 * (0.1 + 0.9 * 0.5))
    assert lr_at(cfg, 110) == pytest.approx(1e-4)


def test_same_seed_same_losses_and_resume_is_exact(tmp_path):
    cfg = TrainConfig(**TINY)
    full = train(cfg, tmp_path / "a", progress=False)
    again = train(cfg, tmp_path / "b", resume=False, progress=False)
    assert losses(tmp_path / "a") == losses(tmp_path / "b")
    assert len(losses(tmp_path / "a")) == 8
    # interrupted after 4 steps (between checkpoints), then resumed to the end
    part = train(cfg, tmp_path / "c", progress=False, stop_after=4)
    assert "step-0000004" in str(part)
    resumed = train(cfg, tmp_path / "c", progress=False)
    wa, wc = load_file(full), load_file(resumed)
    assert wa.keys() == wc.keys() and all(torch.equal(wa[k], wc[k]) for k in wa)
    assert losses(tmp_path / "c") == losses(tmp_path / "a")
    assert load_file(again).keys() == wa.keys()
    with open(tmp_path / "c" / "val.csv", newline="") as f:
        val = list(csv.DictReader(f))
    assert [int(r["step"]) for r in val] == [3, 6, 8]
    assert {"w2", "recon", "kl", "log_scale_mae", "cov_rel_err", "opacity_mae", "rgb_mae"} <= set(val[0])
    assert len(list((tmp_path / "c" / "checkpoints").iterdir())) == 2  # keep_checkpoints
    with pytest.raises(ValueError, match="lr"):
        train(TrainConfig(**{**TINY, "lr": 5e-3}), tmp_path / "c", progress=False)


def test_param_vae_trains_with_theta_and_field_loss(tmp_path):
    cfg = TrainConfig(**{**TINY, "model": "param", "sh_degree": 1, "loss": "w2", "steps": 3, "sinkhorn_final_iters": 4,
                         "param_width": 24})
    path = train(cfg, tmp_path, progress=False)
    codec = vae.load(path)
    assert isinstance(codec.model, ParamVAE) and codec.sh_degree == 1
    with open(tmp_path / "log.csv", newline="") as f:
        row = next(csv.DictReader(f))
    assert float(row["theta"]) > 0 and float(row["recon"]) > 0


def test_overfit_a_handful_of_gaussians():
    torch.manual_seed(0)
    from splatfield.field import sample

    fixed = random_training_splats(6, 0, torch.Generator().manual_seed(0))
    cloud = sample(fixed, n_points=96).cloud().float()
    model = SFVAE(latent_dim=8, n_points=96, encoder_widths=(32, 64), decoder_width=64)
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    history = []
    for _ in range(80):
        recon, mu, logvar = model(cloud)
        loss = chamfer(recon, cloud).mean() + 1e-5 * kl_divergence(mu, logvar).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        history.append(loss.item())
    assert min(history[-10:]) < 0.1 * history[0]


def test_init_starts_from_a_trained_model(tmp_path):
    first = train(TrainConfig(**{**TINY, "steps": 3}), tmp_path / "a", progress=False)
    # a second stage at learning rate 0 keeps the first stage's weights (BatchNorm statistics move on)
    frozen = TrainConfig(**{**TINY, "steps": 2, "lr": 0.0, "seed": 1, "init": str(tmp_path / "a")})
    second = train(frozen, tmp_path / "b", progress=False)
    wa, wb = load_file(first), load_file(second)
    assert all(torch.equal(wa[k], wb[k]) for k in wa if "running" not in k and "num_batches" not in k)
    other = TrainConfig(**{**TINY, "steps": 1, "decoder_width": 16, "init": str(first)})
    with pytest.raises(ValueError, match="another architecture: differs in decoder_width"):
        train(other, tmp_path / "c", progress=False)


@pytest.fixture(scope="module")
def trained_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    train(TrainConfig(**{**TINY, "sh_degree": 1, "steps": 3}), out, progress=False)
    return out


def test_codec_chunking_and_latents_file(trained_dir, tmp_path):
    codec = vae.load(trained_dir, precision="float32")
    s = random_training_splats(50, 1, torch.Generator().manual_seed(2))
    s = s.replace(means=torch.randn(50, 3))
    whole = codec.encode(s)
    codec.chunk_size = 7
    calls = []
    chunked = codec.encode(s, progress=lambda done, total: calls.append((done, total)))
    assert calls[-1] == (50, 50) and len(calls) == 8
    assert torch.allclose(whole.z, chunked.z, atol=1e-6) and torch.equal(whole.centers, chunked.centers)
    assert whole.z.shape == (50, 8) and whole.log_size.shape == (50,) and whole.sh_degree == 1
    dec_chunked = codec.decode(chunked)
    codec.chunk_size = 1000
    dec_whole = codec.decode(whole)
    assert len(dec_whole) == 50 and dec_whole.sh_degree == 1
    assert torch.allclose(dec_whole.means, s.means)
    assert torch.allclose(dec_whole.covariances, dec_chunked.covariances, atol=1e-5)
    assert len(codec.reconstruct(s)) == 50
    whole.save(tmp_path / "lat.npz")
    back = vae.Latents.load(tmp_path / "lat.npz")
    assert torch.equal(back.z, whole.z) and back.model_id == whole.model_id and back.sh_degree == 1
    # latents of another model are refused
    other = vae.VAECodec(codec.model, "other@0")
    with pytest.raises(ValueError, match="decode them with the model"):
        other.decode(back)
    # eval-mode evaluation runs on a trained model
    metrics = evaluate(codec.model, s[:10], TrainConfig(**{**TINY, "sh_degree": 1}), torch.device("cpu"))
    assert metrics["w2"] >= 0 and metrics["log_scale_mae"] >= 0


def test_codec_network_batches_and_precision(trained_dir, monkeypatch):
    s = random_training_splats(300, 1, torch.Generator().manual_seed(3))
    fp32 = vae.load(trained_dir, precision="float32")
    assert fp32.precision == "float32"
    ref = fp32.encode(s)
    monkeypatch.setattr(vae, "NETWORK_BATCH", 7)  # many network calls per chunk: same latents
    assert torch.allclose(fp32.encode(s).z, ref.z, atol=1e-5)
    bf16 = vae.load(trained_dir, precision="bfloat16")
    assert bf16.model_id == fp32.model_id
    z16 = bf16.encode(s).z
    assert z16.dtype == torch.float32 and not torch.equal(z16, ref.z)
    assert (z16 - ref.z).abs().max() < 0.05 * ref.z.abs().max()
    dec32, dec16 = fp32.decode(ref), bf16.decode(ref)
    assert torch.allclose(dec16.means, dec32.means)
    assert (dec16.covariances - dec32.covariances).abs().max() < 0.05 * dec32.covariances.abs().max()
    assert vae.load(trained_dir).precision == ("bfloat16" if vae.bf16_matmul_supported() else "float32")
    with pytest.raises(ValueError, match="precision"):
        vae.load(trained_dir, precision="half")


def test_load_resolution(trained_dir, tmp_path):
    assert vae.load(trained_dir / "model.safetensors").model_id == vae.load(trained_dir).model_id.replace(
        trained_dir.name, "model")
    ckpt = vae.load(trained_dir / "checkpoints" / "step-0000003" / "model.safetensors")
    assert ckpt.latent_dim == 8
    with pytest.raises(FileNotFoundError, match="sfvae-sh0"):
        vae.load("sfvae-sh9")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="neither"):
        vae.load(tmp_path / "empty")
