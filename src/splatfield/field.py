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
from numba import njit, prange
from torch import Tensor

from .errors import SplatfieldError
from .geometry import quat_to_rotmat, quat_to_rotmat_into, rotmat_to_quat
from .sh import MAX_SH_DEGREE, SH_CONSTANTS_F64, num_sh_coeffs, sh_basis, sh_basis_into
from .splats import Splats, row_index

DEFAULT_N_POINTS = 144
DEFAULT_RADIUS = 1.0
FIELD_DTYPES = (torch.float32, torch.float64)
# Ridge on the non-DC SH coefficients, per point. A direction set that collapsed into a plane (splats
# thinner than the floor) leaves some SH combinations undetermined; penalising only bands >= 1 resolves
# them towards the DC term (band 2's zonal term equals a constant on a great circle and would otherwise take
# DC). Relative to the template's Gram eigenvalue P / 4 pi it biases a fit by ~1e-7.
SH_RIDGE = 1e-8
_CHUNK = 4096  # Gaussians per block of the torch path: bounds float64 intermediates such as the (chunk, P, 16) basis
_BLOCK = 64  # Gaussians per parallel work item of the numba kernels: amortises scratch allocation, balances load
_TINY64 = float(np.finfo(np.float64).tiny)
_NORMALIZE_EPS = 1e-12  # torch.nn.functional.normalize's eps, reproduced by the kernels
_EIG_SWEEPS = 12  # cap of the 3x3 Jacobi eigen-solver; it converges quadratically, in ~4 sweeps
_POLISH_SWEEPS = 2  # one-sided Jacobi sweeps on the coordinates (see _polish_axes)
# Fast-math flags of the kernels' P-long sums: reassociation and FMA contraction only (no finite-math or
# no-NaN assumptions), so they vectorise; they change only the order of rounding, as a BLAS would.
_REASSOC = {"reassoc", "contract"}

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
        index = row_index(index, len(self), self.device)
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


# ---------------------------------------------------------------------- numba kernels
# CPU fast paths of sample() and invert(): one pass per Gaussian, in float64, with no (N, P, K) temporaries.
# Work is split into blocks of _BLOCK Gaussians, each allocating its own small scratch arrays.


@njit(parallel=True, cache=True)
def _sample_kernel(quats: np.ndarray, log_scales: np.ndarray, sh: np.ndarray, u: np.ndarray, floor: float,
                   points: np.ndarray, colors: np.ndarray) -> None:
    """Fill ``points`` and ``colors`` (N, P, 3) (float32 or float64) from float64 splat parameters.

    quats (N, 4), log_scales (N, 3), sh (N, K, 3), template u (P, 3). Per Gaussian: extents
    e = exp(log_s - max log_s), point R diag(e) u, colour SH(normalize(R diag(e / max(e, floor)) u)) + 0.5.
    """
    n, p, k = quats.shape[0], u.shape[0], sh.shape[1]
    for block in prange((n + _BLOCK - 1) // _BLOCK):
        rot = np.empty((3, 3))
        basis_t = np.empty((16, p))  # basis and colours of one Gaussian, point index last
        color_t = np.empty((3, p))
        for i in range(block * _BLOCK, min(n, (block + 1) * _BLOCK)):
            quat_to_rotmat_into(quats[i, 0], quats[i, 1], quats[i, 2], quats[i, 3], rot)
            top = max(log_scales[i, 0], log_scales[i, 1], log_scales[i, 2])
            e0, e1, e2 = math.exp(log_scales[i, 0] - top), math.exp(log_scales[i, 1] - top), \
                math.exp(log_scales[i, 2] - top)
            w0, w1, w2 = e0 / max(e0, floor), e1 / max(e1, floor), e2 / max(e2, floor)
            for j in range(p):
                a0, a1, a2 = u[j, 0] * e0, u[j, 1] * e1, u[j, 2] * e2
                b0, b1, b2 = u[j, 0] * w0, u[j, 1] * w1, u[j, 2] * w2
                dx = b0 * rot[0, 0] + b1 * rot[0, 1] + b2 * rot[0, 2]
                dy = b0 * rot[1, 0] + b1 * rot[1, 1] + b2 * rot[1, 2]
                dz = b0 * rot[2, 0] + b1 * rot[2, 1] + b2 * rot[2, 2]
                for r in range(3):
                    points[i, j, r] = a0 * rot[r, 0] + a1 * rot[r, 1] + a2 * rot[r, 2]
                nrm = max(math.sqrt(dx * dx + dy * dy + dz * dz), _NORMALIZE_EPS)
                sh_basis_into(dx / nrm, dy / nrm, dz / nrm, k, SH_CONSTANTS_F64, basis_t[:, j])
            # sum over coefficients in order, vectorised over points: a P-long loop per term instead of
            # a 16-long dependency chain per point
            color_t[:] = 0.0
            for m in range(k):
                for c in range(3):
                    coeff = sh[i, m, c]
                    for j in range(p):
                        color_t[c, j] += coeff * basis_t[m, j]
            for j in range(p):
                for c in range(3):
                    colors[i, j, c] = color_t[c, j] + 0.5


@njit(cache=True, fastmath=_REASSOC)
def _second_moment(x: np.ndarray, mom: np.ndarray) -> None:
    """Second moment (3, 3) about the origin of cloud ``x`` (P, 3), into ``mom``."""
    p = x.shape[0]
    m00 = m11 = m22 = m01 = m02 = m12 = 0.0
    for j in range(p):
        x0, x1, x2 = float(x[j, 0]), float(x[j, 1]), float(x[j, 2])
        m00 += x0 * x0
        m11 += x1 * x1
        m22 += x2 * x2
        m01 += x0 * x1
        m02 += x0 * x2
        m12 += x1 * x2
    mom[0, 0], mom[1, 1], mom[2, 2] = m00 / p, m11 / p, m22 / p
    mom[0, 1] = mom[1, 0] = m01 / p
    mom[0, 2] = mom[2, 0] = m02 / p
    mom[1, 2] = mom[2, 1] = m12 / p


@njit(cache=True)
def _sym3_eigvecs(m: np.ndarray, v: np.ndarray) -> None:
    """Eigenvectors of the symmetric 3x3 ``m`` (destroyed: left diagonal) into the columns of ``v``.

    Cyclic two-sided Jacobi (Rutishauser's update): as accurate as LAPACK's eigh (eigenvalues to
    eps * the largest), and far cheaper than batched ``torch.linalg.eigh`` for millions of tiny matrices.
    """
    for r in range(3):
        for c in range(3):
            v[r, c] = 1.0 if r == c else 0.0
    for sweep in range(_EIG_SWEEPS):
        if m[0, 1] == 0.0 and m[0, 2] == 0.0 and m[1, 2] == 0.0:
            return
        for p, q in ((0, 1), (0, 2), (1, 2)):
            apq = m[p, q]
            if apq == 0.0:
                continue
            g = 100.0 * abs(apq)
            # after a few sweeps an element below the rounding of both diagonal entries is zero
            if sweep > 3 and abs(m[p, p]) + g == abs(m[p, p]) and abs(m[q, q]) + g == abs(m[q, q]):
                m[p, q] = m[q, p] = 0.0
                continue
            theta = (m[q, q] - m[p, p]) / (2.0 * apq)
            # tangent of the smaller of the angles that zero m[p, q]
            if abs(theta) > 1e150:  # theta^2 would overflow
                t = 0.5 / theta
            else:
                t = math.copysign(1.0 / (abs(theta) + math.sqrt(theta * theta + 1.0)), theta)
            c = 1.0 / math.sqrt(t * t + 1.0)
            s = t * c
            tau = s / (1.0 + c)
            m[p, p] -= t * apq
            m[q, q] += t * apq
            m[p, q] = m[q, p] = 0.0
            r = 3 - p - q  # the third index
            g, h = m[r, p], m[r, q]
            m[r, p] = m[p, r] = g - s * (h + g * tau)
            m[r, q] = m[q, r] = h + s * (g - h * tau)
            for row in range(3):
                g, h = v[row, p], v[row, q]
                v[row, p] = g - s * (h + g * tau)
                v[row, q] = h + s * (g - h * tau)


@njit(cache=True, fastmath=_REASSOC)
def _polish_axes(x: np.ndarray, rot: np.ndarray) -> None:
    """Refine principal axes ``rot`` (3, 3) of cloud ``x`` (P, 3) in place by one-sided Jacobi rotations.

    An eigen-solver of the second moment resolves eigenvalues only to eps * the largest, so the two
    thin axes of a needle come out mixed; rotations computed from the projected coordinates themselves
    (which keep their own relative precision) separate them. Two sweeps suffice from a converged start.
    """
    n = x.shape[0]
    for _ in range(_POLISH_SWEEPS):
        for a, b in ((0, 1), (0, 2), (1, 2)):
            saa = sbb = sab = 0.0
            for j in range(n):
                x0, x1, x2 = float(x[j, 0]), float(x[j, 1]), float(x[j, 2])
                ya = x0 * rot[0, a] + x1 * rot[1, a] + x2 * rot[2, a]
                yb = x0 * rot[0, b] + x1 * rot[1, b] + x2 * rot[2, b]
                saa += ya * ya
                sbb += yb * yb
                sab += ya * yb
            theta = 0.5 * math.atan2(2.0 * sab, saa - sbb)  # zeroes the cross moment
            c, s = math.cos(theta), math.sin(theta)
            for r in range(3):
                ca, cb = rot[r, a], rot[r, b]
                rot[r, a], rot[r, b] = c * ca + s * cb, c * cb - s * ca


@njit(cache=True, fastmath=_REASSOC)
def _canonical_axes(x: np.ndarray, rot: np.ndarray, ext2: np.ndarray) -> None:
    """Canonical form of axes ``rot`` (3, 3) of cloud ``x`` (P, 3), in place; ``ext2`` (3,) gets the
    squared extents 3 mean(y_k^2), descending.

    Axes sorted by extent, descending; the first two signed so that their largest-magnitude component
    is positive; the third their cross product (det R = +1).
    """
    n = x.shape[0]
    for k in range(3):
        acc = 0.0
        for j in range(n):
            y = float(x[j, 0]) * rot[0, k] + float(x[j, 1]) * rot[1, k] + float(x[j, 2]) * rot[2, k]
            acc += y * y
        ext2[k] = 3.0 * (acc / n)
    for k in range(1, 3):  # insertion sort of three columns by extent, descending
        j = k
        while j > 0 and ext2[j] > ext2[j - 1]:
            ext2[j], ext2[j - 1] = ext2[j - 1], ext2[j]
            for r in range(3):
                rot[r, j], rot[r, j - 1] = rot[r, j - 1], rot[r, j]
            j -= 1
    for k in range(2):
        big = 0
        for r in range(1, 3):
            if abs(rot[r, k]) > abs(rot[big, k]):
                big = r
        if rot[big, k] < 0.0:
            for r in range(3):
                rot[r, k] = -rot[r, k]
    rot[0, 2] = rot[1, 0] * rot[2, 1] - rot[2, 0] * rot[1, 1]
    rot[1, 2] = rot[2, 0] * rot[0, 1] - rot[0, 0] * rot[2, 1]
    rot[2, 2] = rot[0, 0] * rot[1, 1] - rot[1, 0] * rot[0, 1]


@njit(cache=True)
def _solve_spd(a: np.ndarray, b: np.ndarray, k: int) -> None:
    """Solve a[:k, :k] z = b[:k] for symmetric positive definite ``a`` by Cholesky, in place.

    ``a``'s lower triangle becomes the Cholesky factor; ``b`` (>= k, 3) becomes the solution.
    """
    for j in range(k):
        d = a[j, j]
        for m in range(j):
            d -= a[j, m] * a[j, m]
        d = math.sqrt(d)
        a[j, j] = d
        for i in range(j + 1, k):
            acc = a[i, j]
            for m in range(j):
                acc -= a[i, m] * a[j, m]
            a[i, j] = acc / d
    for c in range(b.shape[1]):
        for i in range(k):  # L w = b
            acc = b[i, c]
            for m in range(i):
                acc -= a[i, m] * b[m, c]
            b[i, c] = acc / a[i, i]
        for i in range(k - 1, -1, -1):  # L^T z = w
            acc = b[i, c]
            for m in range(i + 1, k):
                acc -= a[m, i] * b[m, c]
            b[i, c] = acc / a[i, i]


@njit(cache=True, fastmath=_REASSOC)
def _normal_equations(basis_t: np.ndarray, values_t: np.ndarray, k: int, ridge: float, gram: np.ndarray,
                      rhs: np.ndarray) -> None:
    """gram[:k, :k] = B^T B + ridge on the diagonal of bands >= 1, rhs[:k] = B^T V, for B = basis_t[:k].T (P, k)
    and V = values_t.T (P, 3).

    These P-long dot products are the bulk of invert's work (see ``_REASSOC`` for how they vectorise).
    """
    p = basis_t.shape[1]
    for a in range(k):
        for b in range(a, k):
            acc = 0.0
            for j in range(p):
                acc += basis_t[a, j] * basis_t[b, j]
            gram[a, b] = gram[b, a] = acc
        for c in range(3):
            acc = 0.0
            for j in range(p):
                acc += basis_t[a, j] * values_t[c, j]
            rhs[a, c] = acc
    for a in range(1, k):
        gram[a, a] += ridge


@njit(cache=True, inline="always")
def _whitened_direction(x0: float, x1: float, x2: float, rot: np.ndarray, clamped: np.ndarray
                        ) -> tuple[float, float, float]:
    """Unit direction of point (x0, x1, x2): its coordinates along the axes ``rot`` divided by the clamped
    extents ``clamped``, turned back into the world frame and normalised (the colour direction of the field)."""
    w0 = (x0 * rot[0, 0] + x1 * rot[1, 0] + x2 * rot[2, 0]) / clamped[0]
    w1 = (x0 * rot[0, 1] + x1 * rot[1, 1] + x2 * rot[2, 1]) / clamped[1]
    w2 = (x0 * rot[0, 2] + x1 * rot[1, 2] + x2 * rot[2, 2]) / clamped[2]
    dx = w0 * rot[0, 0] + w1 * rot[0, 1] + w2 * rot[0, 2]
    dy = w0 * rot[1, 0] + w1 * rot[1, 1] + w2 * rot[1, 2]
    dz = w0 * rot[2, 0] + w1 * rot[2, 1] + w2 * rot[2, 2]
    nrm = max(math.sqrt(dx * dx + dy * dy + dz * dz), _NORMALIZE_EPS)
    return dx / nrm, dy / nrm, dz / nrm


@njit(cache=True)
def _axes_and_clamped_extents(x: np.ndarray, floor: float, mom: np.ndarray, rot: np.ndarray, ext2: np.ndarray,
                              clamped: np.ndarray) -> None:
    """Canonical principal axes ``rot`` of cloud ``x`` (P, 3), squared extents ``ext2`` and the extents
    clamped at ``floor`` of the largest one (``clamped``, used for directions only), in place."""
    _second_moment(x, mom)
    _sym3_eigvecs(mom, rot)
    _polish_axes(x, rot)
    _canonical_axes(x, rot, ext2)
    for k in range(3):
        clamped[k] = math.sqrt(max(ext2[k], _TINY64))
    for k in range(3):
        clamped[k] = max(clamped[k], floor * clamped[0])


@njit(parallel=True, cache=True)
def _directions_kernel(points: np.ndarray, floor: float, dirs: np.ndarray) -> None:
    """(N, P, 3) points (float32 or float64) -> (N, P, 3) float64 colour directions, as :func:`invert` finds them."""
    n, p = points.shape[0], points.shape[1]
    for block in prange((n + _BLOCK - 1) // _BLOCK):
        mom = np.empty((3, 3))
        rot = np.empty((3, 3))
        ext2 = np.empty(3)
        clamped = np.empty(3)
        for i in range(block * _BLOCK, min(n, (block + 1) * _BLOCK)):
            x = points[i]
            _axes_and_clamped_extents(x, floor, mom, rot, ext2, clamped)
            for j in range(p):
                dirs[i, j, 0], dirs[i, j, 1], dirs[i, j, 2] = _whitened_direction(
                    float(x[j, 0]), float(x[j, 1]), float(x[j, 2]), rot, clamped)


@njit(parallel=True, cache=True)
def _invert_kernel(points: np.ndarray, colors: np.ndarray, floor: float, n_coeffs: int, ridge: float,
                   rots: np.ndarray, log_ext: np.ndarray, sh: np.ndarray, finite: np.ndarray) -> None:
    """Principal axes, log-extents and SH fit of every cloud, see :func:`invert`.

    points, colors (N, P, 3), float32 or float64, any strides; outputs rots (N, 3, 3), log_ext (N, 3),
    sh (N, n_coeffs, 3), float64, and finite (N,) bool: whether the Gaussian's points and colours are all
    finite (checked here, where they are read anyway, instead of by a separate pass over the cloud).
    """
    n, p = points.shape[0], points.shape[1]
    for block in prange((n + _BLOCK - 1) // _BLOCK):
        mom = np.empty((3, 3))
        rot = np.empty((3, 3))
        ext2 = np.empty(3)
        clamped = np.empty(3)
        basis_t = np.empty((16, p))  # basis and colours - 0.5 of one cloud, point index last
        values_t = np.empty((3, p))
        gram = np.empty((16, 16))
        rhs = np.empty((16, 3))
        for i in range(block * _BLOCK, min(n, (block + 1) * _BLOCK)):
            x = points[i]
            _axes_and_clamped_extents(x, floor, mom, rot, ext2, clamped)
            for k in range(3):
                log_ext[i, k] = math.log(math.sqrt(max(ext2[k], _TINY64)))
            nonfinite = 0.0  # x * 0 is 0 for finite x and NaN for NaN / +-inf
            for j in range(p):
                x0, x1, x2 = float(x[j, 0]), float(x[j, 1]), float(x[j, 2])
                nonfinite += x0 * 0.0 + x1 * 0.0 + x2 * 0.0
                dx, dy, dz = _whitened_direction(x0, x1, x2, rot, clamped)
                sh_basis_into(dx, dy, dz, n_coeffs, SH_CONSTANTS_F64, basis_t[:, j])
                for c in range(3):
                    values_t[c, j] = float(colors[i, j, c]) - 0.5
                    nonfinite += values_t[c, j] * 0.0
            finite[i] = nonfinite == 0.0
            _normal_equations(basis_t, values_t, n_coeffs, ridge, gram, rhs)
            _solve_spd(gram, rhs, n_coeffs)
            for a in range(n_coeffs):
                for c in range(3):
                    sh[i, a, c] = rhs[a, c]
            for r in range(3):
                for c in range(3):
                    rots[i, r, c] = rot[r, c]


# ---------------------------------------------------------------------- sample
def _eval_sh_batched(sh: Tensor, dirs: Tensor) -> Tensor:
    """sum_k sh[n, k, c] Y_k(dirs[n, p]) for (N, K, 3) coefficients and (N, P, 3) directions -> (N, P, 3)."""
    return torch.bmm(sh_basis(math.isqrt(sh.shape[1]) - 1, dirs), sh)


def _sample_torch(splats: Splats, u: Tensor, floor: float) -> tuple[Tensor, Tensor]:
    """Differentiable (N, P, 3) float64 points and colours of :func:`sample`, for autograd and non-CPU devices."""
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
    if not points:
        empty = torch.zeros(0, u.shape[0], 3, dtype=torch.float64, device=splats.device)
        return empty, empty
    return torch.cat(points), torch.cat(colors)


def _sample_numba(splats: Splats, u: Tensor, floor: float, dtype: torch.dtype) -> tuple[Tensor, Tensor]:
    """(N, P, 3) ``dtype`` points and colours of :func:`sample` from the CPU kernel (no autograd)."""
    n, p = len(splats), u.shape[0]
    np_dtype = np.float64 if dtype == torch.float64 else np.float32
    points, colors = np.empty((n, p, 3), np_dtype), np.empty((n, p, 3), np_dtype)
    as64 = lambda t: t.detach().to(torch.float64).contiguous().numpy()  # noqa: E731
    _sample_kernel(as64(splats.quats), as64(splats.log_scales), as64(splats.sh), as64(u), floor, points, colors)
    return torch.from_numpy(points), torch.from_numpy(colors)


def sample(
    splats: Splats,
    n_points: int = DEFAULT_N_POINTS,
    radius: float = DEFAULT_RADIUS,
    template: Tensor | None = None,
    dtype: torch.dtype = torch.float64,
) -> Field:
    """The field of every Gaussian: P points x = mu + r R diag(s) u for the template points u, normalised.

    Point i of every Gaussian belongs to template point i. Computed in float64 whatever ``dtype``: on
    the CPU without autograd by a parallel numba kernel, otherwise (splats requiring grad, other
    devices) by the equivalent differentiable torch formulation.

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
    needs_grad = torch.is_grad_enabled() and any(t.requires_grad for t in (splats.quats, splats.log_scales, splats.sh))
    if needs_grad or splats.device.type != "cpu":
        points, colors = _sample_torch(splats, u, floor)
    else:
        points, colors = _sample_numba(splats, u, floor, dtype)
    n, p = len(splats), u.shape[0]
    opacity = torch.sigmoid(splats.opacity_logits.to(torch.float64))[:, None].expand(n, p)
    log_size = splats.log_scales.to(torch.float64).amax(-1) + math.log(radius)
    return Field(
        points=points.to(dtype),
        colors=colors.to(dtype),
        opacity=opacity.to(dtype).contiguous(),
        centers=splats.means.to(dtype),
        log_size=log_size.to(dtype),
        sh_degree=splats.sh_degree,
        radius=float(radius),
    )


# ---------------------------------------------------------------------- invert
def invert(field: Field, sh_degree: int | None = None, dtype: torch.dtype = torch.float32) -> Splats:
    """Recover Gaussians from their fields (exactly, up to canonical form, from :func:`sample`'s fields).

    Per Gaussian, in float64 (a parallel numba kernel on the CPU; not differentiable): principal axes of
    the points' second moment about the origin (3x3 Jacobi eigenvectors, then Jacobi-polished on the
    coordinates) give R; extents e_k = sqrt(3 mean y_k^2) of the coordinates y along them give the
    scales; directions normalize(R diag(1/max(e, floor)) y) the SH by least squares (normal equations,
    Cholesky; ridge on bands >= 1); the mean opacity channel the opacity; ``field.centers`` the means.
    See the module doc for the choices.

    Args:
        field: fields of N Gaussians, sampled or decoded (any point order).
        sh_degree: degree to fit, 0..3 (default ``field.sh_degree``); needs P >= (degree + 1)^2.
        dtype: of the returned splats.

    Returns:
        N Gaussians in canonical form (scales descending, det R = +1, quaternion w >= 0); opacity 1 and 0
        come back as logits +inf and -inf. On the field's device.
    """
    if not isinstance(field, Field):
        raise FieldError(f"invert needs a Field, got {type(field).__name__}")
    degree = field.sh_degree if sh_degree is None else sh_degree
    if isinstance(degree, bool) or not isinstance(degree, int) or not 0 <= degree <= MAX_SH_DEGREE:
        raise FieldError(f"sh_degree must be an int in 0..{MAX_SH_DEGREE}, got {degree!r}")
    p = field.n_points
    k = num_sh_coeffs(degree)
    if p < k:
        raise FieldError(f"fitting SH degree {degree} needs at least {k} points, got {p}")
    # (points and colours are checked by the kernel)
    if not (torch.isfinite(field.opacity).all() and torch.isfinite(field.log_size).all()):
        raise FieldError("field has NaN/Inf values")
    n = len(field)
    if n == 0:
        return Splats.empty(degree, device=field.device, dtype=dtype)
    rots, log_ext, sh, finite = np.empty((n, 3, 3)), np.empty((n, 3)), np.empty((n, k, 3)), np.empty(n, np.bool_)
    # strided views (e.g. Field.from_cloud's) go to the kernel as they are: no copy of the cloud
    _invert_kernel(field.points.detach().cpu().numpy(), field.colors.detach().cpu().numpy(), thin_floor(field.dtype),
                   k, SH_RIDGE * p, rots, log_ext, sh, finite)
    if not finite.all():
        raise FieldError("field has NaN/Inf values")
    opacity = field.opacity.to(torch.float64).mean(-1).clamp(0.0, 1.0)
    log_size = field.log_size.to(torch.float64)
    to = lambda a: torch.from_numpy(a).to(field.device)  # noqa: E731
    return Splats(
        means=field.centers.to(dtype),
        quats=rotmat_to_quat(to(rots)).to(dtype),
        log_scales=(to(log_ext) + log_size[:, None] - math.log(field.radius)).to(dtype),
        opacity_logits=(torch.log(opacity) - torch.log1p(-opacity)).to(dtype),  # 1 -> +inf, 0 -> -inf
        sh=to(sh).to(dtype),
    )


def directions(field: Field) -> Tensor:
    """(N, P, 3) float64 colour direction of every point, read from the points as :func:`invert` reads them.

    Principal axes and extents of each cloud, then d = normalize(R diag(1 / max(e, floor)) R^T x) with the
    floor of the field's dtype. For a sampled field this is R u of every template point u (the direction its
    colour was evaluated at) wherever the splat is thicker than the floor, so ``colors - 0.5`` are the SH
    evaluated at these directions. Point order is irrelevant (decoded clouds work too). CPU, no autograd.
    """
    if not isinstance(field, Field):
        raise FieldError(f"directions needs a Field, got {type(field).__name__}")
    points = field.points.detach().cpu().numpy()
    if not np.isfinite(points).all():
        raise FieldError("field has NaN/Inf values")
    out = np.empty(points.shape, np.float64)
    if len(field):
        _directions_kernel(points, thin_floor(field.dtype), out)
    return torch.from_numpy(out)
