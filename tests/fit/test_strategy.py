"""Densification: the relocation correction, MCMC's fixed budget, clone / split / prune, and row bookkeeping."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from splatfield.fit.params import NAMES, GaussianParameters
from splatfield.fit.strategy import DefaultStrategy, MCMCStrategy, StepInfo, ops


def _params(n: int, seed: int = 0, opacity: float = 0.5) -> GaussianParameters:
    g = torch.Generator().manual_seed(seed)
    tensors = {"means": torch.randn(n, 3, generator=g), "quats": torch.randn(n, 4, generator=g),
               "log_scales": torch.full((n, 3), -3.0) + 0.1 * torch.randn(n, 3, generator=g),
               "opacity_logits": torch.full((n,), math.log(opacity / (1 - opacity))),
               "sh_dc": torch.randn(n, 1, 3, generator=g), "sh_rest": torch.zeros(n, 3, 3)}
    return GaussianParameters(tensors, {k: 1e-3 for k in NAMES})


def _adam_step(params: GaussianParameters) -> None:
    """One optimiser step, so that every parameter has Adam moments."""
    s = params.splats()
    loss = sum(t.square().sum() for t in (s.means, s.quats, s.log_scales, s.opacity_logits, s.sh))
    loss.backward()
    params.step()
    params.zero_grad()


@pytest.mark.parametrize("o", [0.05, 0.5, 0.97])
@pytest.mark.parametrize("copies", [1, 2, 5, 30])
def test_relocation_correction_preserves_opacity_and_its_integral(o, copies):
    new_o, new_s = ops.relocation_correction(torch.tensor([o], dtype=torch.float64),
                                             torch.tensor([[0.3, 1.0, 2.0]], dtype=torch.float64),
                                             torch.tensor([copies]))
    # N copies stacked: the centre's opacity is the old one
    assert math.isclose(1 - (1 - float(new_o)) ** copies, o, rel_tol=1e-9)
    if copies == 1:
        assert math.isclose(float(new_o), o, rel_tol=1e-12)
        torch.testing.assert_close(new_s, torch.tensor([[0.3, 1.0, 2.0]], dtype=torch.float64))
    # along each axis, the integral of 1 - (1 - o_new g_new(x))^N equals that of o g(x)
    for axis, s in enumerate((0.3, 1.0, 2.0)):
        x = np.linspace(-12 * s, 12 * s, 200001)
        s_new = float(new_s[0, axis])
        stacked = 1 - (1 - float(new_o) * np.exp(-0.5 * (x / s_new) ** 2)) ** copies
        assert math.isclose(np.trapezoid(stacked, x), o * s * math.sqrt(2 * math.pi), rel_tol=1e-6)


def test_mcmc_relocates_the_dead_and_keeps_the_budget():
    params = _params(200)
    _adam_step(params)
    with torch.no_grad():
        params["opacity_logits"][:50] = -10.0  # dead
    strategy = MCMCStrategy(max_splats=220, refine_start=0, refine_every=10, noise_lr=0.0)
    info = StepInfo(None, torch.ones(200), 32, 32, 1e-4)
    done = strategy.after_step(params, 10, info, torch.Generator().manual_seed(0))
    assert done == {"relocated": 50, "added": 10}
    assert len(params) == 210
    opac = torch.sigmoid(params["opacity_logits"].detach())
    assert bool((opac > strategy.min_opacity).all())
    for _ in range(5):  # grows 5% per refinement, never past the budget
        strategy.after_step(params, 10, StepInfo(None, torch.ones(len(params)), 32, 32, 1e-4),
                            torch.Generator().manual_seed(1))
    assert len(params) == 220
    # every parameter and both Adam moments stay row-aligned
    for name in NAMES:
        state = params.optimizer.state[params[name]]
        assert params[name].shape[0] == state["exp_avg"].shape[0] == state["exp_avg_sq"].shape[0] == 220
    # the moved rows restarted their moments
    assert float(params.optimizer.state[params["means"]]["exp_avg"][:50].abs().sum()) == 0


def test_relocated_copies_share_the_source():
    params = _params(4, opacity=0.9)
    with torch.no_grad():
        params["opacity_logits"][1:] = -10.0  # only splat 0 is alive: every dead one lands on it
    ops.relocate(params, torch.tensor([False, True, True, True]), 0.005, torch.Generator().manual_seed(0))
    means = params["means"].detach()
    torch.testing.assert_close(means, means[:1].expand(4, 3))
    assert math.isclose(1 - (1 - float(torch.sigmoid(params["opacity_logits"].detach()[0]))) ** 4, 0.9, rel_tol=1e-5)


def test_noise_moves_transparent_gaussians_and_leaves_opaque_ones():
    params = _params(2)
    with torch.no_grad():
        params["opacity_logits"][0] = -8.0
        params["opacity_logits"][1] = 8.0
    before = params["means"].detach().clone()
    ops.inject_noise(params, 1e3, torch.Generator().manual_seed(0))
    moved = (params["means"].detach() - before).norm(dim=1)
    assert float(moved[0]) > 1e-4 and float(moved[1]) < 1e-12


def test_default_strategy_clones_small_splits_large_and_prunes():
    params = _params(6)
    with torch.no_grad():
        params["log_scales"][:3] = math.log(0.005)  # small: cloned when their gradient is high
        params["log_scales"][3:] = math.log(0.05)  # large: split
        params["opacity_logits"][5] = -8.0  # and pruned below 0.005
    strategy = DefaultStrategy(refine_start=0, refine_every=1, reset_every=10**6)
    grad = torch.zeros(6, 2)
    grad[[0, 3]] = 1e-3  # pixels; x W/2 = 32 x 1e-3 in NDC: above 2e-4
    done = strategy.after_step(params, 1, StepInfo(grad, torch.ones(6), 64, 64, 1e-4),
                               torch.Generator().manual_seed(0))
    assert done == {"cloned": 1, "split": 1, "pruned": 1}
    # 3 small + 1 clone; of the 3 large, one split into two 1.6 times smaller and one pruned
    sizes = sorted(round(math.exp(float(v)), 5) for v in params["log_scales"].detach()[:, 0])
    assert sizes == [0.005] * 4 + [round(0.05 / 1.6, 5)] * 2 + [0.05]


def test_opacity_reset_clamps_and_forgets_moments():
    params = _params(3, opacity=0.8)
    _adam_step(params)
    ops.reset_opacity(params, 0.01)
    torch.testing.assert_close(torch.sigmoid(params["opacity_logits"].detach()), torch.full((3,), 0.01))
    assert float(params.optimizer.state[params["opacity_logits"]]["exp_avg"].abs().sum()) == 0


def test_default_strategy_densifies_the_highest_gradients_up_to_its_budget():
    params = _params(6)
    with torch.no_grad():
        params["log_scales"][:] = math.log(0.005)
    strategy = DefaultStrategy(refine_start=0, refine_every=1, reset_every=10**6, max_splats=8)
    grad = torch.tensor([[1e-3, 0], [5e-3, 0], [2e-3, 0], [4e-3, 0], [0, 0], [3e-3, 0]])
    done = strategy.after_step(params, 1, StepInfo(grad, torch.ones(6), 64, 64, 1e-4),
                               torch.Generator().manual_seed(0))
    assert done["cloned"] == 2 and len(params) == 8
    # the clones are copies of the two highest-gradient Gaussians, rows 1 and 3
    torch.testing.assert_close(params["means"].detach()[6:], params["means"].detach()[[1, 3]])
