"""Latent-space studies: k-means / ARI, re-parameterisations and uniqueness, interpolation and smoothness,
clustering outputs, robustness, generation and the plot, on tiny models trained for a few steps."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import splatfield as sf
from splatfield import vae
from splatfield.camera import Camera
from splatfield.field import sample
from splatfield.sh import sh_to_rgb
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


# ------------------------------------------------------------------------------------------ k-means and ARI
def test_ari_hand_computed_cases():
    # contingency [[2, 1, 0], [0, 1, 2]]: index 2, row pairs 6, column pairs 3, E = 6*3/15 = 1.2, max 4.5
    assert ls.adjusted_rand_index([0, 0, 0, 1, 1, 1], [0, 0, 1, 1, 2, 2]) == pytest.approx(0.8 / 3.3)
    # index 1, row pairs 1, column pairs 2, E = 2/6, max 1.5
    assert ls.adjusted_rand_index([0, 0, 1, 2], [0, 0, 1, 1]) == pytest.approx((1 - 1 / 3) / (1.5 - 1 / 3))
    # perfectly crossed halves: index 0, below chance
    assert ls.adjusted_rand_index([0, 0, 1, 1], [0, 1, 0, 1]) == pytest.approx(-0.5)


def test_ari_identical_renamed_and_independent():
    rng = np.random.default_rng(0)
    a = rng.integers(0, 4, 5000)
    assert ls.adjusted_rand_index(a, a) == 1.0
    assert ls.adjusted_rand_index(a, (a + 1) % 4 * 10) == pytest.approx(1.0)  # names do not matter
    assert abs(ls.adjusted_rand_index(a, rng.integers(0, 4, 5000))) < 0.01
    assert ls.adjusted_rand_index(torch.zeros(10), torch.zeros(10)) == 1.0
    with pytest.raises(ls.LatentSpaceError):
        ls.adjusted_rand_index([0, 1], [0, 1, 1])


def test_kmeans_separates_blobs_and_is_seeded():
    g = torch.Generator().manual_seed(1)
    centres = torch.tensor([[0.0] * 5, [6.0] + [0.0] * 4, [0.0, 6.0, 0.0, 0.0, 3.0]])
    truth = torch.arange(3).repeat_interleave(200)
    x = centres[truth] + torch.randn(600, 5, generator=g) * 0.5
    res = ls.kmeans(x, 3, seed=0, chunk=128)  # chunking exercised
    assert ls.adjusted_rand_index(res.labels, truth) == 1.0
    assert res.centroids.shape == (3, 5) and res.inertia > 0
    assert torch.equal(ls.kmeans(x, 3, seed=0).labels, res.labels)
    assert ls.kmeans(x, 1).labels.unique().tolist() == [0]
    with pytest.raises(ls.LatentSpaceError):
        ls.kmeans(x, 0)


# ------------------------------------------------------------------------------------------ uniqueness
def test_reparameterisations_describe_the_same_gaussian():
    s = gaussians(64, seed=2, sh_degree=2)
    cam = Camera.look_at((0.0, 0.0, -6.0), (0.0, 0.0, 0.0), width=32, height=32)
    one = s[5]
    ref = sf.render(Splats(one.means, one.quats, one.log_scales, torch.full((1,), 3.0), one.sh), cam).rgb
    for name, r in ls.reparameterisations(s).items():
        assert torch.allclose(r.covariances, s.covariances, atol=1e-5), name
        assert torch.equal(r.sh, s.sh) and torch.equal(r.means, s.means) and torch.equal(r.opacity_logits,
                                                                                       s.opacity_logits)
        assert torch.allclose(r.quats.norm(dim=-1), torch.ones(64), atol=1e-6)
        # the parameters really differ ...
        assert (r.quats - s.unit_quats).abs().amax() > 0.1, name
        # ... the Gaussian does not: same render, and the same field as a point set
        o = r[5]
        img = sf.render(Splats(o.means, o.quats, o.log_scales, torch.full((1,), 3.0), o.sh), cam).rgb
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
def test_slerp_halfway_and_shorter_arc():
    q0 = torch.tensor([[1.0, 0.0, 0.0, 0.0]])
    q1 = torch.tensor([[math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)]])  # 90 degrees about z
    half = torch.tensor([[math.cos(math.pi / 8), 0.0, 0.0, math.sin(math.pi / 8)]])
    assert torch.allclose(ls.slerp(q0, q1, 0.5), half, atol=1e-6)
    assert torch.allclose(ls.slerp(q0, -q1, 0.5), half, atol=1e-6)  # -q1 is the same rotation
    assert torch.allclose(ls.slerp(q0, q0, 0.3), q0)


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
    g = Splats(torch.zeros(1, 3), torch.tensor([[1.0, 0, 0, 0]]), torch.tensor([[0.0, -1.0, -2.0]]),
               torch.zeros(1), torch.zeros(1, 1, 3))
    turned = Splats(g.means, torch.tensor([[math.cos(0.6), 0.3, math.sin(0.6), 0.1]]), g.log_scales,
                    g.opacity_logits, g.sh)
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
    for s in study["smoothness"].values():
        assert s["count"] == 0 or s["median"] >= 1.0
    strip = ls.morph_strip(study["frames"], index=0, tile=24)
    assert strip.dtype == np.uint8 and strip.shape[1] == 4 * 24 and strip.shape[0] == 4 * (24 + 14)


def test_strip_shows_tiny_gaussians():
    a = Splats(torch.zeros(1, 3), torch.tensor([[1.0, 0, 0, 0]]), torch.full((1, 3), -7.0), torch.full((1,), 5.0),
               torch.full((1, 1, 3), 1.0))
    b = Splats(torch.full((1, 3), 1e-3), a.quats, torch.tensor([[-6.0, -7.0, -8.0]]), a.opacity_logits, a.sh)
    strip = ls.morph_strip({"theta": ls.interpolate(a, b, 3, "theta")}, tile=32)
    tiles = strip[14:].reshape(32, 3, 32, 3).transpose(1, 0, 2, 3)
    for t in tiles:  # the splat (bright) is in every tile, not culled by the near plane
        assert t.max() > 150


# ------------------------------------------------------------------------------------------ clustering
def _two_groups() -> tuple[Splats, Splats]:
    g = torch.Generator().manual_seed(0)
    n = 120

    def scene(log_scale: list[float], colour: float, offset: float) -> Splats:
        return Splats(torch.rand(n, 3, generator=g) + offset, torch.nn.functional.normalize(
            torch.randn(n, 4, generator=g), dim=-1), torch.tensor(log_scale).expand(n, 3) + 0.05 * torch.randn(
            n, 3, generator=g), torch.full((n,), 2.0), torch.full((n, 1, 3), colour) + 0.05 * torch.randn(
            n, 1, 3, generator=g))

    return scene([-3.0, -3.0, -3.0], 1.5, 0.0), scene([-2.0, -5.0, -7.0], -1.5, 10.0)


def test_composite_and_cluster_study(codecs):
    a, b = _two_groups()
    splats, truth = ls.composite(a, b)
    assert len(splats) == 240 and truth.tolist() == [0] * 120 + [1] * 120
    assert splats.means[truth == 0, 0].max() < splats.means[truth == 1, 0].min()  # side by side
    study = ls.cluster_study(splats, truth, codecs, seed=0)
    assert study["k"] == 2 and set(study["ari"]) == {"sfvae", "param", "theta"}
    assert study["ari"]["theta"]["features"] == pytest.approx(1.0)  # colour and shape differ completely
    assert study["ari"]["theta"]["features+position"] == pytest.approx(1.0)
    for name in study["ari"]:
        for key in ("features", "features+position"):
            assert -1.0 <= study["ari"][name][key] <= 1.0
            assert study["labels"][name][key].shape == (240,)


def test_cluster_features_position_weight():
    f = torch.randn(100, 6, dtype=torch.float64)
    pos = torch.randn(100, 3, dtype=torch.float64) * 50
    both = ls.cluster_features(f, pos, 1.0)
    assert both.shape == (100, 9)
    assert both[:, :6].pow(2).sum(1).mean() == pytest.approx(both[:, 6:].pow(2).sum(1).mean())
    assert ls.cluster_features(f, pos, 0.0).shape == (100, 6)


def test_false_colour(tmp_path):
    s = gaussians(30, sh_degree=3)
    labels = torch.arange(30) % 3
    fc = ls.false_colour(s, labels)
    assert fc.sh_degree == 0
    assert torch.allclose(sh_to_rgb(fc.sh[:, 0]), torch.tensor(ls.PALETTE)[labels], atol=1e-6)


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
    s = Splats(torch.randn(40, 3, generator=torch.Generator().manual_seed(5)), s.quats, s.log_scales - 2,
               s.opacity_logits, s.sh)
    cams = sf.orbit_cameras(s, 1, 32, 24)
    res = ls.robustness(codecs, s, cams, [0.0, 0.5], seed=0)
    assert res["sigmas"] == [0.0, 0.5] and res["views"] == 1
    for name in codecs:
        assert len(res[name]) == 2 and all(math.isfinite(p) for p in res[name])
        assert len(res["seconds"][name]["decode"]) == 2


def test_line_plot_draws_series():
    img = ls.line_plot([0, 0.1, 0.3], {"a": [30.0, 29.0, 25.0], "b": [28.0, 20.0, float("nan")]}, "t", "x", "y",
                       size=(300, 200))
    assert img.shape == (200, 300, 3) and img.dtype == np.uint8
    for colour in ls.PALETTE[:2]:
        target = np.array([int(255 * c) for c in colour])
        assert (np.abs(img.astype(int) - target).sum(-1) == 0).sum() > 20  # the line is there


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
