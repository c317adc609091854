"""The CPU backend against an independent dense torch renderer, and its gradients against autograd and
finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from _dense_reference import dense_render

import splatfield as sf
from splatfield.render import rasterize_gaussians, render


def random_scene(n: int, degree: int, seed: int, dense: bool = False, dtype=torch.float32) -> sf.Splats:
    """Splats in front of the camera, plus some behind it, beside it and huge ones near the plane."""
    g = torch.Generator().manual_seed(seed)
    means = (torch.rand(n, 3, generator=g, dtype=torch.float64) - 0.5) * torch.tensor([3.0, 2.4, 2.0],
                                                                                         dtype=torch.float64)
    means[:, 2] += 4.0
    means[: n // 10, 2] -= 4.5  # behind the camera or inside the near plane
    means[n // 10: n // 5, 0] += 4.0  # mostly outside the field of view
    quats = torch.randn(n, 4, generator=g, dtype=torch.float64)
    log_scales = torch.rand(n, 3, generator=g, dtype=torch.float64) * 2.0 - 3.3
    log_scales[n // 5: n // 5 + 3] += 2.5  # a few large ones, clamped by the J limits
    if dense:
        log_scales += 0.7
    logits = torch.randn(n, generator=g, dtype=torch.float64) * 2 + (3.0 if dense else 0.0)
    k = (degree + 1) ** 2
    sh = torch.randn(n, k, 3, generator=g, dtype=torch.float64) * 0.6
    sh[:, 1:] *= 0.5
    return sf.Splats(means=means, quats=quats, log_scales=log_scales, opacity_logits=logits, sh=sh).to(dtype=dtype)


def make_camera() -> sf.Camera:
    """An off-centre principal point and an image that is not a whole number of tiles."""
    cam = sf.Camera.look_at((0.3, -0.2, -1.0), (0.0, 0.1, 4.0), width=70, height=45, fov_y_degrees=55)
    return sf.Camera(cam.fx, cam.fy * 1.05, cam.cx + 3.7, cam.cy - 2.2, 70, 45, cam.world_to_camera)


BG = (0.2, 0.5, 0.9)


def count_j_clamped(sp: sf.Splats, cam: sf.Camera, radii: torch.Tensor) -> int:
    """Visible splats whose x/z or y/z lies beyond the 1.3 tan(fov / 2) clamp of the EWA Jacobian."""
    w2c = torch.as_tensor(cam.world_to_camera, dtype=sp.dtype)
    p = sp.means.detach() @ w2c[:3, :3].T + w2c[:3, 3]
    lim_x, lim_y = 1.3 * 0.5 * cam.width / cam.fx, 1.3 * 0.5 * cam.height / cam.fy
    outside = ((p[:, 0] / p[:, 2]).abs() > lim_x) | ((p[:, 1] / p[:, 2]).abs() > lim_y)
    return int((outside & (radii > 0)).sum())


@pytest.mark.parametrize("antialiased", [False, True])
@pytest.mark.parametrize("degree", [0, 1, 2, 3])
def test_matches_dense_reference_float32(degree: int, antialiased: bool) -> None:
    sp = random_scene(150, degree, seed=degree + 10 * antialiased)
    cam = make_camera()
    out = render(sp, cam, background=BG, antialiased=antialiased)
    ref = dense_render(sp.to(dtype=torch.float64), cam, torch.tensor(BG, dtype=torch.float64),
                       antialiased=antialiased)
    for key in ("rgb", "alpha", "depth"):
        got = getattr(out, key).double()
        assert (got - ref[key]).abs().max() <= 1e-4, key
    assert out.rgb.dtype == torch.float32
    assert torch.equal(out.radii, ref["radii"])
    assert out.n_visible == int((ref["radii"] > 0).sum())
    assert out.n_blends == ref["n_blends"]
    assert out.n_blends > 1000  # the scene is not trivially empty
    assert out.alpha.max() > 0.8


@pytest.mark.parametrize("antialiased", [False, True])
def test_saturated_scene_float64_exact(antialiased: bool) -> None:
    """Opaque, overlapping splats: early termination everywhere; float64 leaves no rounding slack."""
    sp = random_scene(300, 3, seed=7, dense=True, dtype=torch.float64)
    cam = make_camera()
    out = render(sp, cam, background=BG, antialiased=antialiased)
    ref = dense_render(sp, cam, torch.tensor(BG, dtype=torch.float64), antialiased=antialiased)
    assert ref["terminated"].float().mean() > 0.25  # many pixels stop early
    for key in ("rgb", "alpha", "depth"):
        assert (getattr(out, key) - ref[key]).abs().max() <= 1e-9, key
    assert out.n_blends == ref["n_blends"]


def _loss_weights(h: int, w: int, dtype: torch.dtype, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    return (torch.randn(h, w, 3, generator=g, dtype=torch.float64).to(dtype),
            torch.randn(h, w, generator=g, dtype=torch.float64).to(dtype),
            torch.randn(h, w, generator=g, dtype=torch.float64).to(dtype) * 0.1)


def _loss(images, weights):
    rgb, alpha, depth = images
    wr, wa, wd = weights
    return (rgb * wr).sum() + (alpha * wa).sum() + (depth * wd).sum()


@pytest.mark.parametrize(("dtype", "rtol"), [(torch.float64, 1e-7), (torch.float32, 2e-4)])
@pytest.mark.parametrize("antialiased", [False, True])
def test_gradients_match_autograd_through_dense_reference(dtype, rtol, antialiased: bool) -> None:
    cam = make_camera()
    base = random_scene(120, 3, seed=3, dense=False, dtype=dtype)
    weights = _loss_weights(cam.height, cam.width, dtype)

    sp = base.requires_grad_()
    bg = torch.tensor(BG, dtype=dtype, requires_grad=True)
    out = render(sp, cam, background=bg, antialiased=antialiased)
    _loss((out.rgb, out.alpha, out.depth), weights).backward()
    assert count_j_clamped(base, cam, out.radii) > 0  # the clamp's gradient path is exercised

    ref_sp = base.to(dtype=torch.float64).requires_grad_()
    ref_bg = torch.tensor(BG, dtype=torch.float64, requires_grad=True)
    ref = dense_render(ref_sp, cam, ref_bg, antialiased=antialiased)
    _loss((ref["rgb"], ref["alpha"], ref["depth"]), [w.double() for w in weights]).backward()

    pairs = {name: (getattr(sp, name).grad, getattr(ref_sp, name).grad) for name in sf.splats.FIELD_NAMES}
    pairs["background"] = (bg.grad, ref_bg.grad)
    for name, (got, want) in pairs.items():
        assert got is not None and torch.isfinite(got).all(), name
        scale = want.abs().max().item()
        assert scale > 0, name
        err = (got.double() - want).abs().max().item()
        assert err <= rtol * scale, f"{name}: max error {err:.3g}, gradient scale {scale:.3g}"


def test_rasterizer_gradcheck_float64() -> None:
    g = torch.Generator().manual_seed(5)
    m, w, h = 7, 21, 19
    dt = torch.float64
    means2d = torch.rand(m, 2, generator=g, dtype=dt) * torch.tensor([w, h], dtype=dt)
    axes = torch.rand(m, 2, generator=g, dtype=dt) * 3 + 1.0
    theta = torch.rand(m, generator=g, dtype=dt) * math.pi
    cos, sin = torch.cos(theta), torch.sin(theta)
    # covariance R diag(axes^2) R^T, then its inverse as (a, b, c)
    sxx = cos**2 * axes[:, 0] ** 2 + sin**2 * axes[:, 1] ** 2
    syy = sin**2 * axes[:, 0] ** 2 + cos**2 * axes[:, 1] ** 2
    sxy = cos * sin * (axes[:, 0] ** 2 - axes[:, 1] ** 2)
    det = sxx * syy - sxy**2
    conics = torch.stack([syy / det, -sxy / det, sxx / det], -1)
    radii = torch.ceil(3 * axes.max(1).values).to(torch.int32)
    opacities = torch.rand(m, generator=g, dtype=dt) * 0.8 + 0.1
    colors = torch.rand(m, 3, generator=g, dtype=dt)
    depths = torch.rand(m, generator=g, dtype=dt) * 5 + 1
    background = torch.tensor([0.3, 0.1, 0.7], dtype=dt)
    inputs = [t.requires_grad_() for t in (means2d, conics, opacities, colors, depths, background)]

    def fn(mu, con, op, col, dep, bg):
        out = rasterize_gaussians(mu, con, op, col, dep, radii, w, h, bg)
        return out.rgb, out.alpha, out.depth

    assert fn(*inputs)[1].max() > 0.5
    assert torch.autograd.gradcheck(fn, inputs, eps=1e-6, atol=1e-6, rtol=1e-5, fast_mode=True)


def test_finite_differences_of_splat_parameters() -> None:
    """Central differences of the whole render (projection, SH, antialiasing) at a few coordinates."""
    cam = make_camera()
    base = random_scene(60, 2, seed=11, dtype=torch.float64)
    weights = _loss_weights(cam.height, cam.width, torch.float64, seed=1)

    def loss(s: sf.Splats) -> torch.Tensor:
        out = render(s, cam, background=BG, antialiased=True)
        return _loss((out.rgb, out.alpha, out.depth), weights)

    sp = base.requires_grad_()
    loss(sp).backward()
    visible = render(base, cam).radii.nonzero().squeeze(1)
    rng = np.random.default_rng(0)
    eps = 1e-6
    for name in sf.splats.FIELD_NAMES:
        grad = getattr(sp, name).grad
        for _ in range(4):
            i = int(rng.choice(visible.numpy()))
            idx = (i,) + tuple(int(rng.integers(s)) for s in grad.shape[1:])
            fields = {f: t.detach().clone() for f, t in base.tensors().items()}
            fields[name][idx] += eps
            up = loss(sf.Splats(**fields)).item()
            fields[name][idx] -= 2 * eps
            down = loss(sf.Splats(**fields)).item()
            numeric = (up - down) / (2 * eps)
            assert abs(grad[idx].item() - numeric) <= 1e-5 * max(1.0, abs(numeric)), (name, idx)
