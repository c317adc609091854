"""SH reduction: weak bands dropped per Gaussian, zero bands kept losslessly, refit against truncation."""

from __future__ import annotations

import math

import torch

from splatfield.compress import sh_reduce
from splatfield.example import random_splats
from splatfield.sh import C0, eval_sh


def test_band_energy_and_kept_degrees():
    sh = torch.zeros(3, 16, 3)
    sh[0, 1:4] = 0.1  # band 1 only: energy 9 * 0.01
    sh[1, 9:16] = 0.2  # band 3 only
    sh[2, 4:9] = 0.01  # a weak band 2
    e = sh_reduce.band_energy(sh)
    assert torch.allclose(e[0], torch.tensor([0.09, 0.0, 0.0]))
    assert torch.allclose(e[1], torch.tensor([0.0, 0.0, 21 * 0.04]))
    deg = sh_reduce.kept_degrees(sh, torch.full((3, 3), 0.01))
    assert deg.tolist() == [1, 3, 0]  # band 3 of splat 1 keeps bands 1-2 too (they are stored up to 3)


def test_zero_bands_reduce_to_degree_zero_losslessly():
    s = random_splats(200, 3, seed=0)
    sh = s.sh.clone()
    sh[:, 1:] = 0
    deg = sh_reduce.kept_degrees(sh, torch.full((200, 3), 1e-12))
    assert (deg == 0).all()
    dirs = torch.nn.functional.normalize(torch.randn(200, 7, 3, dtype=torch.float64), dim=-1)
    out = sh_reduce.refit(sh, deg, dirs)
    assert torch.equal(out, sh)  # exactly: the full colour already is the DC colour


def test_refit_without_directions_is_truncation_and_uniform_directions_agree():
    s = random_splats(50, 3, seed=1, higher_sh_std=0.3)
    deg = torch.full((50,), 1)
    trunc = sh_reduce.refit(s.sh, deg)
    assert torch.equal(trunc[:, :4], s.sh[:, :4]) and not trunc[:, 4:].any()
    # many well-spread directions: least squares over them is (nearly) the orthonormal projection
    n = 4000
    i = torch.arange(n, dtype=torch.float64) + 0.5
    phi = torch.arccos(1 - 2 * i / n)
    theta = math.pi * (1 + 5 ** 0.5) * i
    fib = torch.stack([torch.cos(theta) * torch.sin(phi), torch.sin(theta) * torch.sin(phi), torch.cos(phi)], -1)
    out = sh_reduce.refit(s.sh, deg, fib.expand(50, n, 3), prior_weight=1e-9)
    assert torch.allclose(out, trunc.to(out.dtype), atol=2e-3)


def test_refit_fits_the_views_better_than_truncation():
    s = random_splats(100, 3, seed=2, higher_sh_std=0.3)
    deg = torch.zeros(100, dtype=torch.long)
    centres = torch.tensor([[5.0, 0.0, 0.0], [0.0, 5.0, 1.0], [-4.0, 1.0, 3.0]], dtype=torch.float64)
    dirs = sh_reduce.view_directions(s.means, centres)
    full = eval_sh(s.sh.double(), dirs.permute(1, 0, 2))  # (V, N, 3)

    def err(sh):
        return float((eval_sh(sh.double(), dirs.permute(1, 0, 2)) - full).pow(2).mean())

    # known answer: without the prior, the best constant over the views is their mean colour
    free = sh_reduce.refit(s.sh, deg, dirs, prior_weight=1e-12)
    assert torch.allclose(free[:, 0].double() * C0, full.mean(0), atol=1e-6)
    # with the prior it lies between that and truncation, and still fits the views better than truncation
    assert err(free) < err(sh_reduce.refit(s.sh, deg, dirs)) < err(sh_reduce.refit(s.sh, deg))
