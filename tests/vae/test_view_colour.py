"""View-dependent colour through the SF-VAE: encoder channels, SH colour head, view loss, old configs unchanged."""

from __future__ import annotations

import math

import pytest
import torch

from splatfield.field import Field, invert, sample, sphere_template
from splatfield.sh import sh_basis
from splatfield.vae.data import GaussianDistribution, random_training_splats
from splatfield.vae.losses import view_colour_mse
from splatfield.vae.models import SFVAE, model_from_config, view_colour_features
from splatfield.vae.train import TrainConfig, batch_losses

SMALL = dict(latent_dim=8, n_points=144, encoder_widths=[16, 32], decoder_width=32, sh_degree=3,
             pooling="max+mean", geometry="affine")


def _splats(n: int = 24, seed: int = 0):
    dist = GaussianDistribution(band_sh_std=(0.2, 0.15, 0.1), sh_channel_corr=0.5)
    return random_training_splats(n, 3, torch.Generator().manual_seed(seed), dist)


def test_view_colour_features_average_to_the_band_coefficients():
    s = _splats()
    feats = view_colour_features(sample(s), 3)
    assert feats.shape == (24, 144, 45) and feats.dtype == torch.float64
    coeffs = feats.reshape(24, 144, 15, 3).mean(1) * 4 * math.pi
    assert torch.allclose(coeffs, s.sh[:, 1:].double(), atol=1e-6)
    assert view_colour_features(sample(s.with_sh_degree(0)), 0).shape == (24, 144, 0)


def test_sh_head_decodes_exact_fields_that_invert_to_its_coefficients():
    model = SFVAE(**SMALL, colour_input="sh", colour_head="sh").eval()
    assert model.input_channels == 7 + 45
    wanted = _splats(1, seed=5).sh[0]                                # (16, 3) coefficients with bands 1-3
    last = model.g_f.body[-1]
    with torch.no_grad():  # the head then outputs `wanted` and opacity 0.7 for every latent
        last.weight.zero_()
        last.bias.copy_(torch.cat([wanted.reshape(-1), torch.tensor([0.7])]))
        z = torch.randn(6, 8)
        cloud, sh = model.decode_with_sh(z)
    assert torch.allclose(sh, wanted.expand(6, 16, 3))
    back = invert(Field.from_cloud(cloud.double(), torch.zeros(6, 3, dtype=torch.float64),
                                   torch.zeros(6, dtype=torch.float64), 3))
    assert torch.allclose(back.sh, wanted.expand(6, 16, 3), atol=1e-5)
    assert torch.allclose(back.opacities, torch.full((6,), 0.7), atol=1e-6)


def test_points_head_sh_is_the_least_squares_fit_of_its_colours():
    model = SFVAE(**SMALL).eval()
    with torch.no_grad():
        cloud, sh = model.decode_with_sh(torch.randn(5, 8))
    back = invert(Field.from_cloud(cloud.double(), torch.zeros(5, 3, dtype=torch.float64),
                                   torch.zeros(5, dtype=torch.float64), 3))
    assert torch.allclose(back.sh, sh, atol=1e-5)
    with pytest.raises(ValueError, match="affine"):
        SFVAE(**{**SMALL, "geometry": "mlp"}).decode_with_sh(torch.randn(2, 8))
    with pytest.raises(ValueError, match="affine"):
        SFVAE(**{**SMALL, "geometry": "mlp"}, colour_head="sh")


def test_old_configs_build_the_old_architecture():
    old = {"kind": "sfvae", "latent_dim": 32, "n_points": 144, "encoder_widths": [64, 128, 256],
           "decoder_width": 256, "decoder_depth": 2, "sh_degree": 3, "activation": "relu",
           "detach_points": True, "pooling": "max+mean", "geometry": "affine"}  # as in the shipped files
    model = model_from_config(old)
    assert model.colour_input == "rgb" and model.colour_head == "points" and model.input_channels == 7
    assert sum(p.numel() for p in model.parameters()) == 228_173
    # at SH degree 0 the new encoder input is the old one: same network
    assert SFVAE(**{**SMALL, "sh_degree": 0}, colour_input="sh").input_channels == 7


def test_view_colour_mse_is_the_mean_squared_colour_error_over_the_sphere():
    a, b = _splats(4, seed=1).sh, _splats(4, seed=2).sh
    dirs = sphere_template(144, torch.float64)  # a 7-design: exact mean of degree-6 polynomials
    basis = sh_basis(3, dirs)[:, 1:]
    diff = torch.einsum("pk,nkc->npc", basis, (a - b)[:, 1:].double())
    assert torch.allclose(view_colour_mse(a, b).double(), diff.pow(2).sum(-1).mean(1), atol=1e-6)
    assert torch.equal(view_colour_mse(a, a), torch.zeros(4))


def test_default_distribution_draws_the_old_stream():
    g1, g2 = torch.Generator().manual_seed(3), torch.Generator().manual_seed(3)
    new = random_training_splats(50, 3, g1)
    sh = torch.randn(50, 16, 3, generator=g2) * 0.05  # the generator before per-band spreads
    sh[:, 0] = torch.randn(50, 3, generator=g2)
    assert torch.equal(new.sh, sh)


def test_band_spread_and_channel_correlation():
    dist = GaussianDistribution(band_sh_std=(0.3, 0.2, 0.1), sh_channel_corr=0.8)
    s = random_training_splats(20000, 3, torch.Generator().manual_seed(0), dist)
    for band, std in zip((1, 2, 3), (0.3, 0.2, 0.1), strict=True):
        coeffs = s.sh[:, band * band:(band + 1) ** 2]
        assert float(coeffs.std()) == pytest.approx(std, rel=0.03)
        corr = torch.corrcoef(coeffs.reshape(-1, 3).T)
        assert float(corr[0, 1]) == pytest.approx(0.8, abs=0.03)
    with pytest.raises(ValueError, match="sh_channel_corr"):
        GaussianDistribution(sh_channel_corr=1.5)
    with pytest.raises(ValueError, match="band_sh_std"):
        GaussianDistribution(band_sh_std=(0.1, 0.2))


def test_spread_range_scales_each_gaussians_bands_log_uniformly():
    lo, hi = 0.1, 1.0
    dist = GaussianDistribution(band_sh_std=(0.2, 0.2, 0.2), sh_spread_range=(lo, hi))
    s = random_training_splats(20000, 3, torch.Generator().manual_seed(0), dist)
    # E[f^2] for f log-uniform on [lo, hi] is (hi^2 - lo^2) / (2 ln(hi / lo))
    mean_square = (hi ** 2 - lo ** 2) / (2 * math.log(hi / lo))
    assert float(s.sh[:, 1:].std()) == pytest.approx(0.2 * mean_square ** 0.5, rel=0.03)
    assert float(s.sh[:, 0].std()) == pytest.approx(1.0, rel=0.03)  # the DC is not scaled
    # One factor per Gaussian: its bands share it, so their norms are correlated across Gaussians.
    norms = s.sh[:, 1:4].norm(dim=(1, 2)).log(), s.sh[:, 9:16].norm(dim=(1, 2)).log()
    assert float(torch.corrcoef(torch.stack(norms))[0, 1]) > 0.6
    with pytest.raises(ValueError, match="sh_spread_range"):
        GaussianDistribution(sh_spread_range=(1.0, 0.5))
    cfg = TrainConfig(sh_degree=3, sh_spread_range=[lo, hi])
    assert cfg.distribution().sh_spread_range == (lo, hi)
    assert TrainConfig.from_dict(cfg.to_dict()) == cfg


@pytest.mark.parametrize("model", ["sfvae", "param"])
def test_view_weight_adds_the_view_term(model):
    cfg = TrainConfig(model=model, loss="chamfer", matching="direction", lam=2.0, view_weight=10.0, beta=1e-4,
                      band_sh_std=[0.2, 0.15, 0.1], colour_input="sh", colour_head="sh",
                      **{k: v for k, v in SMALL.items() if k not in ("n_points",)})
    torch.manual_seed(0)
    net = cfg.build_model().train()
    s = _splats(16)
    terms = batch_losses(net, s, cfg, cfg.field_loss(), torch.device("cpu"))
    assert terms["view"] > 0
    expected = terms["recon"] + 10.0 * terms["view"] + 1e-4 * terms["kl"]
    if model == "param":
        expected = expected + terms["theta"]
    assert float(terms["loss"].detach()) == pytest.approx(float(expected.detach()), rel=1e-6)
    terms["loss"].backward()  # differentiable through the colour head / the decoded SH
    assert all(p.grad is not None for p in net.parameters() if p.requires_grad)
    with pytest.raises(ValueError, match="affine"):
        TrainConfig(view_weight=1.0, geometry="mlp")


@pytest.mark.parametrize("colour_input", ["sh", "sh+mean"])
def test_sh_inputs_encode_and_train(colour_input):
    model = SFVAE(**SMALL, colour_input=colour_input, colour_head="sh").train()
    s = _splats(8)
    x = model.encoder_input(sample(s))
    assert x.shape == (8, 144, 52) and x.dtype == torch.float32
    mu, logvar = model.encode(x)
    assert mu.shape == logvar.shape == (8, 8)
    cloud, sh = model.decode_with_sh(mu)
    (view_colour_mse(sh, s.sh).mean() + cloud.pow(2).mean()).backward()
    assert model.view_norm.weight.grad is not None
    assert (model.view_mean_norm is not None) == (colour_input == "sh+mean")
