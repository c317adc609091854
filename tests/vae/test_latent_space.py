"""Latent-space studies: re-parameterisations and uniqueness, interpolation and smoothness, clustering,
robustness and generation, on tiny models trained for a few steps and on constructed cases with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import splatfield as sf
from splatfield import vae
from splatfield.camera import Camera
from splatfield.edit import side_by_side
from splatfield.field import sample
from splatfield.metrics import psnr
from splatfield.splats import Splats
from splatfield.vae import latent_space as ls
from splatfield.vae.data import random_training_splats
from splatfield.vae.train import TrainConfig, train

TINY = dict(latent_dim=8, n_points=96, encoder_widths=[16, 32], decoder_width=32, batch_size=16, val_size=8,
            val_every=100, ckpt_every=100, log_every=100, warmup_steps=1, steps=3)


@pytest.fixture(scope="module")
def codecs(tmp_path_factory) -> dict:
    root = tmp_path_factory.mktemp("latent_models")
    train(TrainConfig(model="sfvae", loss="chamfer", **TINY), root / "sf", progress=False)
    train(TrainConfig(model="param", loss="none", param_width=32, **TINY), root / "pa", progress=False)
    return {"sfvae": vae.load(root / "sf"), "param": vae.load(root / "pa")}


def gaussians(n: int, seed: int = 0, sh_degree: int = 0) -> Splats:
    return random_training_splats(n, sh_degree, torch.Generator().manual_seed(seed))


# ------------------------------------------------------------------------------------------ uniqueness
def test_reparameterisations_describe_the_same_gaussian():
    s = gaussians(64, seed=2, sh_degree=2)
    cam = Camera.look_at((0.0, 0.0, -6.0), (0.0, 0.0, 0.0), width=32, height=32)
    one = s[5]
    ref = sf.render(one.replace(opacity_logits=torch.full((1,), 3.0)), cam).rgb
    for name, r in ls.reparameterisations(s).items():
        assert torch.allclose(r.covariances, s.covariances, atol=1e-5), name
        assert torch.equal(r.sh, s.sh) and torch.equal(r.means, s.means) and torch.equal(r.opacity_logits,
                                                                                       s.opacity_logits)
        assert torch.allclose(r.quats.norm(dim=-1), torch.ones(64), atol=1e-6)
        # the parameters really differ ...
        assert (r.quats - s.unit_quats).abs().amax() > 0.1, name
        # ... the Gaussian does not: same render, and the same field as a point set
        o = r[5]
        img = sf.render(o.replace(opacity_logits=torch.full((1,), 3.0)), cam).rgb
        assert torch.allclose(img, ref, atol=1e-4), name
        fa, fb = sample(s, n_points=96), sample(r, n_points=96)
        nearest = torch.cdist(fa.points, fb.points).amin(-1)
        assert nearest.max() < 1e-6, name


def test_uniqueness_theta_is_not_invariant_sf_latents_are(codecs):
    res = ls.uniqueness(codecs, n=96, seed=0)
    assert set(res["methods"]) == {"sfvae", "param", "theta"}
    assert res["variants"] == ["negate_quat", "cycle_axes", "swap_axes", "flip_axes", "combined"]
    theta = res["methods"]["theta"]["relative"]
    for v in res["variants"]:
        assert theta[v]["median"] > 0.1, v
    # the encoder is a max-pool over template points the re-parameterisation permutes: z is the same
    assert res["methods"]["sfvae"]["all"]["max"] < 1e-4
    assert res["methods"]["sfvae"]["median_distance"] > 0


# ------------------------------------------------------------------------------------------ interpolation
@pytest.mark.parametrize("method", ["theta", "theta_linear"])
def test_theta_interpolation_endpoints_exact(method):
    a, b = gaussians(5, 0, 1), gaussians(5, 1, 1)
    frames = ls.interpolate(a, b, 6, method)
    assert len(frames) == 6 and frames[0] == a and frames[-1] == b
    for f in frames:
        f.validate()
        assert len(f) == 5
    assert torch.allclose(frames[3].means, a.means * 0.4 + b.means * 0.6)


def test_latent_interpolation_endpoints_are_reconstructions(codecs):
    a, b = gaussians(4, 0), gaussians(4, 1)
    for codec in codecs.values():
        frames = ls.interpolate(a, b, 5, "latent", codec)
        assert len(frames) == 5
        for f, src in ((frames[0], a), (frames[-1], b)):
            rec = codec.decode(codec.encode(src))
            for name in ("means", "log_scales", "sh"):
                assert torch.allclose(getattr(f, name), getattr(rec, name), atol=1e-4), name
            assert torch.allclose(f.covariances, rec.covariances, atol=1e-5)


def test_interpolate_rejects_bad_input(codecs):
    a = gaussians(3)
    with pytest.raises(ls.LatentSpaceError, match="equal count"):
        ls.interpolate(a, gaussians(4), 5, "theta")
    with pytest.raises(ls.LatentSpaceError, match="steps"):
        ls.interpolate(a, a, 1, "theta")
    with pytest.raises(ls.LatentSpaceError, match="codec"):
        ls.interpolate(a, a, 3, "latent")
    with pytest.raises(ls.LatentSpaceError, match="method"):
        ls.interpolate(a, a, 3, "spline")


def test_exact_w2_values():
    x = torch.randn(2, 96, 7, generator=torch.Generator().manual_seed(0))
    assert torch.allclose(ls.exact_w2(x, x[:, torch.randperm(96)]), torch.zeros(2, dtype=torch.float64))
    shifted = x.clone()
    shifted[..., 0] += 0.3
    assert torch.allclose(ls.exact_w2(x, shifted), torch.full((2,), 0.3, dtype=torch.float64), atol=1e-9)


def test_smoothness_even_rotation_is_one_uneven_is_not():
    g = Splats(means=torch.zeros(1, 3), quats=torch.tensor([[1.0, 0, 0, 0]]),
               log_scales=torch.tensor([[0.0, -1.0, -2.0]]), opacity_logits=torch.zeros(1), sh=torch.zeros(1, 1, 3))
    turned = g.replace(quats=torch.tensor([[math.cos(0.6), 0.3, math.sin(0.6), 0.1]]))
    frames = ls.interpolate(g, turned, 7, "theta")  # constant angular velocity, fixed shape and colour
    assert ls.smoothness(frames).item() == pytest.approx(1.0, abs=1e-3)
    d = ls.step_distances(frames)
    assert d.shape == (1, 6) and (d > 0).all()
    uneven = [g, g, g, turned]  # nothing, nothing, everything
    assert ls.smoothness(uneven).item() == pytest.approx(3.0)
    assert torch.isnan(ls.smoothness([g, g, g])).all()  # nothing moves
    with pytest.raises(ls.LatentSpaceError, match="frame"):
        ls.smoothness(frames, frame="world")


def test_interpolation_study_and_strip(codecs):
    a, b = ls.random_pairs(gaussians(50), 6, seed=3)
    assert (a.means == 0).all() and not torch.equal(a.quats, b.quats)
    study = ls.interpolation_study(a, b, codecs, steps=4)
    assert set(study["smoothness"]) == {"sfvae", "param", "theta", "theta_linear"}
    assert all(s["count"] == 6 for s in study["smoothness"].values())
    strip = ls.morph_strip(study["frames"], index=0, tile=24)
    assert strip.dtype == np.uint8 and strip.shape[1] == 4 * 24 and strip.shape[0] == 4 * (24 + 14)


def test_interpolation_study_knows_even_and_uneven_morphs():
    # pairs that differ only in colour: theta morphs change the field's colours linearly, so every step has
    # the same W2 (smoothness exactly 1); pairs whose turn is 180 degrees about a local axis: the linear
    # quaternion path passes through |q| = 0 half-way, so theta_linear takes an uneven path while slerp does not
    base = gaussians(4, seed=7)
    recoloured = base.__class__(means=base.means, quats=base.quats, log_scales=base.log_scales,
                                opacity_logits=base.opacity_logits, sh=base.sh + 0.4)
    study = ls.interpolation_study(base, recoloured, {}, steps=5)
    for method in ("theta", "theta_linear"):
        assert study["smoothness"][method]["median"] == pytest.approx(1.0, abs=1e-3), method
    turn = torch.tensor([[math.cos(1.2), math.sin(1.2), 0.0, 0.0]]).expand(4, 4)
    turned = base.__class__(means=base.means, quats=torch.nn.functional.normalize(turn, dim=-1),
                            log_scales=base.log_scales, opacity_logits=base.opacity_logits, sh=base.sh)
    start = base.__class__(means=base.means, quats=torch.tensor([[1.0, 0, 0, 0]]).expand(4, 4),
                           log_scales=base.log_scales, opacity_logits=base.opacity_logits, sh=base.sh)
    study = ls.interpolation_study(start, turned, {}, steps=7)
    assert study["smoothness"]["theta"]["median"] == pytest.approx(1.0, abs=2e-2)
    assert study["smoothness"]["theta_linear"]["median"] > 1.1


def test_strip_shows_tiny_gaussians():
    a = Splats(means=torch.zeros(1, 3), quats=torch.tensor([[1.0, 0, 0, 0]]), log_scales=torch.full((1, 3), -7.0),
               opacity_logits=torch.full((1,), 5.0), sh=torch.full((1, 1, 3), 1.0))
    b = a.replace(means=torch.full((1, 3), 1e-3), log_scales=torch.tensor([[-6.0, -7.0, -8.0]]))
    strip = ls.morph_strip({"theta": ls.interpolate(a, b, 3, "theta")}, tile=32)
    tiles = strip[14:].reshape(32, 3, 32, 3).transpose(1, 0, 2, 3)
    for t in tiles:  # the splat (bright) is in every tile, not culled by the near plane
        assert t.max() > 150


# ------------------------------------------------------------------------------------------ clustering
def _two_groups() -> tuple[Splats, Splats]:
    g = torch.Generator().manual_seed(0)
    n = 120

    def scene(log_scale: list[float], colour: float, offset: float) -> Splats:
        return Splats(means=torch.rand(n, 3, generator=g) + offset,
                      quats=torch.nn.functional.normalize(torch.randn(n, 4, generator=g), dim=-1),
                      log_scales=torch.tensor(log_scale).expand(n, 3) + 0.05 * torch.randn(n, 3, generator=g),
                      opacity_logits=torch.full((n,), 2.0),
                      sh=torch.full((n, 1, 3), colour) + 0.05 * torch.randn(n, 1, 3, generator=g))

    return scene([-3.0, -3.0, -3.0], 1.5, 0.0), scene([-2.0, -5.0, -7.0], -1.5, 10.0)


def test_composite_and_cluster_study(codecs):
    a, b = _two_groups()
    splats, truth = side_by_side([a, b])
    study = ls.cluster_study(splats, truth, codecs, seed=0)
    assert study["k"] == 2 and set(study["ari"]) == {"sfvae", "param", "theta"}
    assert study["ari"]["theta"]["features"] == pytest.approx(1.0)  # colour and shape differ completely
    assert study["ari"]["theta"]["features+position"] == pytest.approx(1.0)
    for name in study["ari"]:
        assert study["labels"][name]["features"].shape == (240,)
    # with position weighted far above any feature, every method's clusters are the two separated scenes
    by_place = ls.cluster_study(splats, truth, codecs, seed=0, position_weight=100.0)
    for name in by_place["ari"]:
        assert by_place["ari"][name]["features+position"] == pytest.approx(1.0), name
    # shuffled ground truth: the same clusters agree with it only by chance
    shuffled = truth[torch.randperm(240, generator=torch.Generator().manual_seed(0))]
    chance = ls.cluster_study(splats, shuffled, codecs, seed=0)
    assert abs(chance["ari"]["theta"]["features"]) < 0.05


# ------------------------------------------------------------------------------------------ robustness
def test_perturb_is_relative_to_the_spread():
    z = torch.randn(4000, 3) * torch.tensor([1.0, 10.0, 0.1])
    lat = vae.Latents(torch.zeros(4000, 3), torch.zeros(4000), z, 0, "m")
    noise = torch.randn(4000, 3, generator=torch.Generator().manual_seed(0))
    assert torch.equal(ls.perturb(lat, 0.0, noise).z, z)
    delta = ls.perturb(lat, 0.5, noise).z - z
    assert torch.allclose(delta.std(0) / ls.latent_spread(z), torch.full((3,), 0.5), rtol=0.05)
    with pytest.raises(ls.LatentSpaceError):
        ls.perturb(lat, 0.1, noise[:10])


def test_robustness_small_scene(codecs):
    s = gaussians(40, seed=4)
    s = s.replace(means=torch.randn(40, 3, generator=torch.Generator().manual_seed(5)), log_scales=s.log_scales - 2)
    cams = sf.orbit_cameras(s, 1, 32, 24)
    res = ls.robustness(codecs, s, cams, [0.0, 0.5], seed=0)
    assert res["sigmas"] == [0.0, 0.5] and res["views"] == 1
    for name, codec in codecs.items():
        # sigma 0 is the plain reconstruction, measured independently here
        recon = codec.reconstruct(s)
        plain = float(psnr(sf.render(recon, cams[0]).rgb.clamp(0, 1), sf.render(s, cams[0]).rgb.clamp(0, 1)))
        assert res[name][0] == pytest.approx(plain, abs=1e-4), name
        assert res[name][1] != res[name][0], name  # the noise reached the decoder
        assert len(res["seconds"][name]["decode"]) == 2


class _IgnoresLatents:
    """A codec whose decoder returns the encoded scene whatever z is: no noise can lower its PSNR."""

    latent_dim, sh_degree, model_id = 3, 0, "ignores-latents"

    def __init__(self, splats: Splats) -> None:
        self.splats = splats

    def encode(self, splats: Splats, progress=None) -> vae.Latents:
        return vae.Latents(splats.means, torch.zeros(len(splats)), torch.randn(len(splats), 3), 0, self.model_id)

    def decode(self, latents: vae.Latents, progress=None) -> Splats:
        return self.splats


def test_robustness_of_a_decoder_that_ignores_latents_is_flat_at_the_cap():
    s = gaussians(30, seed=6)
    cams = sf.orbit_cameras(s, 2, 32, 24)
    res = ls.robustness({"flat": _IgnoresLatents(s)}, s, cams, [0.0, 0.3, 1.0])
    assert res["flat"] == [ls.PSNR_CAP_DB] * 3


# ------------------------------------------------------------------------------------------ generation
def test_generate_valid_gaussians(codecs):
    for codec in codecs.values():
        out = ls.generate(codec, 10, seed=1, log_size=-1.0, spacing=2.0)
        assert len(out) == 10 and out.sh_degree == codec.sh_degree
        for t in out.tensors().values():
            assert torch.isfinite(t).all()
        assert torch.allclose(out.quats.norm(dim=-1), torch.ones(10), atol=1e-5)
        assert torch.allclose(out.means, ls.grid_centers(10, 2.0))
        again = ls.generate(codec, 10, seed=1, log_size=-1.0, spacing=2.0)
        assert torch.equal(again.log_scales, out.log_scales)
    with pytest.raises(ls.LatentSpaceError, match="centers"):
        ls.generate(codecs["sfvae"], 3, centers=torch.zeros(4, 3))
    assert ls.grid_centers(5, 1.0)[:, 2].abs().max() == 0
