import numpy as np
import pytest
import torch

from splatfield import Splats, SplatValidationError
from splatfield.example import random_splats
from splatfield.geometry import quat_to_rotmat, rotmat_to_quat


def test_shapes_are_checked_and_errors_name_the_field():
    with pytest.raises(SplatValidationError, match="quats"):
        Splats(torch.zeros(3, 3), torch.zeros(3, 3), torch.zeros(3, 3), torch.zeros(3), torch.zeros(3, 1, 3))
    with pytest.raises(SplatValidationError, match="sh"):
        Splats(torch.zeros(3, 3), torch.ones(3, 4), torch.zeros(3, 3), torch.zeros(3), torch.zeros(3, 5, 3))


def test_validate_counts_bad_entries():
    s = random_splats(10, 1)
    s.means[2, 0] = float("nan")
    s.means[7, 1] = float("inf")
    s.sh[4, 2, 1] = float("nan")
    with pytest.raises(SplatValidationError) as err:
        s.validate()
    msg = str(err.value)
    assert "means: 2 of 10" in msg and "first at index 2" in msg
    assert "sh: 1 of 10" in msg


def test_infinite_opacity_logits_are_valid_and_give_exact_opacities():
    s = random_splats(4)
    s.opacity_logits[:] = torch.tensor([float("inf"), float("-inf"), 0.0, 2.0])
    s.validate()
    o = s.opacities
    assert o[0] == 1.0 and o[1] == 0.0 and not torch.isnan(o).any()
    s.opacity_logits[2] = float("nan")
    with pytest.raises(SplatValidationError, match="opacity_logits: 1 of 4"):
        s.validate()


def test_zero_quaternion_rejected():
    s = random_splats(3)
    s.quats[1] = 0
    with pytest.raises(SplatValidationError, match="zero-length"):
        s.validate()


def test_covariance_matches_rotation_and_scales():
    s = random_splats(50, seed=3).to(dtype=torch.float64)
    cov = s.covariances
    evals = torch.linalg.eigvalsh(cov)
    expected = torch.sort(s.scales**2, dim=-1).values
    assert torch.allclose(evals, expected, rtol=1e-9, atol=1e-15)
    r = s.rotations
    assert torch.allclose(r @ r.transpose(-1, -2), torch.eye(3, dtype=torch.float64).expand(50, 3, 3), atol=1e-12)
    assert torch.allclose(torch.linalg.det(r), torch.ones(50, dtype=torch.float64))


def test_rotmat_quat_round_trip_and_sign():
    q = torch.nn.functional.normalize(torch.randn(1000, 4, dtype=torch.float64), dim=-1)
    q2 = rotmat_to_quat(quat_to_rotmat(q))
    q_canon = torch.where(q[:, :1] < 0, -q, q)
    assert torch.allclose(q2, q_canon, atol=1e-10)
    assert (q2[:, 0] >= 0).all()


def test_indexing_masks_and_concat():
    s = random_splats(10, 2)
    mask = torch.arange(10) % 3 == 0
    sub = s[mask]
    assert len(sub) == 4 and torch.equal(sub.means, s.means[mask])
    assert len(s[2]) == 1 and torch.equal(s[2].means[0], s.means[2])
    assert len(s[np.array([1, 5])]) == 2
    assert len(s[2:5]) == 3
    with pytest.raises(IndexError):
        s[torch.ones(3, dtype=torch.bool)]
    both = Splats.concat([s, random_splats(5, 0)])
    assert len(both) == 15 and both.sh_degree == 2
    assert torch.equal(both.sh[10:, 1:], torch.zeros(5, 8, 3))


def test_sh_degree_change():
    s = random_splats(6, 3)
    low = s.with_sh_degree(1)
    assert low.sh_degree == 1 and torch.equal(low.sh, s.sh[:, :4])
    back = low.with_sh_degree(3)
    assert torch.equal(back.sh[:, :4], s.sh[:, :4]) and torch.equal(back.sh[:, 4:], torch.zeros(6, 12, 3))


def test_requires_grad_gives_leaves():
    s = random_splats(5, 1)
    g = s.requires_grad_()
    for t in g.tensors().values():
        assert t.is_leaf and t.requires_grad
    (g.means.sum() + g.sh.sum() + g.opacities.sum() + g.scales.sum() + g.rotations.sum()).backward()
    assert g.means.grad is not None and g.quats.grad is not None and g.log_scales.grad is not None
    assert not s.means.requires_grad


def test_to_and_numpy():
    s = random_splats(4, 1)
    d = s.to(dtype=torch.float64)
    assert d.dtype == torch.float64 and d.means.dtype == torch.float64
    arrs = s.numpy()
    assert set(arrs) == {"means", "quats", "log_scales", "opacity_logits", "sh"}
    assert Splats.from_numpy(**arrs) == s
    assert len(Splats.empty(2)) == 0 and Splats.empty(2).sh_degree == 2
