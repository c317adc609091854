"""Training data generator and the two models: shapes, distributions, configs, representations."""

from __future__ import annotations

import json

import pytest
import torch

from splatfield.splats import Splats
from splatfield.vae.data import GaussianDistribution, SplatStream, random_training_splats, validation_splats
from splatfield.vae.models import (
    LOGVAR_RANGE,
    SFVAE,
    ParamVAE,
    count_parameters,
    default_sfvae_params,
    model_from_config,
)


def test_random_training_splats_distribution():
    s = random_training_splats(4000, 2, torch.Generator().manual_seed(0))
    assert len(s) == 4000 and s.sh.shape == (4000, 9, 3)
    assert torch.all(s.means == 0)
    assert torch.allclose(s.quats.norm(dim=-1), torch.ones(4000), atol=1e-5)
    assert s.log_scales.min() >= -8 and s.log_scales.max() <= 0
    assert s.opacity_logits.min() >= -5 and s.opacity_logits.max() <= 10
    assert abs(float(s.sh[:, 0].std()) - 1.0) < 0.05
    assert abs(float(s.sh[:, 1:].std()) - 0.05) < 0.005
    # uniform over SO(3): the rotated x axis has zero mean and isotropic second moment
    ax = s.rotations[:, :, 0]
    assert ax.mean(0).abs().max() < 0.05
    assert torch.allclose(ax.T @ ax / 4000, torch.eye(3) / 3, atol=0.03)


def test_custom_distribution_and_pool():
    dist = GaussianDistribution(log_scale_range=(-3.0, -2.0), opacity_logit_range=(0.0, 1.0))
    pool = Splats(means=torch.ones(5, 3), quats=torch.tensor([[2.0, 0, 0, 0]]).repeat(5, 1),
                  log_scales=torch.full((5, 3), -1.0), opacity_logits=torch.tensor([float("inf")] * 5),
                  sh=torch.zeros(5, 1, 3))
    s = random_training_splats(100, 1, torch.Generator().manual_seed(0), dist, pool, pool_fraction=0.3)
    from_pool = (s.log_scales == -1.0).all(1)
    assert int(from_pool.sum()) == 30
    assert torch.all(s.means == 0) and torch.isfinite(s.opacity_logits).all()
    synth = s[~from_pool]
    assert synth.log_scales.min() >= -3 and synth.log_scales.max() <= -2
    assert s.sh.shape[1] == 4


def test_stream_is_fresh_deterministic_and_resumable():
    a = SplatStream(8, 0, seed=3)
    b = SplatStream(8, 0, seed=3)
    first, second = next(a), next(a)
    assert not torch.equal(first.quats, second.quats)
    assert next(b) == first
    state = b.state()
    nxt = next(b)
    c = SplatStream(8, 0, seed=99)
    c.set_state(state)
    assert next(c) == nxt == second
    assert validation_splats(16, 1, seed=5) == validation_splats(16, 1, seed=5)


def tiny_sfvae(**kw) -> SFVAE:
    args = dict(latent_dim=8, n_points=96, encoder_widths=(16, 32), decoder_width=32, decoder_depth=2)
    args.update(kw)
    return SFVAE(**args)


def test_sfvae_shapes_and_modes():
    m = tiny_sfvae()
    x = torch.randn(5, 96, 7)
    mu, logvar = m.encode(x)
    assert mu.shape == logvar.shape == (5, 8)
    assert logvar.min() >= LOGVAR_RANGE[0] and logvar.max() <= LOGVAR_RANGE[1]
    out, mu2, _ = m(x)
    assert out.shape == (5, 96, 7)
    m.eval()
    assert torch.equal(m(x)[0], m.decode(m.encode(x)[0]))  # eval mode decodes the mean
    # permutation invariance of the PointNet encoder
    assert torch.allclose(m.encode(x[:, torch.randperm(96)])[0], m.encode(x)[0], atol=1e-5)


@pytest.mark.parametrize("pooling", ["max", "max+mean"])
def test_sfvae_pooling_is_permutation_invariant(pooling):
    m = tiny_sfvae(pooling=pooling).eval()
    x = torch.randn(4, 96, 7)
    mu, _ = m.encode(x)
    assert mu.shape == (4, 8)
    assert torch.allclose(m.encode(x[:, torch.randperm(96)])[0], mu, atol=1e-5)
    assert m.head_mu.in_features == (64 if pooling == "max+mean" else 32)
    m2 = model_from_config(json.loads(json.dumps(m.config))).eval()
    m2.load_state_dict(m.state_dict())
    assert torch.equal(m2.encode(x)[0], mu)
    with pytest.raises(ValueError, match="pooling"):
        tiny_sfvae(pooling="sum")


def test_sfvae_loads_conv1d_checkpoints():
    m = tiny_sfvae().eval()
    legacy = {k: (v.unsqueeze(-1) if k.startswith("point_net.") and k.endswith(".weight") and v.ndim == 2 else v)
              for k, v in m.state_dict().items()}
    assert legacy["point_net.0.weight"].ndim == 3
    m2 = tiny_sfvae().eval()
    m2.load_state_dict(legacy)
    x = torch.randn(3, 96, 7)
    assert torch.equal(m2.encode(x)[0], m.encode(x)[0])


def test_config_round_trip():
    for m in (tiny_sfvae(sh_degree=3, activation="silu"), ParamVAE(sh_degree=3, latent_dim=8, hidden_width=40)):
        cfg = json.loads(json.dumps(m.config))
        m2 = model_from_config(cfg)
        assert type(m2) is type(m) and m2.config == m.config
        m2.load_state_dict(m.state_dict())
        m.eval(), m2.eval()
        x = torch.randn(3, 96, 7) if isinstance(m, SFVAE) else torch.randn(3, m.n_features)
        assert torch.equal(m(x)[0], m2(x)[0])


def test_default_capacities_match():
    sf = SFVAE()
    assert count_parameters(sf) == default_sfvae_params()
    for deg in (0, 3):
        p = ParamVAE(sh_degree=deg)
        assert abs(count_parameters(p) / count_parameters(sf) - 1) < 0.02
        assert p.latent_dim == sf.latent_dim == 32


def test_param_representation_round_trip():
    s = random_training_splats(64, 3, torch.Generator().manual_seed(1))
    s = s.replace(means=torch.randn(64, 3), opacity_logits=s.opacity_logits.clamp(-5, 9))
    for opacity in ("sigmoid", "logit"):
        m = ParamVAE(sh_degree=3, latent_dim=8, hidden_width=32, opacity=opacity)
        rep, log_size = m.represent(s)
        assert rep.shape == (64, m.n_features) == (64, 56)
        back = m.to_splats(rep, s.means, log_size)
        assert torch.allclose(back.covariances, s.covariances, atol=1e-5, rtol=1e-4)
        assert torch.allclose(back.opacity_logits, s.opacity_logits, atol=1e-3)
        assert torch.equal(back.sh, s.sh) and torch.equal(back.means, s.means)
    out, mu, logvar = m(rep)
    assert out.shape == rep.shape and mu.shape == (64, 8)
    with pytest.raises(ValueError):
        ParamVAE(opacity="tanh")


def test_sfvae_affine_geometry_decodes_exact_ellipsoids():
    m = tiny_sfvae(geometry="affine").eval()
    z = torch.randn(4, 8)
    # the affine head starts at the identity: an untrained model decodes the template itself
    assert torch.allclose(m.decode(z)[..., :3], m.template.expand(4, -1, -1), atol=1e-6)
    with torch.no_grad():
        m.g_c.body[-1].weight.normal_(0, 0.3)
    out = m.decode(z)
    assert out.shape == (4, 96, 7) and out.dtype == torch.float32
    a = m.g_c(z)
    assert torch.allclose(out[..., :3], m.template @ a.transpose(1, 2), atol=1e-6)  # x_i = A t_i
    # under bfloat16 autocast the points stay float32 and exactly an affine image of the template
    with torch.autocast("cpu", dtype=torch.bfloat16):
        low = m.decode(z)
    assert low.dtype == torch.float32
    fit = torch.linalg.lstsq(m.template.expand(4, -1, -1), low[..., :3]).solution
    assert (m.template @ fit - low[..., :3]).abs().max() < 1e-5
    m2 = model_from_config(json.loads(json.dumps(m.config))).eval()
    m2.load_state_dict(m.state_dict())
    assert torch.equal(m2.decode(z), out)
    with pytest.raises(ValueError, match="geometry"):
        tiny_sfvae(geometry="spline")
