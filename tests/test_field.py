"""splatfield.field: Gaussians <-> coloured point clouds on their ellipsoids."""

from __future__ import annotations

import math

import pytest
import torch

from splatfield.example import random_quats, random_splats
from splatfield.field import (
    Field,
    FieldError,
    invert,
    sample,
    sphere_template,
    thin_floor,
)
from splatfield.geometry import quat_to_rotmat, rotmat_to_quat
from splatfield.sh import num_sh_coeffs, sh_basis
from splatfield.splats import Splats

F64 = torch.float64


def _rel_cov_err(a: Splats, b: Splats) -> float:
    """Max abs covariance difference relative to each Gaussian's largest variance."""
    size2 = (2 * a.log_scales.to(F64).amax(-1)).exp()[:, None, None]
    return float(((a.to(dtype=F64).covariances - b.to(dtype=F64).covariances).abs() / size2).max())


def _flat_splats(n: int, log_ratio: float, sh_degree: int, seed: int = 0) -> Splats:
    """Splats whose thinnest axis is e^log_ratio of the largest (thin axis in random position)."""
    g = torch.Generator().manual_seed(seed)
    log_scales = torch.stack([torch.full((n,), -1.0), -1.0 - 0.5 * torch.rand(n, generator=g),
                              torch.full((n,), -1.0 + log_ratio)], -1)
    log_scales = log_scales[:, torch.randperm(3, generator=g)]
    sh = torch.randn(n, num_sh_coeffs(sh_degree), 3, generator=g) * 0.2
    return Splats(means=torch.randn(n, 3, generator=g, dtype=F64), quats=random_quats(n, g).to(F64),
                  log_scales=log_scales.to(F64), opacity_logits=torch.randn(n, generator=g, dtype=F64), sh=sh.to(F64))


# ---------------------------------------------------------------------- template
@pytest.mark.parametrize("n", [96, 144])
def test_template_distinct_uniform_design(n: int) -> None:
    u = sphere_template(n, dtype=F64)
    assert u.shape == (n, 3)
    assert torch.allclose(u.norm(dim=-1), torch.ones(n, dtype=F64), atol=1e-15)
    dist = torch.cdist(u, u) + 10 * torch.eye(n, dtype=F64)
    # hexagonal packing of n points would space them sqrt(8 pi / (sqrt(3) n)); demand 2/3 of that
    assert dist.min() > 0.66 * math.sqrt(8 * math.pi / (math.sqrt(3) * n))
    # spherical 7-design: every SH product up to degree 6 integrates exactly
    basis = sh_basis(3, u)
    assert torch.allclose(basis.T @ basis * (4 * math.pi / n), torch.eye(16, dtype=F64), atol=1e-12)
    assert u.mean(0).abs().max() < 1e-15
    # a degree-7 moment too (odd: zero by symmetry) and a degree-8 one is merely close to uniform
    assert (u[:, 0] ** 3 * u[:, 1] ** 4).mean().abs() < 1e-15
    assert abs(float((u ** 8).sum(-1).mean()) - 3 / 9) < 0.05


def test_template_deterministic_symmetric_and_checked() -> None:
    u = sphere_template()
    assert u.dtype == torch.float32 and u.shape == (144, 3)
    assert torch.equal(u, sphere_template(144))
    u64 = sphere_template(dtype=F64)
    # invariant under every signed permutation of the axes, e.g. a cyclic permutation and sign flips
    for image in (u64[:, [1, 2, 0]], u64 * torch.tensor([-1.0, 1.0, 1.0], dtype=F64)):
        match = torch.cdist(image, u64, compute_mode="donot_use_mm_for_euclid_dist").min(1).values
        assert match.max() < 1e-14
    with pytest.raises(FieldError, match="supports n_points"):
        sphere_template(48)


# ---------------------------------------------------------------------- exact inversion
@pytest.mark.parametrize("degree", [0, 1, 2, 3])
def test_exact_inversion_random_splats(degree: int) -> None:
    s = random_splats(300, degree, seed=degree, log_scale_range=(-25.0, 0.0), extent=3.0).to(dtype=F64)
    f = sample(s)
    assert f.points.shape == (300, 144, 3) and f.colors.shape == (300, 144, 3) and f.opacity.shape == (300, 144)
    assert f.sh_degree == degree
    r = invert(f, dtype=F64)
    assert r.sh_degree == degree
    assert _rel_cov_err(s, r) < 1e-12
    assert (r.log_scales - s.log_scales.sort(-1, descending=True).values).abs().max() < 1e-5
    assert (r.sh - s.sh).abs().max() < 1e-5
    assert (r.opacity_logits - s.opacity_logits).abs().max() < 1e-9
    assert torch.equal(r.means, s.means)


def test_invert_canonical_form() -> None:
    s = random_splats(200, 1, seed=3).to(dtype=F64)
    r = invert(sample(s), dtype=F64)
    rot = r.rotations
    assert (r.quats[:, 0] >= 0).all()
    assert torch.allclose(torch.linalg.det(rot), torch.ones(200, dtype=F64), atol=1e-12)
    assert (r.log_scales[:, :-1] >= r.log_scales[:, 1:]).all()
    first_two = rot[:, :, :2]
    biggest = first_two.abs().argmax(1, keepdim=True)
    assert (first_two.gather(1, biggest) > 0).all()
    # canonical form is a fixed point
    rr = invert(sample(r), dtype=F64)
    assert (rr.quats - r.quats).abs().max() < 1e-9


def test_float32_round_trip_matches_float32_splats() -> None:
    s = random_splats(300, 3, seed=7)
    r = invert(sample(s))
    assert r.dtype == torch.float32
    assert _rel_cov_err(s, r) < 1e-6
    assert (r.sh - s.sh).abs().max() < 1e-5


def test_opacity_extremes_and_size_radius() -> None:
    s = random_splats(4, 0, seed=1).to(dtype=F64)
    s.opacity_logits[:] = torch.tensor([math.inf, -math.inf, 0.0, 30.0], dtype=F64)
    f = sample(s, radius=2.0)
    assert torch.allclose(f.log_size, s.log_scales.amax(-1) + math.log(2.0))
    assert torch.equal(f.points, sample(s).points)  # the normalised cloud does not depend on the radius
    r = invert(f, dtype=F64)
    assert r.opacity_logits[0] == math.inf and r.opacity_logits[1] == -math.inf
    # 1 - sigmoid(30) ~ 1e-13 keeps only 3 digits in float64, so a logit of 30 comes back to ~1e-3
    assert abs(float(r.opacity_logits[2])) < 1e-12 and abs(float(r.opacity_logits[3]) - 30.0) < 1e-2
    assert _rel_cov_err(s, r) < 1e-12
    assert not torch.isnan(r.opacity_logits).any()


# ---------------------------------------------------------------------- flat and degenerate splats
@pytest.mark.parametrize(("log_ratio", "sh_tol"), [(-18.0, 1e-5), (-25.0, 1e-4)])
def test_flat_splats_invert_exactly(log_ratio: float, sh_tol: float) -> None:
    # float64 points resolve the thin coordinate to ~1e-16, i.e. the direction to 1e-16 / e^-25 ~ 7e-6
    s = _flat_splats(200, log_ratio, 3)
    r = invert(sample(s), dtype=F64)
    assert (r.log_scales - s.log_scales.sort(-1, descending=True).values).abs().max() < 1e-4
    assert _rel_cov_err(s, r) < 1e-12
    assert (r.sh - s.sh).abs().max() < sh_tol


def test_flat_splats_no_dc_leak() -> None:
    """The key failure mode: with directions collapsed into the plane, DC must not leak into bands >= 1."""
    s = _flat_splats(100, -18.0, 3, seed=2)
    s.sh[:, 1:] = 0
    s.sh[:, 0] = torch.rand(100, 3, dtype=F64) * 4 - 2
    for dtype in (F64, torch.float32):  # float32: -18 is below the float32 floor, directions collapse
        r = invert(sample(s, dtype=dtype), dtype=F64)
        assert r.sh[:, 1:].abs().max() < 1e-4, dtype
        assert (r.sh[:, 0] - s.sh[:, 0]).abs().max() < 1e-4, dtype


def test_floor_is_shared_by_sample_and_invert() -> None:
    """Splats thinner than the floor invert exactly too: both sides clamp the same way."""
    s = _flat_splats(50, -40.0, 2, seed=4)
    assert math.exp(-40.0) < thin_floor(F64)
    r = invert(sample(s), dtype=F64)
    assert _rel_cov_err(s, r) < 1e-12
    f, g = sample(s), sample(r)
    for i in range(len(s)):  # same cloud and colours as sets (the canonical axes reorder the points)
        assert (_as_sorted_set(f, i) - _as_sorted_set(g, i)).abs().max() < 1e-4


def test_needles_and_equal_scales() -> None:
    g = torch.Generator().manual_seed(5)
    n = 100
    q = random_quats(n, g).to(F64)
    needle = torch.tensor([0.0, -19.0, -22.0], dtype=F64).expand(n, 3)
    spheroid = torch.tensor([-2.0, -2.0, -3.0], dtype=F64).expand(n, 3)
    ball = torch.full((n, 3), -1.5, dtype=F64)
    for log_scales in (needle, spheroid, ball):
        s = Splats(means=torch.zeros(n, 3, dtype=F64), quats=q, log_scales=log_scales.clone(),
                   opacity_logits=torch.zeros(n, dtype=F64), sh=torch.randn(n, 16, 3, generator=g, dtype=F64) * 0.3)
        r = invert(sample(s), dtype=F64)
        assert _rel_cov_err(s, r) < 1e-12
        assert (r.log_scales - s.log_scales.sort(-1, descending=True).values).abs().max() < 1e-4
        # rotation about a symmetric axis is ambiguous, the colour in every direction is not
        assert (r.sh - s.sh).abs().max() < 1e-5


# ---------------------------------------------------------------------- invariances
def _as_sorted_set(field: Field, i: int) -> torch.Tensor:
    """Point i's 6 channels (points ++ colours), rows sorted lexicographically after rounding."""
    rows = torch.cat([field.points[i], field.colors[i]], -1)
    key = torch.round(rows * 1e6)
    order = sorted(range(len(rows)), key=lambda j: tuple(key[j].tolist()))
    return rows[order]


def test_scale_invariance() -> None:
    base = random_splats(20, 2, seed=11).to(dtype=F64)
    clouds = []
    for c in (1e-4, 1.0, 1e3):
        s = base.replace(means=base.means * c, log_scales=base.log_scales + math.log(c))
        f = sample(s)
        assert torch.allclose(f.log_size, base.log_scales.amax(-1) + math.log(c), atol=1e-12)
        clouds.append(f.cloud())
        r = invert(f, dtype=F64)
        assert _rel_cov_err(s, r) < 1e-12
    assert (clouds[0] - clouds[1]).abs().max() < 1e-12 and (clouds[2] - clouds[1]).abs().max() < 1e-12


def test_reparameterisation_invariance() -> None:
    s = random_splats(10, 3, seed=12, log_scale_range=(-6.0, -1.0)).to(dtype=F64)
    ref = sample(s)
    rot, ls = s.rotations, s.log_scales
    variants = [s.replace(quats=-s.quats, log_scales=ls)]
    # axes permuted with their scales (cyclic: keeps det +1) and two axes negated (a half turn)
    for perm, signs in (([1, 2, 0], [1, 1, 1]), ([2, 0, 1], [1, 1, 1]), ([0, 1, 2], [-1, -1, 1]),
                        ([1, 0, 2], [1, 1, -1])):
        new_rot = rot[:, :, perm] * torch.tensor(signs, dtype=F64)
        assert torch.allclose(torch.linalg.det(new_rot), torch.ones(10, dtype=F64))
        variants.append(s.replace(quats=rotmat_to_quat(new_rot) * 3.0, log_scales=ls[:, perm]))
    for v in variants:
        assert _rel_cov_err(s, v) < 1e-12
        f = sample(v)
        assert torch.allclose(f.log_size, ref.log_size) and torch.equal(f.opacity, ref.opacity)
        for i in range(len(s)):
            assert (_as_sorted_set(f, i) - _as_sorted_set(ref, i)).abs().max() < 1e-9


def test_batched_equals_per_gaussian() -> None:
    s = random_splats(12, 3, seed=13).to(dtype=F64)
    f = sample(s)
    r = invert(f, dtype=F64)
    for i in range(len(s)):
        fi = sample(s[i])
        for name in ("points", "colors", "opacity", "centers", "log_size"):
            assert torch.allclose(getattr(fi, name), getattr(f[i], name), atol=1e-14, rtol=0)
        ri = invert(f[i], dtype=F64)
        assert torch.allclose(ri.covariances, r[i].covariances, atol=1e-14)
        assert torch.allclose(ri.sh, r[i].sh, atol=1e-12)


# ---------------------------------------------------------------------- container and errors
def test_field_container_protocol() -> None:
    s = random_splats(6, 1, seed=14)
    f = sample(s)
    assert len(f) == 6 and f.n_points == 144 and f.dtype == F64
    cloud = f.cloud()
    assert cloud.shape == (6, 144, 7)
    g = Field.from_cloud(cloud, f.centers, f.log_size, f.sh_degree)
    for name in ("points", "colors", "opacity"):
        assert torch.equal(getattr(g, name), getattr(f, name))
    assert len(f[2]) == 1 and len(f[-1]) == 1 and torch.equal(f[-1].points, f.points[5:])
    assert len(f[1:4]) == 3
    mask = torch.tensor([True, False, True, False, False, True])
    assert torch.equal(f[mask].points, f.points[mask])
    assert torch.equal(f[torch.tensor([4, 0])].colors, f.colors[[4, 0]])
    assert f.to(dtype=torch.float32).dtype == torch.float32
    assert len(sample(s, dtype=torch.float32)[:0]) == 0
    empty = invert(sample(s[:0]))
    assert len(empty) == 0 and empty.sh_degree == 1
    # a decoded cloud is any order: inversion does not depend on it
    perm = torch.randperm(144, generator=torch.Generator().manual_seed(0))
    shuffled = Field(f.points[:, perm], f.colors[:, perm], f.opacity[:, perm], f.centers, f.log_size, 1)
    assert torch.allclose(invert(shuffled, dtype=F64).covariances, invert(f, dtype=F64).covariances, atol=1e-14)
    assert torch.allclose(invert(shuffled, dtype=F64).sh, invert(f, dtype=F64).sh, atol=1e-10)


def test_lower_and_higher_fit_degree() -> None:
    s = random_splats(20, 1, seed=15).to(dtype=F64)
    f = sample(s)
    r3 = invert(f, sh_degree=3, dtype=F64)
    assert r3.sh_degree == 3 and r3.sh[:, 4:].abs().max() < 1e-9 and (r3.sh[:, :4] - s.sh).abs().max() < 1e-6
    r0 = invert(f, sh_degree=0, dtype=F64)  # on a design, the degree-0 fit is the band-0 projection
    assert (r0.sh[:, 0] - s.sh[:, 0]).abs().max() < 1e-6


def test_errors_on_bad_input() -> None:
    s = random_splats(3, 1, seed=16)
    f = sample(s)
    with pytest.raises(FieldError):
        sample("not splats")  # type: ignore[arg-type]
    with pytest.raises(FieldError, match="radius"):
        sample(s, radius=0.0)
    with pytest.raises(FieldError, match="dtype"):
        sample(s, dtype=torch.float16)
    with pytest.raises(FieldError, match="supports n_points"):
        sample(s, n_points=100)
    with pytest.raises(FieldError, match="unit"):
        sample(s, template=sphere_template() * 2)
    with pytest.raises(FieldError, match="2-design"):
        sample(s, template=torch.nn.functional.normalize(torch.rand(50, 3), dim=-1))
    bad = s.clone()
    bad.means[0, 0] = math.nan
    with pytest.raises(ValueError, match="NaN"):
        sample(bad)
    with pytest.raises(FieldError, match="sh_degree"):
        invert(f, sh_degree=4)
    with pytest.raises(FieldError, match="needs at least"):
        invert(Field(f.points[:, :8], f.colors[:, :8], f.opacity[:, :8], f.centers, f.log_size, 1), sh_degree=3)
    with pytest.raises(FieldError, match="shape"):
        Field(f.points, f.colors[:, :10], f.opacity, f.centers, f.log_size, 1)
    with pytest.raises(FieldError, match="dtype"):
        Field(f.points, f.colors.float(), f.opacity, f.centers, f.log_size, 1)
    with pytest.raises(FieldError, match="sh_degree"):
        Field(f.points, f.colors, f.opacity, f.centers, f.log_size, 5)
    with pytest.raises(FieldError, match=r"\(N, P, 7\)"):
        Field.from_cloud(f.cloud()[..., :6], f.centers, f.log_size, 1)
    nan_field = Field(f.points.clone(), f.colors, f.opacity, f.centers, f.log_size, 1)
    nan_field.points[0, 0, 0] = math.nan
    with pytest.raises(FieldError, match="NaN"):
        invert(nan_field)
    with pytest.raises(IndexError):
        f[3]
    with pytest.raises(FieldError):
        invert(s)  # type: ignore[arg-type]


def test_custom_template_2_design() -> None:
    # the 6 axis points plus the 8 cube corners, rotated: a 3-design of 14 points is too small for SH 3,
    # but octahedron + cube + cuboctahedron (26 points) is a valid template and inverts exactly
    axes = torch.cat([torch.eye(3), -torch.eye(3)]).to(F64)
    corners = torch.tensor([[a, b, c] for a in (1, -1) for b in (1, -1) for c in (1, -1)], dtype=F64) / math.sqrt(3)
    edges = torch.tensor([[a, b, 0] for a in (1, -1) for b in (1, -1)], dtype=F64) / math.sqrt(2)
    edges = torch.cat([edges, edges[:, [2, 0, 1]], edges[:, [1, 2, 0]]])
    u = torch.cat([axes, corners, edges]) @ quat_to_rotmat(torch.tensor([0.9, 0.1, -0.3, 0.2], dtype=F64)).T
    s = random_splats(10, 2, seed=17).to(dtype=F64)
    f = sample(s, template=u)
    assert f.n_points == 26
    r = invert(f, dtype=F64)
    assert _rel_cov_err(s, r) < 1e-12
    assert (r.sh - s.sh).abs().max() < 1e-6


# ---------------------------------------------------------------------- kernels vs reference formulations
def _reference_invert(field: Field, degree: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The torch formulation invert() had before its numba kernel: (rot (N,3,3), log_ext (N,3), sh (N,K,3)).

    Batched eigh of the second moment, two sweeps of one-sided Jacobi rotations on the coordinates,
    canonical axes, whitened directions and the ridge-regularised normal equations solved by LU.
    """
    x = field.points.to(F64)
    p = x.shape[1]
    rot = torch.linalg.eigh(x.transpose(-1, -2) @ x / p).eigenvectors
    for _ in range(2):
        for a, b in ((0, 1), (0, 2), (1, 2)):
            y = x @ rot[..., [a, b]]
            saa, sbb, sab = (y[..., 0] ** 2).sum(-1), (y[..., 1] ** 2).sum(-1), (y[..., 0] * y[..., 1]).sum(-1)
            theta = 0.5 * torch.atan2(2 * sab, saa - sbb)
            c, s = torch.cos(theta)[:, None], torch.sin(theta)[:, None]
            ca, cb = rot[..., a], rot[..., b]
            rot = rot.clone()
            rot[..., a], rot[..., b] = c * ca + s * cb, c * cb - s * ca
    ext2 = 3 * ((x @ rot) ** 2).mean(1)
    order = ext2.argsort(-1, descending=True)
    ext2, rot = ext2.gather(-1, order), rot.gather(-1, order[:, None, :].expand_as(rot))
    first_two = rot[..., :2]
    sign = torch.where(first_two.gather(-2, first_two.abs().argmax(-2, keepdim=True)) < 0, -1.0, 1.0).to(F64)
    first_two = first_two * sign
    rot = torch.cat([first_two, torch.linalg.cross(first_two[..., 0], first_two[..., 1], dim=-1)[..., None]], -1)
    ext = ext2.clamp_min(torch.finfo(F64).tiny).sqrt()
    clamped = ext.clamp_min(thin_floor(field.dtype) * ext[:, :1])
    dirs = torch.nn.functional.normalize(((x @ rot) / clamped[:, None, :]) @ rot.transpose(-1, -2), dim=-1)
    basis = sh_basis(degree, dirs)
    ridge = torch.full((basis.shape[-1],), 1e-8 * p, dtype=F64)
    ridge[0] = 0.0
    gram = basis.transpose(-1, -2) @ basis + torch.diag(ridge)
    sh = torch.linalg.solve(gram, basis.transpose(-1, -2) @ (field.colors.to(F64) - 0.5))
    return rot, ext.log(), sh


def _mixed_splats(n: int, degree: int, seed: int) -> Splats:
    """Random, flat (e^-18, e^-25), needle and sub-floor splats together."""
    s = random_splats(n, degree, seed=seed, log_scale_range=(-25.0, 0.0)).to(dtype=F64)
    parts = [s] + [_flat_splats(n, r, degree, seed=seed + i) for i, r in enumerate((-18.0, -25.0, -40.0))]
    needle = _flat_splats(n, -22.0, degree, seed=seed + 9)
    needle.log_scales[:] = torch.tensor([0.0, -19.0, -22.0], dtype=F64)
    return Splats.concat(parts + [needle])


@pytest.mark.parametrize("field_dtype", [F64, torch.float32])
@pytest.mark.parametrize("degree", [0, 1, 2, 3])
def test_sample_kernel_equals_torch_formulation(degree: int, field_dtype: torch.dtype) -> None:
    s = _mixed_splats(60, degree, seed=20 + degree)
    fast = sample(s, dtype=field_dtype)
    ref = sample(s.replace(sh=s.sh.clone().requires_grad_(True)),
                 dtype=field_dtype)  # a gradient is needed: the differentiable torch path
    assert ref.colors.requires_grad and not fast.colors.requires_grad
    tol = 1e-14 if field_dtype == F64 else 1e-7  # float32: at most one rounding step apart
    assert (fast.points - ref.points).abs().max() <= tol
    assert (fast.colors - ref.colors.detach()).abs().max() <= tol * 4
    for name in ("opacity", "centers", "log_size"):
        assert torch.equal(getattr(fast, name), getattr(ref, name).detach())


def test_sample_is_differentiable() -> None:
    s = random_splats(30, 2, seed=24).to(dtype=F64)
    quats, log_scales, sh = (t.clone().requires_grad_(True) for t in (s.quats, s.log_scales, s.sh))
    f = sample(s.replace(quats=quats, log_scales=log_scales, sh=sh))
    (f.points.square().sum() + f.colors.sum()).backward()
    assert all(t.grad is not None and torch.isfinite(t.grad).all() for t in (quats, log_scales, sh))
    assert sh.grad.abs().sum() > 0 and log_scales.grad.abs().sum() > 0


@pytest.mark.parametrize("field_dtype", [F64, torch.float32])
@pytest.mark.parametrize("degree", [0, 1, 2, 3])
def test_invert_kernel_equals_reference_formulation(degree: int, field_dtype: torch.dtype) -> None:
    n = 60
    s = _mixed_splats(n, degree, seed=30 + degree)
    sub_floor = torch.arange(5 * n) // n == 3  # the e^-40 group: thin axis and its colours at rounding noise
    exact = sample(s, dtype=field_dtype)
    # a decoded cloud: perturbed and in another point order (axes no longer tie; strided like from_cloud's)
    g = torch.Generator().manual_seed(degree)
    cloud = exact.cloud()
    cloud = (cloud + 1e-3 * torch.randn(cloud.shape, generator=g, dtype=F64).to(field_dtype))[:, torch.randperm(144)]
    decoded = Field.from_cloud(cloud, exact.centers, exact.log_size, degree)
    assert not decoded.points.is_contiguous()
    for f in (exact, decoded):
        r = invert(f, dtype=F64)
        rot, log_ext, sh = _reference_invert(f, degree)
        ref = Splats(means=f.centers.to(F64), quats=rotmat_to_quat(rot),
                     log_scales=log_ext + f.log_size.to(F64)[:, None], opacity_logits=r.opacity_logits, sh=sh)
        assert _rel_cov_err(ref, r) < 1e-12
        # log-scales where the points resolve them (the e^-40 axes come back at noise level, ~e^-37.5)
        resolved = log_ext > -30.0
        assert (r.log_scales - ref.log_scales)[resolved].abs().max() < 1e-6
        # thin splats amplify rounding into directions (7e-6 at e^-25), so both fits agree to that level;
        # the e^-40 group's colours are rounding noise whose size varies with the CPU (2.1e-3 on an AMD EPYC)
        sh_diff = (r.sh - ref.sh).abs().amax((1, 2))
        assert sh_diff[~sub_floor].max() < 1e-4 and sh_diff[sub_floor].max() < 5e-3
        if f is decoded:  # away from ties the axes themselves agree
            assert (r.rotations - ref.rotations).abs().max() < 1e-6


def test_invert_rejects_non_finite_colours() -> None:
    f = sample(random_splats(70, 1, seed=25))  # the kernel checks points and colours, per Gaussian
    for value in (math.inf, -math.inf, math.nan):
        colors = f.colors.clone()
        colors[67, 100, 2] = value
        with pytest.raises(FieldError, match="NaN"):
            invert(Field(f.points, colors, f.opacity, f.centers, f.log_size, 1))


def test_directions_are_the_sampling_directions_in_any_point_order():
    from splatfield.field import directions

    s = random_splats(64, 3, seed=3, log_scale_range=(-9.0, 0.0))
    s.log_scales[0] = torch.tensor([0.0, -0.5, -20.0])  # flat, far below the float32 floor
    f = sample(s)
    rot = quat_to_rotmat(s.quats.double())
    expected = sphere_template(144, torch.float64) @ rot.transpose(1, 2)  # R u: where the colours were taken
    d = directions(f)
    assert d.dtype == torch.float64 and d.shape == (64, 144, 3)
    assert torch.allclose(d, expected, atol=1e-6)  # the flat splat: ~3e-8 from rounding (docs/FIELD.md)
    perm = torch.randperm(144, generator=torch.Generator().manual_seed(0))
    shuffled = Field(f.points[:, perm], f.colors[:, perm], f.opacity[:, perm], f.centers, f.log_size, 3)
    assert torch.allclose(directions(shuffled), expected[:, perm], atol=1e-6)
    with pytest.raises(FieldError, match="needs a Field"):
        directions(f.points)
