"""Sinkhorn W2 against exact OT, Chamfer, KL, the loss selector."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.optimize import linear_sum_assignment

from splatfield.vae.losses import (
    chamfer,
    cost_matrix,
    epsilon_schedule,
    kl_divergence,
    make_loss,
    sinkhorn_w2,
    theta_mse,
)


def ellipsoid_clouds(b: int, p: int, seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    d = torch.nn.functional.normalize(torch.randn(b, p, 3, generator=g), dim=-1)
    axes = torch.rand(b, 1, 3, generator=g) * 0.9 + 0.1
    col = 0.5 + 0.2 * torch.randn(b, p, 4, generator=g)
    return torch.cat([d * axes, col], -1)


def exact_w2(x: torch.Tensor, y: torch.Tensor, lam: float) -> np.ndarray:
    """Exact squared W2 of uniform equal-size clouds: an optimal assignment (Birkhoff)."""
    c = cost_matrix(x, y, lam).double().numpy()
    return np.array([ci[linear_sum_assignment(ci)].mean() for ci in c])


@pytest.mark.parametrize("lam", [1.0, 0.01])
def test_sinkhorn_approaches_exact_ot(lam):
    x, y = ellipsoid_clouds(6, 40, 0), ellipsoid_clouds(6, 40, 1)
    exact = exact_w2(x, y, lam)
    accurate = sinkhorn_w2(x, y, lam=lam, blur=0.01, scaling=0.8, iters_per_stage=5, final_iters=200,
                           debias=False).numpy()
    assert np.abs(accurate - exact).max() < 0.02 * exact.mean()
    default = sinkhorn_w2(x, y, lam=lam).numpy()  # debiased, blur 0.02: the training setting
    assert np.abs(default - exact).max() < 0.05 * exact.mean()


def test_debiased_sinkhorn_near_convergence():
    """Needle-like clouds that nearly coincide (late training, points closer than the blur): the cheap
    training solver is far off either way, but the debiased divergence much less than the plain cost."""
    g = torch.Generator().manual_seed(11)
    d = torch.nn.functional.normalize(torch.randn(6, 60, 3, generator=g), dim=-1)
    # constant colour per cloud, as in an SH-0 field: only geometry tells points apart
    x = torch.cat([d * torch.tensor([1.0, 0.02, 0.02]), torch.rand(6, 1, 4, generator=g).expand(-1, 60, -1)], -1)
    y = x + torch.cat([0.02 * torch.randn(6, 60, 3, generator=g), torch.zeros(6, 60, 4)], -1)
    y = y[:, torch.randperm(60, generator=g)]
    exact = exact_w2(x, y, 1.0).mean()
    debiased = float(sinkhorn_w2(x, y).mean())
    plain = float(sinkhorn_w2(x, y, debias=False).mean())
    assert 0.5 * exact < debiased < exact < plain
    assert abs(debiased - exact) < 0.25 * abs(plain - exact)


def test_sinkhorn_gradient_matches_exact_transport():
    x, y = ellipsoid_clouds(3, 24, 2), ellipsoid_clouds(3, 24, 3)
    c = cost_matrix(x, y, 1.0).numpy()
    expected = torch.zeros_like(x)
    for b in range(3):
        r, col = linear_sum_assignment(c[b])
        diff = x[b, r] - y[b, col]
        diff[:, 3:] *= 1.0
        expected[b, r] = 2 * diff / 24
    # Envelope gradient (plan held fixed) with an accurate solve matches the exact transport. Autograd
    # unrolled through a short solve is much worse (it differentiates the unconverged iterations): only
    # a positive correlation is expected of it; docs/VAE.md has the measurements.
    for backprop, settings, min_cos in (("envelope", (0.8, 5, 200), 0.97), ("unroll", (0.7, 2, 20), 0.2)):
        xg = x.clone().requires_grad_()
        scaling, iters, final = settings
        sinkhorn_w2(xg, y, blur=0.01, scaling=scaling, iters_per_stage=iters, final_iters=final, debias=False,
                    backprop=backprop).sum().backward()
        cos = torch.nn.functional.cosine_similarity(xg.grad.flatten(), expected.flatten(), dim=0)
        assert cos > min_cos, (backprop, float(cos))


def test_sinkhorn_debiased_and_batching():
    x, y = ellipsoid_clouds(5, 30, 4), ellipsoid_clouds(5, 30, 5)
    assert torch.allclose(sinkhorn_w2(x, x, debias=True), torch.zeros(5), atol=1e-6)
    d = sinkhorn_w2(x, y, debias=True)
    assert torch.all(d > 0)
    full = sinkhorn_w2(x, y, chunk=2, debias=False)
    # a chunk gives what a batch of its own gives when the schedule (set by the max cost) is the same
    sub = sinkhorn_w2(x[1:3], y[1:3], debias=False)
    if cost_matrix(x[1:3], y[1:3]).amax() == cost_matrix(x, y).amax():
        assert torch.allclose(full[1:3], sub, rtol=1e-4)
    assert torch.allclose(full[1:3], sub, rtol=0.02)
    # symmetric up to the solver's convergence
    assert torch.allclose(sinkhorn_w2(x, y), sinkhorn_w2(y, x), rtol=0.03)


def test_epsilon_schedule():
    eps = epsilon_schedule(4.0, 0.01, 0.5)
    assert eps[0] == 4.0 and eps[-1] == pytest.approx(1e-4)
    assert all(a > b for a, b in zip(eps, eps[1:], strict=False))
    with pytest.raises(ValueError):
        epsilon_schedule(1.0, 0.01, 1.5)


def test_chamfer():
    x, y = ellipsoid_clouds(4, 20, 6), ellipsoid_clouds(4, 25, 7)
    assert torch.allclose(chamfer(x, x), torch.zeros(4), atol=1e-6)
    assert torch.allclose(chamfer(x, y, 0.3), chamfer(y, x, 0.3))
    assert torch.allclose(chamfer(x, x[:, torch.randperm(20)]), torch.zeros(4), atol=1e-6)
    brute = ((x[:, :, None] - y[:, None]) ** 2 * torch.tensor([1, 1, 1, 0.3, 0.3, 0.3, 0.3])).sum(-1)
    assert torch.allclose(chamfer(x, y, 0.3), brute.amin(2).mean(1) + brute.amin(1).mean(1), atol=1e-5)
    # opacity weighted separately
    brute2 = ((x[:, :, None] - y[:, None]) ** 2 * torch.tensor([1, 1, 1, 0.3, 0.3, 0.3, 2.0])).sum(-1)
    assert torch.allclose(chamfer(x, y, 0.3, 2.0), brute2.amin(2).mean(1) + brute2.amin(1).mean(1), atol=1e-5)


def test_chamfer_position_matching():
    x, y = ellipsoid_clouds(4, 20, 6), ellipsoid_clouds(4, 25, 7)
    assert torch.allclose(chamfer(x, x, 10.0, matching="position"), torch.zeros(4), atol=1e-6)
    assert torch.allclose(chamfer(x, y, 3.0, matching="position"), chamfer(y, x, 3.0, matching="position"))
    assert torch.allclose(chamfer(x, x[:, torch.randperm(20)], 3.0, matching="position"), torch.zeros(4), atol=1e-6)
    # brute force: partner = nearest in xyz, cost = full weighted cost of that pair
    w = torch.tensor([1, 1, 1, 3.0, 3.0, 3.0, 3.0])
    full = ((x[:, :, None] - y[:, None]) ** 2 * w).sum(-1)
    geo = ((x[:, :, None, :3] - y[:, None, :, :3]) ** 2).sum(-1)
    expect = full.gather(2, geo.argmin(2, keepdim=True)).squeeze(2).mean(1) + \
        full.gather(1, geo.argmin(1, keepdim=True)).squeeze(1).mean(1)
    assert torch.allclose(chamfer(x, y, 3.0, matching="position"), expect, atol=1e-5)
    # unlike joint matching, colour never changes which partner a point gets: shifting every target colour
    # by the same amount adds exactly lam * |shift|^2 per direction
    shifted = y.clone()
    shifted[..., 3:6] += 0.5
    gap = chamfer(x, shifted, 3.0, matching="position") - chamfer(x, y, 3.0, matching="position")
    colour = ((x[:, :, None, 3:6] - y[:, None, :, 3:6]) ** 2).sum(-1)
    new_colour = ((x[:, :, None, 3:6] - shifted[:, None, :, 3:6]) ** 2).sum(-1)
    idx_xy, idx_yx = geo.argmin(2, keepdim=True), geo.argmin(1, keepdim=True)
    delta = (new_colour - colour)
    expect_gap = 3.0 * (delta.gather(2, idx_xy).squeeze(2).mean(1) + delta.gather(1, idx_yx).squeeze(1).mean(1))
    assert torch.allclose(gap, expect_gap, atol=1e-4)
    xr = x.clone().requires_grad_()
    chamfer(xr, y, 3.0, matching="position").sum().backward()
    assert torch.isfinite(xr.grad).all() and xr.grad[..., 3:].abs().sum() > 0
    with pytest.raises(ValueError, match="matching"):
        chamfer(x, y, matching="nearest")


def test_kl_formula():
    mu, logvar = torch.randn(7, 5), torch.randn(7, 5)
    q = torch.distributions.Normal(mu, (0.5 * logvar).exp())
    p = torch.distributions.Normal(torch.zeros(5), torch.ones(5))
    assert torch.allclose(kl_divergence(mu, logvar), torch.distributions.kl_divergence(q, p).sum(-1), atol=1e-5)
    assert torch.allclose(kl_divergence(torch.zeros(2, 3), torch.zeros(2, 3)), torch.zeros(2))


def test_make_loss():
    x, y = ellipsoid_clouds(2, 16, 8), ellipsoid_clouds(2, 16, 9)
    w2 = make_loss("w2", lam=0.5, blur=0.03)
    assert w2.space == "field" and w2.config == {"name": "w2", "lam": 0.5, "blur": 0.03}
    assert torch.equal(w2(x, y), sinkhorn_w2(x, y, lam=0.5, blur=0.03))
    assert torch.equal(make_loss("chamfer", lam=0.5)(x, y), chamfer(x, y, 0.5))
    t = make_loss("theta_mse")
    assert t.space == "theta" and torch.equal(t(x[:, 0], y[:, 0]), theta_mse(x[:, 0], y[:, 0]))
    with pytest.raises(ValueError, match="unknown loss"):
        make_loss("l1")




def test_chamfer_direction_matching_keeps_the_faces_of_a_flat_splat_apart():
    from splatfield.geometry import quat_to_rotmat
    from splatfield.vae.losses import whitening

    u = torch.nn.functional.normalize(torch.randn(1, 300, 3, generator=torch.Generator().manual_seed(1)), dim=-1)
    top = (u[..., 2:] > 0).float()
    colour = torch.cat([top.expand(-1, -1, 3), torch.ones(1, 300, 1)], -1)  # white on one face, black below
    target = torch.cat([u * torch.tensor([1.0, 0.6, 0.01]), colour], -1)  # a flat splat, faces 0.02 apart
    # the right colours on a slightly tilted, twice too thick splat
    tilt = quat_to_rotmat(torch.nn.functional.normalize(torch.tensor([[1.0, 0.02, 0.0, 0.0]]), dim=-1))[0]
    pred = torch.cat([(u * torch.tensor([1.0, 0.6, 0.02])) @ tilt.T, colour], -1)
    assert chamfer(target, target, 1.0, matching="direction") < 1e-9
    geometry_only = chamfer(pred[..., :3], target[..., :3], matching="position")
    by_direction = chamfer(pred, target, 1.0, matching="direction")
    assert by_direction < 2 * geometry_only + 1e-3
    # position matching pairs points with the other face and charges the correct colours for it
    assert chamfer(pred, target, 1.0, matching="position") > 10 * by_direction
    w = whitening(target)
    assert w.shape == (1, 3, 3) and w.dtype == torch.float64 and torch.allclose(w, w.transpose(1, 2))
    with pytest.raises(ValueError, match="matching"):
        chamfer(target, target, matching="nearest")
