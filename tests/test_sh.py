import math

import pytest
import torch

from splatfield import sh


def _random_dirs(n: int, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.nn.functional.normalize(torch.randn(n, 3, generator=g, dtype=torch.float64), dim=-1)


def test_basis_is_orthonormal_on_the_sphere():
    # Monte-Carlo integral of Y_i Y_j over the sphere equals delta_ij / (4 pi) * 4 pi.
    d = _random_dirs(400_000)
    y = sh.sh_basis(3, d)
    gram = (y.T @ y) * (4 * math.pi / len(d))
    assert torch.allclose(gram, torch.eye(16, dtype=torch.float64), atol=0.02)


def test_band1_matches_reference_sign_convention():
    # graphdeco: band 1 = -C1*y*c1 + C1*z*c2 - C1*x*c3
    d = torch.tensor([[0.6, 0.0, 0.8]], dtype=torch.float64)
    coeffs = torch.zeros(1, 4, 3, dtype=torch.float64)
    coeffs[0, 1, 0] = 1.0  # multiplies -C1*y
    coeffs[0, 2, 1] = 1.0  # multiplies C1*z
    coeffs[0, 3, 2] = 1.0  # multiplies -C1*x
    out = sh.eval_sh(coeffs, d)
    assert torch.allclose(out[0], torch.tensor([0.0, sh.C1 * 0.8, -sh.C1 * 0.6], dtype=torch.float64))


def test_band3_constants_against_closed_form():
    d = _random_dirs(50, seed=1)
    x, y, z = d.unbind(-1)
    y_basis = sh.sh_basis(3, d)
    # the m=0 term of band 3 is sqrt(7/(16 pi)) z (5z^2 - 3); with x^2+y^2+z^2=1 it equals C3[3] z(2z^2-3x^2-3y^2)
    expected = math.sqrt(7 / (16 * math.pi)) * z * (5 * z * z - 3)
    assert torch.allclose(y_basis[:, 12], expected, atol=1e-12)


def test_eval_truncates_to_requested_degree():
    d = _random_dirs(10)
    coeffs = torch.randn(10, 16, 3, dtype=torch.float64)
    assert torch.allclose(sh.eval_sh(coeffs, d, degree=1), sh.eval_sh(coeffs[:, :4], d))
    with pytest.raises(ValueError):
        sh.eval_sh(coeffs[:, :4], d, degree=2)


def test_color_is_offset_and_clamped():
    dc = torch.tensor([[[-10.0, 0.0, 1.0]]])
    c = sh.sh_to_color(dc, torch.tensor([[0.0, 0.0, 1.0]]))
    assert c[0, 0] == 0.0
    assert torch.isclose(c[0, 1], torch.tensor(0.5))
    assert torch.isclose(c[0, 2], torch.tensor(0.5 + sh.C0))


def test_rgb_sh_round_trip():
    rgb = torch.rand(100, 3)
    assert torch.allclose(sh.sh_to_rgb(sh.rgb_to_sh(rgb)), rgb, atol=1e-6)


@pytest.mark.parametrize("k", [0, 2, 5, 25])
def test_bad_coefficient_counts_raise(k):
    with pytest.raises(ValueError, match="valid SH size"):
        sh.sh_degree_from_coeffs(k)


# ---------------------------------------------------------------------- numba fast path vs torch formulation
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("degree", [0, 1, 2, 3])
def test_kernel_path_equals_torch_formulation(dtype: torch.dtype, degree: int) -> None:
    # enough directions for the kernel path, in a batched shape and as a non-contiguous view
    d = _random_dirs(2 * 3 * 200, seed=degree).to(dtype).reshape(2, 3, 200, 3)
    fast = sh.sh_basis(degree, d)
    assert fast.shape == (2, 3, 200, (degree + 1) ** 2) and fast.dtype == dtype
    assert torch.equal(fast, sh._sh_basis_torch(degree, d))  # bitwise: same expressions, same order
    strided = d.transpose(1, 2)
    assert torch.equal(sh.sh_basis(degree, strided), sh._sh_basis_torch(degree, strided))


def test_basis_autograd_path_is_differentiable() -> None:
    d = _random_dirs(300, seed=3).requires_grad_(True)  # above the kernel threshold: grad forces torch
    y = sh.sh_basis(3, d)
    assert y.requires_grad
    with torch.no_grad():
        assert torch.equal(y, sh.sh_basis(3, d))
    assert torch.autograd.gradcheck(lambda t: sh.sh_basis(3, t), (d[:20].detach().clone().requires_grad_(True),))
    coeffs = torch.randn(5, 16, 3, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(sh.eval_sh, (coeffs, d[:5].detach().clone().requires_grad_(True)))
