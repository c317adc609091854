"""Gaussians as coloured point clouds on their iso-probability ellipsoids (the SF-VAE field), and back.

Following Xin et al., "Learning Unified Representation of 3D Gaussian Splatting" (ICLR 2026), a Gaussian
theta = (mu, q, s, SH, o) is re-encoded as P points on its ellipsoid x = mu + r R diag(s) u, u on the unit
sphere, each carrying a colour and an opacity; :func:`sample` builds that field for many Gaussians at once
and :func:`invert` recovers the Gaussians from a field (exactly from the fields :func:`sample` makes).
``docs/FIELD.md`` discusses each decision below with measurements.

Decisions:

* Template. :func:`sphere_template` gives point sets invariant under the 48 signed permutations of the
  axes (the symmetry group of the cube) and forming a spherical 7-design (every polynomial of degree <= 7
  averages over the points exactly as over the sphere). Symmetry: re-parameterising a Gaussian (q -> -q,
  axes permuted with their scales, two axes negated) maps template points onto template points, so the
  cloud as a set does not change. Design: the points' mean is 0 and second moment I/3 (so the
  centre and the covariance are exact moments of the cloud), and the SH Gram matrix of any rotated copy of
  the template is exactly (P / 4 pi) I up to degree 3, so the colour fit is perfectly conditioned.
* Colour directions. The colour of point x is the SH evaluated at the undeformed direction turned into
  the world frame, d = normalize(Sigma^(-1/2) (x - mu)) = R u, not at the radial direction (x - mu) / |x - mu|:
  for flat splats the radial directions all but collapse into the splat's plane and the SH cannot be
  recovered from them. :func:`invert` recovers d from the cloud alone (principal axes and extents of the
  points, then whitening), so it also works for decoded clouds, whose point order means nothing.
* Thin-axis floor. Whitening divides the coordinate along an axis by that axis's extent; along an axis
  thinner than the rounding of the points that would turn rounding into direction. So the extents used
  for directions only (never the points) are clamped at ``thin_floor(dtype) = 4096 eps`` of the largest one
  (e^-27.7 in float64, e^-7.6 in float32: directions err by at most ~1/4096 from rounding), identically in
  :func:`sample` and :func:`invert`. Fields default to float64 because real scenes are full of splats far
  thinner than float32 can resolve (median thinnest/largest scale e^-11.5 in ``tile_lod1_sh3.ply``).
* Size normalisation. Points are stored as (x - mu) / size with size = radius * largest scale, and
  ``log_size`` beside them: every Gaussian, 1e-4 or 1e3 units across, fills the unit ball with its largest
  axis of length exactly 1, so only shape ratios, orientation, colour and opacity are left to encode, at
  one precision for all sizes. The normalised cloud does not depend on ``radius`` at all.
* Colours are SH + 0.5 unclamped: clamping at 0 (as renderers do after evaluation) would lose the
  negative values and bias the least-squares fit.
* Canonical form of :func:`invert`: scales descending, first two axes with their largest-magnitude
  component positive, third axis their cross product (det R = +1), quaternion with w >= 0. Axes of equal
  extent come back in any rotation within their plane (the Gaussian is the same).
* Position: :func:`invert` uses ``field.centers`` as is and takes moments about the normalised origin; a
  decoded cloud's mean offset is decoder error (the template's mean is exactly 0), and ignoring it costs a
  second-order covariance error instead of a first-order shift.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np
import torch
from torch import Tensor

from .errors import SplatfieldError
from .sh import MAX_SH_DEGREE, num_sh_coeffs, sh_basis
from .splats import Splats, quat_to_rotmat, rotmat_to_quat

DEFAULT_N_POINTS = 144
DEFAULT_RADIUS = 1.0
FIELD_DTYPES = (torch.float32, torch.float64)
# Ridge on the non-DC SH coefficients, per point. A direction set that collapsed into a plane (splats
# thinner than the floor) leaves some SH combinations undetermined; penalising only bands >= 1 resolves
# them towards the DC term (band 2's zonal term equals a constant on a great circle and would otherwise take
# DC). Relative to the template's Gram eigenvalue P / 4 pi it biases a fit by ~1e-7.
SH_RIDGE = 1e-8
_CHUNK = 4096  # Gaussians per block: bounds float64 intermediates such as the (chunk, P, 16) SH basis

# Seeds of the template: per supported size, points in one 1/48 of the sphere whose images under the 48
# signed axis permutations make the template. Found by minimising the Riesz energy sum |x_i - x_j|^-s
# (s = 12) subject to the two design conditions of cube-symmetric point sets,
# mean(x^4 + y^4 + z^4) = 3/5 and mean(x^6 + y^6 + z^6) = 3/7 (scipy SLSQP, best of 6 starts).
_TEMPLATE_SEEDS: dict[int, tuple[tuple[float, float, float], ...]] = {
    96: (
        (0.14607107105021194, 0.35998897914299127, 0.9214505831013571),
        (0.2978517538572373, 0.5625551395370447, 0.7712431832467785),
    ),
    144: (
        (0.12333786311110101, 0.2954447870506439, 0.9473648448870092),
        (0.37500440077993125, 0.5555920447303582, 0.7420843477853608),
        (0.1322515848151594, 0.5335444859827407, 0.8353680624678511),
    ),
}


class FieldError(SplatfieldError, ValueError):
    """A :class:`Field` or an argument of :func:`sample` / :func:`invert` is inconsistent."""


def thin_floor(dtype: torch.dtype) -> float:
    """Smallest extent, relative to the largest, that colour directions of a ``dtype`` field resolve.

    Thinner axes are clamped to it when directions are computed (in :func:`sample` and :func:`invert`
    alike): their coordinate is at the rounding level of the points, and 4096 eps keeps the direction
    error from rounding below ~1/4096.
    """
    return 4096.0 * torch.finfo(dtype).eps


@dataclass
class Field:
    """Coloured point clouds on the ellipsoids of N Gaussians, P points each.

    Attributes:
        points: (N, P, 3) ellipsoid points in the normalised frame (x - centre) / size; the largest
            axis has length 1.
        colors: (N, P, 3) SH colour at each point's direction, + 0.5, not clamped.
        opacity: (N, P) opacity channel in [0, 1] (constant per Gaussian in sampled fields).
        centers: (N, 3) Gaussian means (kept beside a latent code, not encoded).
        log_size: (N,) log of size = radius * largest scale.
        sh_degree: SH degree of the Gaussians the field was sampled from (0..3).
        radius: the iso-probability radius r in standard deviations; enters only ``log_size``.

    All tensors share one device and one dtype, float32 or float64.
    """

    points: Tensor
    colors: Tensor
    opacity: Tensor
    centers: Tensor
    log_size: Tensor
    sh_degree: int
    radius: float = DEFAULT_RADIUS

    def __post_init__(self) -> None:
        names = ("points", "colors", "opacity", "centers", "log_size")
        for name in names:
            if not isinstance(getattr(self, name), Tensor):
                raise FieldError(f"Field.{name} must be a torch.Tensor, got {type(getattr(self, name)).__name__}")
        if self.points.ndim != 3 or self.points.shape[-1] != 3:
            raise FieldError(f"Field.points has shape {tuple(self.points.shape)}, expected (N, P, 3)")
        n, p = self.points.shape[:2]
        expected = {"colors": (n, p, 3), "opacity": (n, p), "centers": (n, 3), "log_size": (n,)}
        for name, shape in expected.items():
            if tuple(getattr(self, name).shape) != shape:
                raise FieldError(f"Field.{name} has shape {tuple(getattr(self, name).shape)}, expected {shape}")
        dtypes = {getattr(self, name).dtype for name in names}
        if len(dtypes) > 1 or self.points.dtype not in FIELD_DTYPES:
            raise FieldError(f"Field tensors must share one dtype, float32 or float64; got {sorted(map(str, dtypes))}")
        devices = {getattr(self, name).device for name in names}
        if len(devices) > 1:
            raise FieldError(f"Field tensors are on different devices: {sorted(map(str, devices))}")
        if isinstance(self.sh_degree, bool) or not isinstance(self.sh_degree, int) \
                or not 0 <= self.sh_degree <= MAX_SH_DEGREE:
            raise FieldError(f"Field.sh_degree must be an int in 0..{MAX_SH_DEGREE}, got {self.sh_degree!r}")
        if not (isinstance(self.radius, (int, float)) and math.isfinite(self.radius) and self.radius > 0):
            raise FieldError(f"Field.radius must be a positive finite number, got {self.radius!r}")

    # ------------------------------------------------------------------ cloud form
    def cloud(self) -> Tensor:
        """(N, P, 7) points ++ colors ++ opacity: the network's input."""
        return torch.cat([self.points, self.colors, self.opacity.unsqueeze(-1)], dim=-1)

    @classmethod
    def from_cloud(cls, cloud: Tensor, centers: Tensor, log_size: Tensor, sh_degree: int,
                   radius: float = DEFAULT_RADIUS) -> Field:
        """Inverse of :meth:`cloud`: split an (N, P, 7) cloud (e.g. a decoder's output) into a field."""
        if not isinstance(cloud, Tensor) or cloud.ndim != 3 or cloud.shape[-1] != 7:
            shape = tuple(cloud.shape) if isinstance(cloud, Tensor) else type(cloud).__name__
            raise FieldError(f"cloud must be an (N, P, 7) tensor, got {shape}")
        return cls(cloud[..., :3], cloud[..., 3:6], cloud[..., 6], centers, log_size, sh_degree, radius)

    # ------------------------------------------------------------------ container protocol
    def __len__(self) -> int:
        return self.points.shape[0]

    @property
    def n_points(self) -> int:
        return self.points.shape[1]

    @property
    def device(self) -> torch.device:
        return self.points.device

    @property
    def dtype(self) -> torch.dtype:
        return self.points.dtype

    def _map(self, fn: Any) -> Field:
        return Field(fn(self.points), fn(self.colors), fn(self.opacity), fn(self.centers), fn(self.log_size),
                     self.sh_degree, self.radius)

    def __getitem__(self, index: Any) -> Field:
        """Select Gaussians by int, slice, index tensor/array or boolean mask; the result is a ``Field``."""
        if isinstance(index, (int, np.integer)) and not isinstance(index, bool):
            i = int(index) + (len(self) if index < 0 else 0)
            if not 0 <= i < len(self):
                raise IndexError(f"index {int(index)} out of range for a Field of {len(self)} Gaussians")
            index = slice(i, i + 1)
        if isinstance(index, np.ndarray):
            index = torch.from_numpy(index)
        if isinstance(index, Tensor):
            index = index.to(self.device)
            if index.dtype == torch.bool and index.shape != (len(self),):
                raise IndexError(f"boolean mask has shape {tuple(index.shape)}, expected ({len(self)},)")
        return self._map(lambda t: t[index])

    def to(self, device: str | torch.device | None = None, dtype: torch.dtype | None = None) -> Field:
        """Move / cast every tensor (casting to float32 drops what float32 cannot resolve, see module doc)."""
        return self._map(lambda t: t.to(device=device, dtype=dtype))

    def __repr__(self) -> str:
        return (f"Field(n={len(self)}, n_points={self.n_points}, sh_degree={self.sh_degree}, "
                f"radius={self.radius}, device={self.device}, dtype={self.dtype})")


# ---------------------------------------------------------------------- template
def _signed_permutations() -> Tensor:
    """(48, 3, 3) float64: every signed permutation matrix (the full symmetry group of the cube)."""
    mats = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            m = torch.zeros(3, 3, dtype=torch.float64)
            m[range(3), perm] = torch.tensor(signs, dtype=torch.float64)
            mats.append(m)
    return torch.stack(mats)


@cache
def _template64(n_points: int) -> Tensor:
    seeds = torch.nn.functional.normalize(torch.tensor(_TEMPLATE_SEEDS[n_points], dtype=torch.float64), dim=-1)
    # orbit of each seed in turn; (48, k, 3) -> (k * 48, 3)
    return torch.einsum("gij,kj->kgi", _signed_permutations(), seeds).reshape(-1, 3)


def sphere_template(n_points: int = DEFAULT_N_POINTS, dtype: torch.dtype = torch.float32) -> Tensor:
    """(P, 3) distinct unit vectors, invariant under signed axis permutations, forming a spherical 7-design.

    Deterministic (the seeds are constants). Supported sizes are 96 and 144: a cube-symmetric set with no
    point on a mirror plane has a multiple of 48 points, and 48 points cannot be a 7-design and uniform.
    """
    if n_points not in _TEMPLATE_SEEDS:
        raise FieldError(f"sphere_template supports n_points in {sorted(_TEMPLATE_SEEDS)}, got {n_points!r}")
    return _template64(n_points).to(dtype)


def _check_template(template: Tensor) -> Tensor:
    """Validate a user template and return it in float64 (P, 3)."""
    if not isinstance(template, Tensor) or template.ndim != 2 or template.shape[1] != 3:
        shape = tuple(template.shape) if isinstance(template, Tensor) else type(template).__name__
        raise FieldError(f"template must be a (P, 3) tensor, got {shape}")
    u = template.detach().to(torch.float64)
    p = u.shape[0]
    if p < num_sh_coeffs(MAX_SH_DEGREE):
        raise FieldError(f"template needs at least {num_sh_coeffs(MAX_SH_DEGREE)} points for the SH fit, got {p}")
    if not torch.isfinite(u).all() or (u.norm(dim=-1) - 1).abs().max() > 1e-6:
        raise FieldError("template points must be finite unit vectors")
    # invert() reads centre and covariance as moments of the cloud, which needs a 2-design
    moment_err = max(float(u.mean(0).abs().max()), float((u.T @ u / p - torch.eye(3, dtype=u.dtype) / 3).abs().max()))
    if moment_err > 1e-6:
        raise FieldError(f"template must have mean 0 and second moment I/3 (a spherical 2-design); "
                         f"it is off by {moment_err:.2e}")
    return u


# ---------------------------------------------------------------------- sample
def _eval_sh_batched(sh: Tensor, dirs: Tensor) -> Tensor:
    """sum_k sh[n, k, c] Y_k(dirs[n, p]) for (N, K, 3) coefficients and (N, P, 3) directions -> (N, P, 3)."""
    return torch.bmm(sh_basis(math.isqrt(sh.shape[1]) - 1, dirs), sh)


def sample(
    splats: Splats,
    n_points: int = DEFAULT_N_POINTS,
    radius: float = DEFAULT_RADIUS,
    template: Tensor | None = None,
    dtype: torch.dtype = torch.float64,
) -> Field:
    """The field of every Gaussian: P points x = mu + r R diag(s) u for the template points u, normalised.

    Point i of every Gaussian belongs to template point i. Computed in float64 whatever ``dtype``.

    Args:
        splats: N Gaussians (validated: no NaN, no zero quaternion).
        n_points: template size P when ``template`` is None (see :func:`sphere_template`).
        radius: iso-probability radius r in standard deviations; the normalised cloud does not depend
            on it, only ``log_size`` does.
        template: (P, 3) unit vectors with mean 0 and second moment I/3; overrides ``n_points``.
        dtype: of the field, float64 (default: exact for every splat) or float32 (what a float32 network
            sees: colours of splats thinner than ``thin_floor(float32)`` are taken at directions in their
            plane, so their colour seen along the normal is lost).

    Returns:
        :class:`Field` of N Gaussians with P points each, on the splats' device.
    """
    if not isinstance(splats, Splats):
        raise FieldError(f"sample needs a Splats, got {type(splats).__name__}")
    splats.validate()
    if not (isinstance(radius, (int, float)) and math.isfinite(radius) and radius > 0):
        raise FieldError(f"radius must be a positive finite number, got {radius!r}")
    if dtype not in FIELD_DTYPES:
        raise FieldError(f"dtype must be torch.float32 or torch.float64, got {dtype}")
    u = (sphere_template(n_points, torch.float64) if template is None else _check_template(template)).to(splats.device)
    floor = thin_floor(dtype)
    points, colors = [], []
    for start in range(0, len(splats), _CHUNK):
        part = splats[start:start + _CHUNK]
        rot = quat_to_rotmat(part.quats.to(torch.float64))                   # (n, 3, 3)
        log_s = part.log_scales.to(torch.float64)
        rel = torch.exp(log_s - log_s.amax(-1, keepdim=True))              # (n, 3) extents, largest = 1
        # rows: x = R diag(e) u  <=>  x^T = u^T diag(e) R^T
        points.append((u * rel[:, None, :]) @ rot.transpose(-1, -2))
        # R diag(e / e_clamped) u: exactly R u unless an axis is below the floor (same formula as invert)
        dirs = (u * (rel / rel.clamp_min(floor))[:, None, :]) @ rot.transpose(-1, -2)
        dirs = torch.nn.functional.normalize(dirs, dim=-1)
        colors.append(_eval_sh_batched(part.sh.to(torch.float64), dirs) + 0.5)
    n, p = len(splats), u.shape[0]
    opacity = torch.sigmoid(splats.opacity_logits.to(torch.float64))[:, None].expand(n, p)
    log_size = splats.log_scales.to(torch.float64).amax(-1) + math.log(radius)
    empty = torch.zeros(0, p, 3, dtype=torch.float64, device=splats.device)
    return Field(
        points=torch.cat(points).to(dtype) if points else empty.to(dtype),
        colors=torch.cat(colors).to(dtype) if colors else empty.to(dtype),
        opacity=opacity.to(dtype).contiguous(),
        centers=splats.means.to(dtype),
        log_size=log_size.to(dtype),
        sh_degree=splats.sh_degree,
        radius=float(radius),
    )


# ---------------------------------------------------------------------- invert
def _jacobi_polish(x: Tensor, rot: Tensor, sweeps: int = 2) -> Tensor:
    """Refine principal axes ``rot`` (n, 3, 3) of clouds ``x`` (n, P, 3) by one-sided Jacobi rotations.

    ``eigh`` of the 3x3 second moment resolves eigenvalues only to eps * the largest, so the two thin
    axes of a needle come out mixed; rotations computed from the projected coordinates themselves (which
    keep their own relative precision) separate them. Two sweeps suffice from eigh's near-diagonal start.
    """
    for _ in range(sweeps):
        for a, b in ((0, 1), (0, 2), (1, 2)):
            y = x @ rot[..., [a, b]]                                  # (n, P, 2)
            saa, sbb = (y[..., 0] ** 2).sum(-1), (y[..., 1] ** 2).sum(-1)
            sab = (y[..., 0] * y[..., 1]).sum(-1)
            theta = 0.5 * torch.atan2(2 * sab, saa - sbb)             # zeroes the cross moment
            c, s = torch.cos(theta)[:, None], torch.sin(theta)[:, None]
            ca, cb = rot[..., a], rot[..., b]
            rot = rot.clone()
            rot[..., a], rot[..., b] = c * ca + s * cb, c * cb - s * ca
    return rot


def _canonical_axes(rot: Tensor, ext2: Tensor) -> tuple[Tensor, Tensor]:
    """Sort axes by extent, descending; sign the first two by their largest component; third = cross."""
    order = ext2.argsort(-1, descending=True)
    ext2 = ext2.gather(-1, order)
    rot = rot.gather(-1, order[:, None, :].expand_as(rot))
    first_two = rot[..., :2]
    biggest = first_two.abs().argmax(-2, keepdim=True)                 # (n, 1, 2)
    sign = torch.where(first_two.gather(-2, biggest) < 0, -1.0, 1.0).to(rot.dtype)
    first_two = first_two * sign
    third = torch.linalg.cross(first_two[..., 0], first_two[..., 1], dim=-1)
    return torch.cat([first_two, third[..., None]], -1), ext2


def _fit_sh(dirs: Tensor, values: Tensor, degree: int) -> Tensor:
    """Least-squares SH (n, K, 3) of ``values`` (n, P, 3) at unit ``dirs`` (n, P, 3), ridge on bands >= 1."""
    basis = sh_basis(degree, dirs)                                      # (n, P, K)
    k, p = basis.shape[-1], basis.shape[-2]
    ridge = torch.full((k,), SH_RIDGE * p, dtype=basis.dtype, device=basis.device)
    ridge[0] = 0.0
    gram = basis.transpose(-1, -2) @ basis + torch.diag(ridge)
    return torch.linalg.solve(gram, basis.transpose(-1, -2) @ values)


def invert(field: Field, sh_degree: int | None = None, dtype: torch.dtype = torch.float32) -> Splats:
    """Recover Gaussians from their fields (exactly, up to canonical form, from :func:`sample`'s fields).

    Per Gaussian, in float64: principal axes of the points' second moment about the origin (eigh, then
    Jacobi-polished) give R; extents e_k = sqrt(3 mean y_k^2) of the coordinates y along them give the
    scales; directions normalize(R diag(1/max(e, floor)) y) the SH by least squares (ridge on bands >= 1);
    the mean opacity channel the opacity; ``field.centers`` the means. See the module doc for the choices.

    Args:
        field: fields of N Gaussians, sampled or decoded (any point order).
        sh_degree: degree to fit, 0..3 (default ``field.sh_degree``); needs P >= (degree + 1)^2.
        dtype: of the returned splats.

    Returns:
        N Gaussians in canonical form (scales descending, det R = +1, quaternion w >= 0); opacity 1 and 0
        come back as logits +inf and -inf.
    """
    if not isinstance(field, Field):
        raise FieldError(f"invert needs a Field, got {type(field).__name__}")
    degree = field.sh_degree if sh_degree is None else sh_degree
    if isinstance(degree, bool) or not isinstance(degree, int) or not 0 <= degree <= MAX_SH_DEGREE:
        raise FieldError(f"sh_degree must be an int in 0..{MAX_SH_DEGREE}, got {degree!r}")
    p = field.n_points
    if p < num_sh_coeffs(degree):
        raise FieldError(f"fitting SH degree {degree} needs at least {num_sh_coeffs(degree)} points, got {p}")
    if not all(torch.isfinite(t).all() for t in (field.points, field.colors, field.opacity, field.log_size)):
        raise FieldError("field has NaN/Inf values")
    floor = thin_floor(field.dtype)
    rots, log_ext, shs = [], [], []
    for start in range(0, len(field), _CHUNK):
        x = field.points[start:start + _CHUNK].to(torch.float64)        # (n, P, 3)
        rot = _jacobi_polish(x, torch.linalg.eigh(x.transpose(-1, -2) @ x / p).eigenvectors)
        rot, ext2 = _canonical_axes(rot, 3 * ((x @ rot) ** 2).mean(1))
        y = x @ rot                                                    # coordinates along canonical axes
        ext = ext2.clamp_min(torch.finfo(torch.float64).tiny).sqrt()
        clamped = ext.clamp_min(floor * ext[:, :1])
        dirs = torch.nn.functional.normalize((y / clamped[:, None, :]) @ rot.transpose(-1, -2), dim=-1)
        values = field.colors[start:start + _CHUNK].to(torch.float64) - 0.5
        rots.append(rot)
        log_ext.append(ext.log())
        shs.append(_fit_sh(dirs, values, degree))
    if not rots:
        return Splats.empty(degree, device=field.device, dtype=dtype)
    opacity = field.opacity.to(torch.float64).mean(-1).clamp(0.0, 1.0)
    log_size = field.log_size.to(torch.float64)
    return Splats(
        means=field.centers.to(dtype),
        quats=rotmat_to_quat(torch.cat(rots)).to(dtype),
        log_scales=(torch.cat(log_ext) + log_size[:, None] - math.log(field.radius)).to(dtype),
        opacity_logits=(torch.log(opacity) - torch.log1p(-opacity)).to(dtype),  # 1 -> +inf, 0 -> -inf
        sh=torch.cat(shs).to(dtype),
    )
