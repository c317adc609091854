"""Per-band R^2 of SH coefficients: known answers."""

from __future__ import annotations

import math

import pytest
import torch

from splatfield.vae.sh_fidelity import r2_score, sh_band_r2


def _centred_sh(n: int = 200, k: int = 16, seed: int = 0) -> torch.Tensor:
    """(n, k, 3) random coefficients with exactly zero mean per coefficient and channel over the n splats."""
    sh = torch.randn(n, k, 3, generator=torch.Generator().manual_seed(seed), dtype=torch.float64)
    return sh - sh.mean(0, keepdim=True)


def test_perfect_reconstruction_is_one_and_the_mean_is_zero():
    true = _centred_sh() + torch.tensor([0.3, -0.2, 0.1], dtype=torch.float64)  # not centred on zero
    r = sh_band_r2(true.clone(), true)
    assert set(r) == {"dc", "b1", "b2", "b3", "rest"}
    assert all(v == pytest.approx(1.0) for v in r.values())
    mean = true.mean(0, keepdim=True).expand_as(true)
    assert all(v == pytest.approx(0.0, abs=1e-12) for v in sh_band_r2(mean, true).values())


def test_zeros_score_zero_on_centred_coefficients_and_less_otherwise():
    true = _centred_sh()
    assert all(v == pytest.approx(0.0, abs=1e-12) for v in sh_band_r2(torch.zeros_like(true), true).values())
    shifted = true + 1.0
    assert all(v < -0.5 for v in sh_band_r2(torch.zeros_like(shifted), shifted).values())


def test_known_fraction_and_bands_are_separate():
    true = _centred_sh()
    pred = true.clone()
    pred[:, 1:4] *= 0.5  # band 1 at half amplitude: error = 0.25 of its spread -> R^2 = 0.75
    pred[:, 9:16] = 0.0  # band 3 lost
    r = sh_band_r2(pred, true)
    assert r["dc"] == pytest.approx(1.0) and r["b2"] == pytest.approx(1.0)
    assert r["b1"] == pytest.approx(0.75)
    assert r["b3"] == pytest.approx(0.0, abs=1e-12)
    err = 0.25 * true[:, 1:4].pow(2).sum() + true[:, 9:16].pow(2).sum()
    assert r["rest"] == pytest.approx(float(1 - err / true[:, 1:].pow(2).sum()))


def test_lower_degree_and_no_spread():
    true = _centred_sh(k=4)
    r = sh_band_r2(true, true)
    assert set(r) == {"dc", "b1", "rest"}
    assert math.isnan(r2_score(torch.zeros(5, 3), torch.ones(5, 3)))  # constant truth: R^2 undefined
    with pytest.raises(ValueError, match="SH must be"):
        sh_band_r2(torch.zeros(3, 4), torch.zeros(3, 4))
