"""Analytic cases, edge cases and the API contract of splatfield.render."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import splatfield as sf
from splatfield.errors import SplatValidationError
from splatfield.render import RenderOutput, render
from splatfield.sh import rgb_to_sh


def camera(width: int = 33, height: int = 33, f: float = 100.0) -> sf.Camera:
    """Identity pose; pixel (16, 16)'s centre (16.5, 16.5) is the principal point for 33x33."""
    return sf.Camera(f, f, width / 2, height / 2, width, height)


def splats_at(points, log_scale, logits, colors) -> sf.Splats:
    """Isotropic splats at ``points`` with DC colour ``colors`` (N, 3) and identity rotation."""
    n = len(points)
    means = torch.tensor(points, dtype=torch.float32)
    quats = torch.tensor([[1.0, 0, 0, 0]] * n)
    log_scales = torch.full((n, 3), float(log_scale))
    sh = rgb_to_sh(torch.tensor(np.asarray(colors), dtype=torch.float32))[:, None, :]
    return sf.Splats(means=means, quats=quats, log_scales=log_scales,
                     opacity_logits=torch.tensor(logits, dtype=torch.float32), sh=sh)


def test_single_gaussian_centre_and_neighbour() -> None:
    z, sigma, o = 5.0, 0.01, 0.6
    color = np.array([0.8, 0.4, 0.2])
    bg = np.array([0.1, 0.2, 0.3])
    sp = splats_at([[0.0, 0.0, z]], math.log(sigma), [math.log(o / (1 - o))], [color])
    out = render(sp, camera(), background=tuple(bg))
    assert isinstance(out, RenderOutput)
    assert out.rgb.shape == (33, 33, 3) and out.alpha.shape == (33, 33) and out.depth.shape == (33, 33)
    assert out.backend == "cpu" and out.n_visible == 1
    np.testing.assert_allclose(out.alpha[16, 16].item(), o, rtol=1e-6)
    np.testing.assert_allclose(out.rgb[16, 16].numpy(), o * color + (1 - o) * bg, rtol=1e-5)
    np.testing.assert_allclose(out.depth[16, 16].item(), o * z, rtol=1e-6)
    # one pixel to the right: EWA variance (f sigma / z)^2 plus the 0.3 dilation
    var = (100.0 * sigma / z) ** 2 + 0.3
    np.testing.assert_allclose(out.alpha[16, 17].item(), o * math.exp(-0.5 / var), rtol=1e-5)
    np.testing.assert_allclose(out.alpha[15, 16].item(), o * math.exp(-0.5 / var), rtol=1e-5)
    # radius = ceil(3 sqrt(lambda_max)) with lambda_max = var + sqrt(0.1) (isotropic: mid^2 - det = 0)
    assert out.radii.tolist() == [math.ceil(3 * math.sqrt(var + math.sqrt(0.1)))]
    # far corners untouched
    np.testing.assert_allclose(out.rgb[0, 0].numpy(), bg, rtol=1e-6)
    assert out.alpha[0, 0].item() == 0.0


def test_opacity_clamped_at_0_99() -> None:
    sp = splats_at([[0.0, 0.0, 4.0]], math.log(0.05), [8.0], [[1.0, 1.0, 1.0]])
    out = render(sp, camera())
    np.testing.assert_allclose(out.alpha[16, 16].item(), 0.99, rtol=1e-6)


def test_two_gaussians_composite_nearer_in_front() -> None:
    # listed far first: the renderer must sort by depth
    oa, ob = 0.7, 0.5
    ca, cb = np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
    bg = np.array([0.0, 1.0, 0.0])
    logit = lambda p: math.log(p / (1 - p))  # noqa: E731
    sp = splats_at([[0.0, 0.0, 6.0], [0.0, 0.0, 3.0]], math.log(0.05), [logit(ob), logit(oa)], [cb, ca])
    out = render(sp, camera(), background=torch.tensor(bg))
    expected = oa * ca + (1 - oa) * ob * cb + (1 - oa) * (1 - ob) * bg
    np.testing.assert_allclose(out.rgb[16, 16].numpy(), expected, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(out.alpha[16, 16].item(), 1 - (1 - oa) * (1 - ob), rtol=1e-6)
    np.testing.assert_allclose(out.depth[16, 16].item(), oa * 3.0 + (1 - oa) * ob * 6.0, rtol=1e-6)
    swapped = render(sp[torch.tensor([1, 0])], camera(), background=torch.tensor(bg))
    torch.testing.assert_close(swapped.rgb, out.rgb)


def test_early_termination_skips_the_gaussian_that_would_cross_1e_4() -> None:
    # Three opaque splats: T = 0.01 after one, 1.0000000000000018e-4 after two (still >= 1e-4), and the
    # third would take T below 1e-4, so it is not blended at all.
    colors = [[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]
    sp = splats_at([[0.0, 0.0, 2.0], [0.0, 0.0, 3.0], [0.0, 0.0, 4.0]], math.log(0.05), [12.0] * 3, colors)
    out = render(sp, camera(), background=(1.0, 1.0, 1.0))
    t2 = (1 - 0.99) ** 2
    expected = np.array([0.99, 0.99 * (1 - 0.99), 0.0]) + t2
    np.testing.assert_allclose(out.rgb[16, 16].numpy(), expected, rtol=1e-5, atol=1e-7)  # float32 SH
    np.testing.assert_allclose(out.alpha[16, 16].item(), 1 - t2, rtol=1e-7)


def test_empty_scene_is_background_and_differentiable() -> None:
    sp = sf.Splats.empty(sh_degree=2).requires_grad_()
    out = render(sp, camera(20, 10), background=(0.25, 0.5, 0.75))
    assert out.rgb.shape == (10, 20, 3)
    assert torch.equal(out.rgb, torch.tensor([0.25, 0.5, 0.75]).expand(10, 20, 3))
    assert out.alpha.abs().sum() == 0 and out.depth.abs().sum() == 0
    assert out.n_blends == 0 and out.n_visible == 0 and out.radii.shape == (0,)
    out.rgb.sum().backward()
    assert sp.means.grad is not None and sp.means.grad.shape == (0, 3)


def test_all_behind_camera() -> None:
    sp = splats_at([[0.0, 0.0, -3.0], [0.1, 0.0, 0.1], [0.0, 0.0, 0.19]], -2.0, [2.0] * 3, [[1.0, 0, 0]] * 3)
    out = render(sp, camera(), background=(0.0, 0.0, 1.0))
    assert out.n_visible == 0 and out.n_blends == 0
    assert out.radii.tolist() == [0, 0, 0]
    assert torch.equal(out.rgb, torch.tensor([0.0, 0, 1.0]).expand(33, 33, 3))


def test_infinite_opacity_logit_has_no_nans() -> None:
    sp = splats_at([[0.0, 0.0, 3.0], [0.02, 0.0, 4.0]], math.log(0.03), [math.inf, 0.5],
                   [[1.0, 0, 0], [0, 1.0, 0]]).requires_grad_()
    out = render(sp, camera(), background=(0.3, 0.3, 0.3))
    assert out.alpha[16, 16].item() >= 0.99 - 1e-6
    assert torch.isfinite(out.rgb).all()
    (out.rgb.sum() + out.depth.sum()).backward()
    for name, t in sp.tensors().items():
        assert torch.isfinite(t.grad).all(), name
    assert sp.opacity_logits.grad[0] == 0
    assert sp.opacity_logits.grad[1] != 0


def test_background_gradient_is_final_transmittance() -> None:
    sp = splats_at([[0.0, 0.0, 3.0]], math.log(0.02), [0.0], [[0.5, 0.5, 0.5]])
    bg = torch.tensor([0.2, 0.4, 0.6], requires_grad=True)
    out = render(sp, camera(), background=bg)
    out.rgb[..., 1].sum().backward()
    np.testing.assert_allclose(bg.grad.numpy(), [0.0, (1 - out.alpha).sum().item(), 0.0], rtol=1e-5)


def test_sh_degree_argument_truncates() -> None:
    g = torch.Generator().manual_seed(3)
    n = 20
    sp = sf.Splats(means=torch.randn(n, 3, generator=g) * 0.3 + torch.tensor([0, 0, 4.0]),
                   quats=torch.randn(n, 4, generator=g), log_scales=torch.full((n, 3), -2.5),
                   opacity_logits=torch.zeros(n), sh=torch.randn(n, 16, 3, generator=g) * 0.3)
    cam = camera(40, 30)
    low = render(sp, cam, sh_degree=1)
    torch.testing.assert_close(low.rgb, render(sp.with_sh_degree(1), cam).rgb)
    assert not torch.allclose(low.rgb, render(sp, cam).rgb)
    with pytest.raises(ValueError, match="sh_degree"):
        render(sp.with_sh_degree(1), cam, sh_degree=2)


def test_top_level_exports() -> None:
    sp = splats_at([[0.0, 0.0, 3.0]], -2.0, [0.0], [[0.5, 0.5, 0.5]])
    # sf.render is the function or, once splatfield.render was imported, the callable subpackage
    out = sf.render(sp, camera(), background=(0.1, 0.2, 0.3))
    torch.testing.assert_close(out.rgb, render(sp, camera(), background=(0.1, 0.2, 0.3)).rgb)
    assert sf.RenderOutput is RenderOutput


def test_bad_inputs_raise_clear_errors() -> None:
    sp = splats_at([[0.0, 0.0, 3.0]], -2.0, [0.0], [[0.5, 0.5, 0.5]])
    cam = camera()
    with pytest.raises(ValueError, match="unknown render backend"):
        render(sp, cam, backend="opengl")
    with pytest.raises(ValueError, match="background"):
        render(sp, cam, background=(0.0, 1.0))
    with pytest.raises(TypeError, match="Camera"):
        render(sp, "cam")  # type: ignore[arg-type]
    broken = sp.clone()
    object.__setattr__(broken, "log_scales", torch.zeros(2, 3))  # only a deliberate bypass of frozen gets here
    with pytest.raises(SplatValidationError, match="log_scales"):
        render(broken, cam)
    with pytest.raises(SplatValidationError, match="float32 or float64"):
        render(sp.to(dtype=torch.float16), cam)


def test_cuda_backend_dispatch_without_cuda(monkeypatch: pytest.MonkeyPatch) -> None:
    from splatfield.render import _api

    sp = splats_at([[0.0, 0.0, 3.0]], -2.0, [0.0], [[0.5, 0.5, 0.5]])
    monkeypatch.setattr(_api, "gsplat_available", lambda: False)
    for name in ("cuda", "gsplat"):
        with pytest.raises(RuntimeError, match="gsplat"):
            render(sp, camera(), backend=name)
    monkeypatch.setattr(_api, "gsplat_available", lambda: True)
    with pytest.raises(ValueError, match="CUDA device"):
        render(sp, camera(), backend="cuda")
    # auto on CPU tensors never tries gsplat, even when it is importable
    assert render(sp, camera(), backend="auto").backend == "cpu"
