"""Collision and contact between two scenes or selections: the convex hulls of their significant extents, an
exact intersection test of the hulls by linear programming with a signed margin, and the pairs of Gaussians
whose ellipsoids overlap.

Convention:
    - Both inputs are in one world frame and unit (the scenes' own; move one with
      :func:`~splatfield.edit.translate` first). A selection is a ``Splats`` subset (``scene[mask]``).
    - Extent of a Gaussian: its k-sigma ellipsoid ``{x : (x - mu)^T Sigma^-1 (x - mu) <= k^2}``, Sigma =
      ``Splats.covariances``. Only *significant* Gaussians count: opacity > ``min_opacity``.
    - Hull of a side: the convex hull H of the union of its significant ellipsoids. Its support function is
      exact, ``h(d) = max_i (mu_i . d + k sqrt(d^T Sigma_i d))``.
    - ``margin = max over unit d of [min_{y in H_b} d.y - max_{x in H_a} d.x]``, i.e. minus the smallest
      support of the Minkowski difference H_a - H_b over unit directions: the signed distance from the origin
      to H_a - H_b. Positive: the hulls are disjoint and the margin is their Euclidean distance. Negative: they
      overlap and -margin is the penetration depth, the length of the shortest translation of b that
      separates them. ``direction`` is the unit d that attains it, pointing from a towards b; in both cases b
      translated by ``-margin * direction`` just touches a.
    - Contact: a pair (i in a, j in b) of significant Gaussians whose k-sigma ellipsoids intersect (an
      exact test, up to thickening each ellipsoid's smallest axis to 1e-5 of its largest). ``contact_box``
      bounds one point of each contacting pair's intersection (a centre inside the other ellipsoid, or a
      point found on the way to where they would first touch if both grew): a box inside the bounding box
      of the contact region, close to it when many pairs touch.

How the margin is computed. Each ellipsoid ``mu + A u`` (A = k R S, |u| <= 1) is sampled at the 32 fixed
points ``u_j`` of :data:`ELLIPSOID_POINTS`, whose hull contains the ball of radius
:data:`ELLIPSOID_INRADIUS` (0.886): the sampled polytope P of a side lies between the hull of the
0.886k-sigma ellipsoids and H. Before sampling, the Gaussians whose bounding sphere lies inside an inner
polytope (spanned by the exact support points along 128 directions) are culled: they can neither add a
vertex nor attain the support of H along any direction. The others, the rim, are few (hundreds for a
150k-splat capture); a rim of more than 7,800 Gaussians (a convex shell of splats, every one on the hull)
gives instead its exact support points along 1024 directions, and a polytope of more than 4096 vertices
keeps those extreme along 4096 directions: P stays inside H either way. Linear programs
(``scipy.optimize.linprog``, HiGHS) on P's vertices decide exactly whether the two P intersect (an LP whose
optimum is 0 exactly when they do) and find the best direction: for disjoint P the Euclidean distance, a
concave maximisation over the unit ball solved by cutting planes (to 1e-7 of the scene size); for
overlapping P the penetration depth, the farthest vertex of the polar body of P_a - P_b, by LP ascent from
the best of the polytopes' facet normals and 256 fixed directions (the global optimum in practice; in
theory a local one). Last, the exact gap of the true hulls ``g(d) = -h_a(d) - h_b(-d)`` is maximised by
Nelder-Mead about that direction, over the rims. ``margin`` is g there: exact along ``direction`` and a
lower bound of the margin; ``margin_bound``, the margin of the polytopes, is an upper bound (for overlap:
up to the local-optimum caveat).

How contacts are found. Only Gaussians whose bounding sphere (radius k * largest scale) meets the other
side's outer polytope ``{x : d . x <= h(d)}`` (exact supports along the 128 directions and +-direction)
can touch it. Those are split into powers-of-two classes of bounding radius; for each pair of classes, the
class of larger radii is hashed into a grid of cells half as wide as the largest sum of two radii, and
each Gaussian of the other class visits the cells its reach meets (a numba kernel, parallel over the
queries, in Morton order): pairs whose bounding spheres meet are tested exactly, after cheap separating-axis
rejections (the centre line and each one's shortest axis, with exact projections). A k-d tree's pair lists
cost more than the tests themselves on dense contact (scipy's ``cKDTree.sparse_distance_matrix``: 13 s
for the 86M candidate pairs of two superimposed 150k-splat captures); the grid never stores a pair.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from numba import njit, prange
from scipy.optimize import linprog, minimize
from scipy.spatial import ConvexHull, QhullError

from ..errors import SplatValidationError
from ..geometry import quat_to_rotmat
from ..morton import morton_order
from ..splats import Splats

DEFAULT_K = 2.0
DEFAULT_MIN_OPACITY = 0.1
# Relative to the scene size (the larger bounding-box diagonal of the two sides' extents).
DEFAULT_TOLERANCE = 1e-3


def fibonacci_sphere(m: int) -> np.ndarray:
    """(m, 3) unit vectors spread evenly over the sphere (the Fibonacci lattice), deterministic."""
    i = np.arange(m) + 0.5
    z = 1 - 2 * i / m
    phi = math.pi * (1 + math.sqrt(5)) * i
    r = np.sqrt(1 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], 1)


ELLIPSOID_POINTS = fibonacci_sphere(32)
# The radius of the largest ball about the origin inside the hull of ELLIPSOID_POINTS.
ELLIPSOID_INRADIUS = float(-ConvexHull(ELLIPSOID_POINTS).equations[:, 3].max())
_CULL_DIRECTIONS = fibonacci_sphere(128)  # argmax Gaussians along these span a side's inner polytope
_START_DIRECTIONS = fibonacci_sphere(256)  # penetration-depth starts, with the hulls' facet normals
_DENSE_DIRECTIONS = fibonacci_sphere(1024)  # support points of a rim too large to sample
_POINT_BUDGET = 250_000  # sampled points of a rim (32 per ellipsoid) beyond which it is not sampled
_MAX_VERTICES = 4096
_REDUCE_DIRECTIONS = fibonacci_sphere(_MAX_VERTICES)
_CHUNK = 8192  # Gaussians per vectorised block (bounds the (directions, chunk) temporaries)
_FLAT_RATIO = 1e-5  # the pair test thickens each Gaussian's smallest scale to this fraction of its largest
_LP_TOL = 1e-7  # in units of the scene size (the LPs run on coordinates normalised to it; HiGHS: ~1e-9)


@dataclass(frozen=True, eq=False)
class Collision:
    """What :func:`collide` found (fields in the scenes' world frame and unit; the module's ``Convention``).

    Attributes:
        intersect: whether any significant Gaussian of a touches one of b (``contacts > 0``).
        verdict: ``"disjoint"`` (margin > tolerance: nothing can touch), ``"touching"`` (|margin| <=
            tolerance), ``"overlapping"`` (margin < -tolerance and Gaussians touch) or ``"hulls-overlap"``
            (the hulls overlap by more than the tolerance but no two significant Gaussians touch: an object
            inside a ring, say).
        margin: signed distance of the hulls along ``direction``, exact there; a lower bound of the margin.
        margin_bound: the margin of the polytopes inside the hulls, an upper bound; ``margin_bound - margin``
            bounds the error.
        direction: (3,) unit vector from a towards b; b moved by ``-margin * direction`` just touches a.
        contacts: pairs of significant Gaussians (one of each side) whose k-sigma ellipsoids intersect.
        contact_mask_a: (len(a),) bool, the Gaussians of a in some contacting pair (a selection of a).
        contact_mask_b: (len(b),) bool, likewise for b.
        contact_box: (2, 3) min and max corner of one point of each contacting pair's intersection, or
            None without contacts.
        hull_a: (n, 3) vertices of a's polytope (inside its hull H; the module docstring).
        hull_b: (n, 3) likewise for b.
        significant_a: Gaussians of a that count (opacity > min_opacity).
        significant_b: likewise for b.
        size: the scene size the relative tolerance refers to: the larger bounding-box diagonal of the two
            sides' significant extents.
        tolerance: the absolute margin below which the verdict is "touching".
        k: sigma multiple of the extents.
        min_opacity: opacity threshold of significance.
    """

    intersect: bool
    verdict: str
    margin: float
    margin_bound: float
    direction: np.ndarray
    contacts: int
    contact_mask_a: torch.Tensor
    contact_mask_b: torch.Tensor
    contact_box: np.ndarray | None
    hull_a: np.ndarray = field(repr=False)
    hull_b: np.ndarray = field(repr=False)
    significant_a: int
    significant_b: int
    size: float
    tolerance: float
    k: float
    min_opacity: float

    @property
    def contacts_a(self) -> int:
        """Gaussians of a in contact with b."""
        return int(self.contact_mask_a.sum())

    @property
    def contacts_b(self) -> int:
        """Gaussians of b in contact with a."""
        return int(self.contact_mask_b.sum())

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready summary (no per-splat masks)."""
        box = None if self.contact_box is None else {"min": self.contact_box[0].tolist(),
                                                      "max": self.contact_box[1].tolist()}
        return {
            "intersect": self.intersect, "margin": self.margin, "contacts": self.contacts, "verdict": self.verdict,
            "margin_bound": self.margin_bound, "direction": self.direction.tolist(),
            "contacts_a": self.contacts_a, "contacts_b": self.contacts_b, "contact_box": box,
            "significant_a": self.significant_a, "significant_b": self.significant_b,
            "hull_vertices_a": len(self.hull_a), "hull_vertices_b": len(self.hull_b), "size": self.size,
            "tolerance": self.tolerance, "k": self.k, "min_opacity": self.min_opacity,
        }


def collide(
    a: Splats,
    b: Splats,
    *,
    k: float = DEFAULT_K,
    min_opacity: float = DEFAULT_MIN_OPACITY,
    tolerance: float | None = None,
    on_progress: Callable[[int, int], None] | None = None,
) -> Collision:
    """Whether and how two scenes or selections collide (the module's ``Convention`` defines every figure).

    Args:
        a, b: the two sides, in one frame.
        k: extents are k-sigma ellipsoids. The default 2 is the extent a practitioner sees as surface: a
            fully opaque Gaussian still has alpha e^-2 = 0.14 at 2 sigma, but 0.011 at 3 sigma, where
            rasterisers stop drawing it; k = 3 counts those faint fringes too (every pixel a splat can paint).
        min_opacity: Gaussians at or below this opacity are ignored (haze and floaters: at 0.1 a splat lets
            90% of the light through even at its centre). In [0, 1).
        tolerance: absolute margin within which the sides count as touching; default 1e-3 of the scene size.
        on_progress: called as ``(done, total)`` over the blocks of the contact search.

    Raises:
        ValueError: a bad k, min_opacity or tolerance, or a side without significant Gaussians.
        SplatValidationError: significant Gaussians with non-finite centres, scales or rotations.
    """
    if not (math.isfinite(k) and k > 0):
        raise ValueError(f"k must be finite and > 0, got {k!r}")
    if not 0 <= min_opacity < 1:
        raise ValueError(f"min_opacity must be in [0, 1), got {min_opacity!r}")
    if tolerance is not None and not (math.isfinite(tolerance) and tolerance >= 0):
        raise ValueError(f"tolerance must be finite and >= 0, got {tolerance!r}")
    ea, eb = _Extents.of(a, k, min_opacity, "a"), _Extents.of(b, k, min_opacity, "b")
    lo = np.minimum(ea.box[0], eb.box[0])
    hi = np.maximum(ea.box[1], eb.box[1])
    origin = (lo + hi) / 2
    size = max(float(np.linalg.norm(ea.box[1] - ea.box[0])), float(np.linalg.norm(eb.box[1] - eb.box[0])))
    unit = max(float(np.linalg.norm(hi - lo)), 1e-30)  # the LPs work in coordinates of about unit size
    tol = DEFAULT_TOLERANCE * size if tolerance is None else float(tolerance)

    hull_a, hull_b = ea.hull(), eb.hull()
    rim_a, rim_b, va, vb = hull_a.rim, hull_b.rim, hull_a.vertices, hull_b.vertices
    bound, direction = _hull_margin((va - origin) / unit, (vb - origin) / unit, hull_a.normals, hull_b.normals)
    margin, direction = _refine(rim_a, rim_b, direction, unit)
    mask_a, mask_b = np.zeros(len(a), bool), np.zeros(len(b), bool)
    contacts, box = 0, None
    if margin <= 0:  # a positive margin is exact along `direction`: the true hulls are apart, nothing touches
        contacts, rows_a, rows_b, box = _contacts(ea, eb, rim_a, rim_b, direction, on_progress)
        mask_a[rows_a], mask_b[rows_b] = True, True
    if margin > tol:
        verdict = "disjoint"
    elif margin >= -tol:
        verdict = "touching"
    else:
        verdict = "overlapping" if contacts else "hulls-overlap"
    return Collision(
        intersect=contacts > 0, verdict=verdict, margin=margin, margin_bound=max(float(bound * unit), margin),
        direction=direction, contacts=contacts, contact_mask_a=torch.from_numpy(mask_a).to(a.device),
        contact_mask_b=torch.from_numpy(mask_b).to(b.device), contact_box=box, hull_a=va, hull_b=vb,
        significant_a=len(ea.index), significant_b=len(eb.index), size=size, tolerance=tol, k=float(k),
        min_opacity=float(min_opacity),
    )


# ---------------------------------------------------------------------- one side's extents and hull
@dataclass(frozen=True)
class _Extents:
    """A side's significant ellipsoids ``centre + axes @ u``, |u| <= 1, in float64."""

    index: np.ndarray  # (n,) rows of the input
    centres: np.ndarray  # (n, 3)
    rotations: np.ndarray  # (n, 3, 3): R
    semi: np.ndarray  # (n, 3): semi-axes k S
    shape: np.ndarray  # (n, 6): A A^T as (xx, yy, zz, xy, xz, yz)
    radius: np.ndarray  # (n,) bounding-sphere radius, k * largest scale
    box: np.ndarray  # (2, 3) bounding box of the ellipsoids

    @property
    def axes(self) -> np.ndarray:
        """(n, 3, 3) A = k R S: the ellipsoids are centre + A u, |u| <= 1."""
        return self.rotations * self.semi[:, None, :]

    @classmethod
    def of(cls, s: Splats, k: float, min_opacity: float, name: str) -> _Extents:
        opacity = s.opacities.detach().cpu().double().numpy()
        if np.isnan(opacity).any():
            raise SplatValidationError(f"{name} has {int(np.isnan(opacity).sum())} splats with NaN opacity")
        index = np.flatnonzero(opacity > min_opacity)
        if not len(index):
            raise ValueError(f"{name} has no splat with opacity above min_opacity={min_opacity:g} "
                             f"({len(s)} splats in all)")
        sel = torch.from_numpy(index).to(s.device)
        means = s.means.detach()[sel].cpu().double()
        quats = s.quats.detach()[sel].cpu().double()
        scales = s.log_scales.detach()[sel].cpu().double().exp()
        bad = ~(torch.isfinite(means).all(1) & torch.isfinite(scales).all(1) & torch.isfinite(quats).all(1)
                & (quats.norm(dim=1) > 0))
        if bad.any():
            raise SplatValidationError(f"{name} has {int(bad.sum())} significant splats with non-finite centres, "
                                       "scales or rotations (or a zero quaternion); remove them first")
        rotations, semi = quat_to_rotmat(quats).numpy(), k * scales.numpy()
        centres = means.numpy()
        shape = _shape_entries(rotations * semi[:, None, :])
        half = np.sqrt(shape[:, :3])  # the ellipsoid's half extent along each world axis
        box = np.stack([(centres - half).min(0), (centres + half).max(0)])
        return cls(index, centres, rotations, semi, shape, semi.max(1), box)

    def subset(self, rows: np.ndarray) -> _Extents:
        return _Extents(self.index[rows], self.centres[rows], self.rotations[rows], self.semi[rows],
                        self.shape[rows], self.radius[rows], self.box)

    def support_max(self, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Exact support of the union of the ellipsoids along (m, 3) unit directions and the ellipsoid
        attaining it: (m,) values ``max_i c_i . d + sqrt(d^T A_i A_i^T d)`` and (m,) rows i."""
        best, row = np.empty(len(directions)), np.empty(len(directions), np.int64)
        _support_kernel(np.ascontiguousarray(directions, dtype=np.float64), self.centres, self.shape, self.radius,
                        best, row)
        return best, row

    def support(self, directions: np.ndarray) -> np.ndarray:
        """(m,) exact support of the union of the ellipsoids along (m, 3) unit directions."""
        return self.support_max(directions)[0]

    def support_points(self, directions: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """(m, 3) points of the union of the ellipsoids farthest along (m, 3) unit directions (``rows``: the
        ellipsoids attaining the support, if known)."""
        rows = self.support_max(directions)[1] if rows is None else rows
        axes = self.rotations[rows] * self.semi[rows, None, :]
        reach = np.einsum("mji,mj->mi", axes, directions)  # A^T d
        reach /= np.maximum(np.linalg.norm(reach, axis=1, keepdims=True), 1e-300)
        return self.centres[rows] + np.einsum("mij,mj->mi", axes, reach)

    def points(self, rows: np.ndarray) -> np.ndarray:
        """(len(rows) * 32, 3) points sampled on the ellipsoids of ``rows`` (:data:`ELLIPSOID_POINTS`)."""
        axes = self.rotations[rows] * self.semi[rows, None, :]
        pts = self.centres[rows, None, :] + np.einsum("nij,mj->nmi", axes, ELLIPSOID_POINTS)
        return pts.reshape(-1, 3)

    def hull(self) -> _Hull:
        """A polytope inside the hull H of the ellipsoids, close to it, and the ellipsoids that reach H's
        boundary (the rim).

        The points of the ellipsoids farthest along the 128 cull directions span an inner polytope Q. An
        ellipsoid whose bounding sphere lies inside Q is culled: Q's vertices are among the polytope's
        points, so the polytope contains it whole, and it never attains the support of H. The others, the
        rim, are sampled at ELLIPSOID_POINTS; a rim too large for that (a convex shell of splats, where every
        splat is on the hull) gives instead its exact support points along 1024 directions. Beyond 4096
        vertices, only those extreme along 4096 directions are kept (a sub-polytope: still inside H).
        """
        n = len(self.centres)
        if n <= 64:
            return _Hull.of(self.points(np.arange(n)), self)
        extreme = self.support_max(_CULL_DIRECTIONS)[1]
        inner = _qhull(self.support_points(_CULL_DIRECTIONS, extreme))
        corners = inner.points[inner.vertices]
        normals, offsets = inner.equations[:, :3], inner.equations[:, 3]
        # a small safety margin: Qhull's equations are exact to rounding only (or joggled)
        slack = 1e-9 * float(np.linalg.norm(self.box[1] - self.box[0]))
        keep = np.zeros(n, bool)
        for s in range(0, n, _CHUNK):
            e = s + _CHUNK
            keep[s:e] = (self.centres[s:e] @ normals.T + offsets).max(1) + self.radius[s:e] > -slack
        keep[extreme] = True
        rim = self.subset(np.flatnonzero(keep))
        if len(rim.index) * len(ELLIPSOID_POINTS) <= _POINT_BUDGET:
            samples = rim.points(np.arange(len(rim.index)))
        else:
            samples = rim.support_points(_DENSE_DIRECTIONS)
        return _Hull.of(np.concatenate([corners, samples]), rim)


@dataclass(frozen=True)
class _Hull:
    """A side's polytope (vertices, outward unit facet normals) inside its hull H, and the rim ellipsoids."""

    vertices: np.ndarray
    normals: np.ndarray
    rim: _Extents

    @classmethod
    def of(cls, points: np.ndarray, rim: _Extents) -> _Hull:
        hull = _qhull(points)
        vertices = hull.points[hull.vertices]
        if len(vertices) > _MAX_VERTICES:
            extreme = np.unique(np.concatenate([
                (_REDUCE_DIRECTIONS[s:s + 512] @ vertices.T).argmax(1) for s in range(0, _MAX_VERTICES, 512)]))
            hull = _qhull(vertices[extreme])
            vertices = hull.points[hull.vertices]
        return cls(vertices, hull.equations[:, :3], rim)


def _shape_entries(axes: np.ndarray) -> np.ndarray:
    """(n, 6) entries (xx, yy, zz, xy, xz, yz) of the symmetric A A^T for (n, 3, 3) A."""
    p = axes @ axes.transpose(0, 2, 1)
    return np.stack([p[:, 0, 0], p[:, 1, 1], p[:, 2, 2], p[:, 0, 1], p[:, 0, 2], p[:, 1, 2]], 1)


def _qhull(points: np.ndarray) -> ConvexHull:
    """Qhull of ``points``; joggled input (option QJ) when they are flat or otherwise degenerate."""
    try:
        return ConvexHull(points)
    except QhullError:
        return ConvexHull(points, qhull_options="QJ")


# ---------------------------------------------------------------------- the LPs on the hull vertices
def _hull_margin(va: np.ndarray, vb: np.ndarray, normals_a: np.ndarray,
                 normals_b: np.ndarray) -> tuple[float, np.ndarray]:
    """Margin of the polytopes conv(va), conv(vb) (normalised coordinates) and its unit direction.

    LP over (d, alpha, beta): maximise beta - alpha with va @ d <= alpha, vb @ d >= beta, |d|_inf <= 1. Its
    optimum is 0 (at d = 0) exactly when the polytopes intersect, positive when they are disjoint: the exact
    intersection test. Disjoint: the Euclidean distance by cutting planes on |d| <= 1. Intersecting: the
    penetration depth (:func:`_penetration`).
    """
    na, nb = len(va), len(vb)
    a_ub = np.zeros((na + nb, 5))
    a_ub[:na, :3], a_ub[:na, 3] = va, -1
    a_ub[na:, :3], a_ub[na:, 4] = -vb, 1
    rows, rhs = a_ub, np.zeros(na + nb)
    bounds = [(-1, 1)] * 3 + [(None, None)] * 2
    upper, best, best_dir = math.inf, -math.inf, None
    for _ in range(200):
        res = _solve([0, 0, 0, 1, -1], rows, rhs, bounds)
        upper = min(upper, -res.fun)  # the optimum over an outer polytope of the unit ball
        if best_dir is None and upper <= _LP_TOL:
            return _penetration(va, vb, normals_a, normals_b)
        d = res.x[:3]
        norm = float(np.linalg.norm(d))
        value = -res.fun / max(norm, 1.0)  # the objective is homogeneous in d: value at the unit d/|d|
        if value > best:
            best, best_dir = value, d / norm
        if upper - best <= _LP_TOL or norm <= 1 + _LP_TOL:  # converged, or at the solver's own tolerance
            break
        rows = np.vstack([rows, np.r_[d / norm, 0, 0]])  # the tangent plane of the ball at d/|d|
        rhs = np.r_[rhs, 1.0]
    return best, best_dir


def _penetration(va: np.ndarray, vb: np.ndarray, normals_a: np.ndarray,
                 normals_b: np.ndarray) -> tuple[float, np.ndarray]:
    """(-depth, direction) for intersecting polytopes: depth = min over unit d of h(d), h the support of
    C = conv(va) - conv(vb).

    The minimum is at the farthest vertex of the polar body {d : h(d) <= 1} (depth = 1 / its norm). From
    each of the best start directions (facet normals of a, reversed ones of b, 256 fixed directions), LP
    ascent: maximise u . d over the polar body, set u = d / |d|, repeat; |d| grows at every step.
    """
    def h(dirs: np.ndarray) -> np.ndarray:
        return np.concatenate([(d @ va.T).max(1) - (d @ vb.T).min(1) for d in np.array_split(
            dirs, max(1, len(dirs) // 256))])

    starts = np.concatenate([_START_DIRECTIONS, normals_a, -normals_b])
    starts = starts[np.argsort(h(starts))]
    chosen: list[np.ndarray] = []
    for u in starts:
        if all(float(u @ c) < 1 - 1e-6 for c in chosen):
            chosen.append(u)
        if len(chosen) == 6:
            break
    na, nb = len(va), len(vb)
    a_ub = np.zeros((na + nb + 1, 5))
    a_ub[:na, :3], a_ub[:na, 3] = va, -1
    a_ub[na:na + nb, :3], a_ub[na:na + nb, 4] = -vb, 1
    a_ub[-1, 3:] = 1, -1
    rhs = np.zeros(na + nb + 1)
    rhs[-1] = 1
    bounds = [(-1e9, 1e9)] * 3 + [(None, None)] * 2  # the box only bites when the polytopes barely touch
    best_depth, best_dir = math.inf, chosen[0]
    for u in chosen:
        depth = float(h(u[None])[0])
        for _ in range(50):
            d = _solve(np.r_[-u, 0, 0], a_ub, rhs, bounds).x[:3]
            norm = float(np.linalg.norm(d))
            if norm <= 0 or 1 / norm >= depth - _LP_TOL:
                break
            depth, u = 1 / norm, d / norm
        if depth < best_depth:
            best_depth, best_dir = depth, u
    return -best_depth, best_dir


def _refine(ea: _Extents, eb: _Extents, direction: np.ndarray, scale: float) -> tuple[float, np.ndarray]:
    """The exact margin of the true hulls along unit ``direction``, polished by Nelder-Mead.

    The gap along d, ``g(d) = -h_a(d) - h_b(-d)`` with the exact supports, is maximised over unit d near the
    LP's direction (a gnomonic chart about it; g is concave for disjoint hulls, and locally for overlap the
    LP found the basin). The LP ran on the sampled hulls, so its direction is slightly off for the true
    ones; every value here is exact along its direction, so the result is a lower bound of the margin and
    only improves on the LP's.
    """
    helper = np.eye(3)[int(np.abs(direction).argmin())]
    e1 = np.cross(direction, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(direction, e1)

    def unit(x: np.ndarray) -> np.ndarray:
        d = direction + x[0] * e1 + x[1] * e2
        return d / np.linalg.norm(d)

    def negative_gap(x: np.ndarray) -> float:
        d = unit(x)
        return float(eb.support(-d[None])[0] + ea.support(d[None])[0])

    start = -negative_gap(np.zeros(2))
    step = 0.02  # radians: the LP's direction is off by about the sampling's angular error or less
    res = minimize(negative_gap, np.zeros(2), method="Nelder-Mead",
                   options={"initial_simplex": [[0, 0], [step, 0], [0, step]], "xatol": 1e-8,
                            "fatol": 1e-12 * scale, "maxfev": 400})
    if -res.fun <= start:
        return start, direction
    return float(-res.fun), unit(res.x)


def _solve(c: Any, a_ub: np.ndarray, b_ub: np.ndarray, bounds: list) -> Any:
    res = linprog(c, A_ub=a_ub, b_ub=b_ub, bounds=bounds, method="highs")
    if res.status != 0:  # the programs are feasible (d = 0) and bounded by construction
        raise RuntimeError(f"linprog failed: {res.message}")
    return res


# ---------------------------------------------------------------------- Gaussian-level contacts
def _contacts(ea: _Extents, eb: _Extents, rim_a: _Extents, rim_b: _Extents, direction: np.ndarray,
              on_progress: Callable[[int, int], None] | None) -> tuple[int, np.ndarray, np.ndarray, np.ndarray | None]:
    """Pairs of intersecting ellipsoids: (count, input rows of a and of b in some pair, contact box); the
    module docstring describes the search."""
    dirs = np.concatenate([_CULL_DIRECTIONS, direction[None], -direction[None]])
    near_a, near_b = _near(ea, dirs, rim_b.support(dirs)), _near(eb, dirs, rim_a.support(dirs))
    if not len(near_a) or not len(near_b):
        return 0, ea.index[:0], eb.index[:0], None
    # in Morton order: neighbouring queries then visit the same cells
    sa = ea.subset(near_a[morton_order(ea.centres[near_a])])
    sb = eb.subset(near_b[morton_order(eb.centres[near_b])])
    floor = 1e-9 * max(float(sa.radius.max()), float(sb.radius.max()))  # also the radius of points
    shape_a, shape_b = _thickened_shapes(sa, floor), _thickened_shapes(sb, floor)
    cls_a, cls_b = _size_classes(sa.radius, floor), _size_classes(sb.radius, floor)
    classes_a = [np.flatnonzero(cls_a == c) for c in np.unique(cls_a)]
    classes_b = [np.flatnonzero(cls_b == c) for c in np.unique(cls_b)]
    origin = np.minimum(sa.centres.min(0), sb.centres.min(0))
    hit_a, hit_b = np.zeros(len(sa.index), np.bool_), np.zeros(len(sb.index), np.bool_)
    count, lo, hi = 0, np.full(3, np.inf), np.full(3, -np.inf)
    total, done = len(classes_a) * len(classes_b), 0
    for rows_a in classes_a:
        for rows_b in classes_b:
            reach_a, reach_b = float(sa.radius[rows_a].max()), float(sb.radius[rows_b].max())
            if reach_a >= reach_b:  # the grid holds the class of larger Gaussians; the others query it
                n, box = _join(sb, shape_b, rows_b, hit_b, sa, shape_a, rows_a, hit_a, origin, reach_a + reach_b)
            else:
                n, box = _join(sa, shape_a, rows_a, hit_a, sb, shape_b, rows_b, hit_b, origin, reach_a + reach_b)
            if n:
                count += n
                lo, hi = np.minimum(lo, box[0]), np.maximum(hi, box[1])
            done += 1
            if on_progress is not None:
                on_progress(done, total)
    return count, sa.index[hit_a], sb.index[hit_b], (np.stack([lo, hi]) if count else None)


def _join(q: _Extents, q_shape: np.ndarray, q_rows: np.ndarray, q_hit: np.ndarray, g: _Extents, g_shape: np.ndarray,
          g_rows: np.ndarray, g_hit: np.ndarray, origin: np.ndarray, reach: float) -> tuple[int, np.ndarray]:
    """Test the Gaussians ``q_rows`` of q against ``g_rows`` of g, whose bounding radii sum to at most
    ``reach``; mark the ones in contact; (pair count, (2, 3) box)."""
    cell = reach / 2  # a query then visits at most 5 cells along each axis, and only those its reach meets
    cells, start, items = _hash_grid(np.ascontiguousarray(g.centres[g_rows]), origin, cell)
    g_rows = g_rows[items]  # stored bucket by bucket: a bucket's Gaussians are contiguous in memory
    count = np.zeros(len(q_rows), np.int64)
    box = np.empty((len(q_rows), 6))
    q_local, g_local = np.zeros(len(q_rows), np.bool_), np.zeros(len(g_rows), np.bool_)
    _join_kernel(q.centres[q_rows], q_shape[q_rows], q.radius[q_rows], g.centres[g_rows], g_shape[g_rows],
                 g.radius[g_rows], float(g.radius[g_rows].max()), origin, cell, cells[items], start, count, box,
                 q_local, g_local)
    q_hit[q_rows[q_local]] = True
    g_hit[g_rows[g_local]] = True
    n = int(count.sum())
    if not n:
        return 0, box[:0]
    box = box[count > 0]
    return n, np.stack([box[:, :3].min(0), box[:, 3:].max(0)])


def _near(e: _Extents, dirs: np.ndarray, other_support: np.ndarray) -> np.ndarray:
    """Rows of ``e`` whose bounding sphere meets the polytope {x : dirs @ x <= other_support}."""
    keep = np.zeros(len(e.centres), bool)
    for start in range(0, len(e.centres), _CHUNK):
        block = slice(start, start + _CHUNK)
        keep[block] = (e.centres[block] @ dirs.T - other_support).max(1) <= e.radius[block]
    return np.flatnonzero(keep)


def _size_classes(radius: np.ndarray, floor: float) -> np.ndarray:
    """Powers-of-two classes of bounding radii."""
    return np.floor(np.log2(np.maximum(radius, floor))).astype(np.int64)


def _thickened_shapes(e: _Extents, floor: float) -> np.ndarray:
    """(n, 16) per ellipsoid: its shape matrix P (6 entries), P^-1 (6), its shortest axis (3) and semi-axis
    (1), every semi-axis made at least _FLAT_RATIO of the largest and at least ``floor``: flat splats would
    make the pair test ill conditioned (points singular), and the extents grow by at most that much."""
    semi = np.maximum(e.semi, np.maximum(_FLAT_RATIO * e.radius[:, None], floor))
    shape = _shape_entries(e.rotations * semi[:, None, :])
    thin = semi.argmin(1)
    rows = np.arange(len(semi))
    return np.concatenate([shape, _inverse6(shape), e.rotations[rows, :, thin], semi[rows, thin, None]], 1)


@njit(parallel=True, cache=True)
def _support_kernel(directions, centres, shape, radius, best, row):  # pragma: no cover (compiled)
    """Per direction d, the largest c . d + sqrt(d^T P d) and where; c . d + radius bounds it from above, so
    most ellipsoids cost a dot product."""
    for m in prange(len(directions)):
        dx, dy, dz = directions[m, 0], directions[m, 1], directions[m, 2]
        b, r = -np.inf, 0
        for i in range(len(centres)):
            linear = centres[i, 0] * dx + centres[i, 1] * dy + centres[i, 2] * dz
            if linear + radius[i] <= b:
                continue
            value = linear + math.sqrt(max(_quadratic(shape[i], 0, dx, dy, dz), 0.0))
            if value > b:
                b, r = value, i
        best[m], row[m] = b, r


@njit(cache=True, inline="always")
def _quadratic(p, o, dx, dy, dz):  # pragma: no cover (compiled)
    """d^T S d for the symmetric S stored as p[o:o + 6] = (xx, yy, zz, xy, xz, yz)."""
    return (p[o] * dx * dx + p[o + 1] * dy * dy + p[o + 2] * dz * dz
            + 2 * (p[o + 3] * dx * dy + p[o + 4] * dx * dz + p[o + 5] * dy * dz))


def _inverse6(p: np.ndarray) -> np.ndarray:
    """(n, 6) entries of the inverses of (n, 6) symmetric positive definite matrices."""
    full = p[:, [[0, 3, 4], [3, 1, 5], [4, 5, 2]]]
    inv = np.linalg.inv(full)
    return np.stack([inv[:, 0, 0], inv[:, 1, 1], inv[:, 2, 2], inv[:, 0, 1], inv[:, 0, 2], inv[:, 1, 2]], 1)


@njit(cache=True, inline="always")
def _cell_hash(x: int, y: int, z: int, mask: int) -> int:  # pragma: no cover (compiled)
    return ((x * 73856093) ^ (y * 19349663) ^ (z * 83492791)) & mask


@njit(cache=True)
def _hash_grid(centres, origin, cell):  # pragma: no cover (compiled)
    """Cells of ``centres`` and their lists by hash bucket: (cells (n, 3), start (buckets + 1), items (n))."""
    n = len(centres)
    buckets = 1
    while buckets < 2 * n:
        buckets *= 2
    cells = np.empty((n, 3), np.int64)
    bucket = np.empty(n, np.int64)
    start = np.zeros(buckets + 1, np.int64)
    for i in range(n):
        for a in range(3):
            cells[i, a] = int(np.floor((centres[i, a] - origin[a]) / cell))
        bucket[i] = _cell_hash(cells[i, 0], cells[i, 1], cells[i, 2], buckets - 1)
        start[bucket[i] + 1] += 1
    for b in range(buckets):
        start[b + 1] += start[b]
    fill = start[:-1].copy()
    items = np.empty(n, np.int64)
    for i in range(n):
        items[fill[bucket[i]]] = i
        fill[bucket[i]] += 1
    return cells, start, items


@njit(parallel=True, cache=True)
def _join_kernel(qc, qp, qr, gc, gp, gr, g_reach, origin, cell, cells, start, count, box, q_hit,
                 g_hit):  # pragma: no cover (compiled)
    """For each query Gaussian: the grid Gaussians in the cells its reach (its radius + the grid's largest)
    meets whose bounding spheres meet its own, tested exactly; per query the count of contacts and the box
    of their contact points."""
    mask = len(start) - 2
    for i in prange(len(qc)):
        reach = qr[i] + g_reach
        ox, oy, oz = qc[i, 0] - origin[0], qc[i, 1] - origin[1], qc[i, 2] - origin[2]
        x0, x1 = int(np.floor((ox - reach) / cell)), int(np.floor((ox + reach) / cell))
        y0, y1 = int(np.floor((oy - reach) / cell)), int(np.floor((oy + reach) / cell))
        z0, z1 = int(np.floor((oz - reach) / cell)), int(np.floor((oz + reach) / cell))
        n = 0
        bx0 = by0 = bz0 = np.inf
        bx1 = by1 = bz1 = -np.inf
        for x in range(x0, x1 + 1):
            ex = max(x * cell - ox, 0.0, ox - (x + 1) * cell)  # distance from the centre to the cell, per axis
            for y in range(y0, y1 + 1):
                ey = max(y * cell - oy, 0.0, oy - (y + 1) * cell)
                if ex * ex + ey * ey > reach * reach:
                    continue
                for z in range(z0, z1 + 1):
                    ez = max(z * cell - oz, 0.0, oz - (z + 1) * cell)
                    if ex * ex + ey * ey + ez * ez > reach * reach:
                        continue
                    b = _cell_hash(x, y, z, mask)
                    for j in range(start[b], start[b + 1]):
                        if cells[j, 0] != x or cells[j, 1] != y or cells[j, 2] != z:
                            continue  # another cell in the same bucket
                        dx, dy, dz = gc[j, 0] - qc[i, 0], gc[j, 1] - qc[i, 1], gc[j, 2] - qc[i, 2]
                        apart = qr[i] + gr[j]
                        if dx * dx + dy * dy + dz * dz > apart * apart:
                            continue
                        inside, px, py, pz = _touch(qc[i], qp[i], qr[i], gp[j], gr[j], dx, dy, dz)
                        if inside:
                            n += 1
                            g_hit[j] = True
                            bx0, by0, bz0 = min(bx0, px), min(by0, py), min(bz0, pz)
                            bx1, by1, bz1 = max(bx1, px), max(by1, py), max(bz1, pz)
        count[i] = n
        if n:
            q_hit[i] = True
            box[i, 0], box[i, 1], box[i, 2] = bx0, by0, bz0
            box[i, 3], box[i, 4], box[i, 5] = bx1, by1, bz1


@njit(cache=True, inline="always")
def _touch(centre, p1, r1, p2, r2, dx, dy, dz):  # pragma: no cover (compiled)
    """Exact test of the ellipsoids {x : (x - c)^T P^-1 (x - c) <= 1} at c1 = ``centre`` and
    c2 = c1 + (dx, dy, dz), each given as :func:`_thickened_shapes` lays it out; returns whether they
    intersect and, if so, a point in both (a centre inside the other ellipsoid, a point x(l) below, or the
    point where they would first touch as both grew).

    With D = c2 - c1 and M(l) = (1 - l) P1 + l P2, f(l) = l (1 - l) D^T M(l)^-1 D is concave on (0, 1) and
    its maximum is the squared scale at which the ellipsoids first touch when both grow about their
    centres (Gilitschenski & Hanebeck 2012), so they intersect iff max f <= 1. Safeguarded Newton on f'
    finds the maximum; f > 1 anywhere proves them apart at once. The touching point
    c1 + (1 - l) P1 M^-1 D at the maximiser lies in both.
    """
    # separating axes with exact projections: the centre line, then each one's shortest axis (flat splats)
    if dx * dx + dy * dy + dz * dz > (math.sqrt(_quadratic(p1, 0, dx, dy, dz))
                                     + math.sqrt(_quadratic(p2, 0, dx, dy, dz))):
        return False, 0.0, 0.0, 0.0
    if abs(p1[12] * dx + p1[13] * dy + p1[14] * dz) > p1[15] + math.sqrt(_quadratic(p2, 0, p1[12], p1[13], p1[14])):
        return False, 0.0, 0.0, 0.0
    if abs(p2[12] * dx + p2[13] * dy + p2[14] * dz) > p2[15] + math.sqrt(_quadratic(p1, 0, p2[12], p2[13], p2[14])):
        return False, 0.0, 0.0, 0.0
    # one centre inside the other ellipsoid: a point of both at once
    if _quadratic(p2, 6, dx, dy, dz) <= 1.0:
        return True, centre[0], centre[1], centre[2]
    if _quadratic(p1, 6, dx, dy, dz) <= 1.0:
        return True, centre[0] + dx, centre[1] + dy, centre[2] + dz
    a0, a1, a2, a3, a4, a5 = p1[0], p1[1], p1[2], p1[3], p1[4], p1[5]
    q0, q1, q2 = p2[0] - a0, p2[1] - a1, p2[2] - a2
    q3, q4, q5 = p2[3] - a3, p2[4] - a4, p2[5] - a5
    lam = r1 / (r1 + r2) if r1 + r2 > 0 else 0.5  # exact for two balls
    lo, hi = 0.0, 1.0
    yx = yy = yz = 0.0
    at = lam  # the l that y = M(l)^-1 D belongs to
    for _ in range(60):
        m0, m1, m2 = a0 + lam * q0, a1 + lam * q1, a2 + lam * q2
        m3, m4, m5 = a3 + lam * q3, a4 + lam * q4, a5 + lam * q5
        # inverse of the symmetric [[m0 m3 m4] [m3 m1 m5] [m4 m5 m2]] by its adjugate
        c0, c1, c2 = m1 * m2 - m5 * m5, m0 * m2 - m4 * m4, m0 * m1 - m3 * m3
        c3, c4, c5 = m4 * m5 - m3 * m2, m3 * m5 - m4 * m1, m3 * m4 - m0 * m5
        det = m0 * c0 + m3 * c3 + m4 * c4
        c0, c1, c2, c3, c4, c5 = c0 / det, c1 / det, c2 / det, c3 / det, c4 / det, c5 / det
        yx = c0 * dx + c3 * dy + c4 * dz
        yy = c3 * dx + c1 * dy + c5 * dz
        yz = c4 * dx + c5 * dy + c2 * dz
        at = lam
        g = dx * yx + dy * yy + dz * yz
        w = lam * (1 - lam)
        if w * g > 1.0:
            return False, 0.0, 0.0, 0.0
        # x(l) = c1 + (1 - l) P1 y = c2 - l P2 y minimises l q1 + (1 - l) q2; once it lies in both, done
        vx = a0 * yx + a3 * yy + a4 * yz
        vy = a3 * yx + a1 * yy + a5 * yz
        vz = a4 * yx + a5 * yy + a2 * yz
        wx = q0 * yx + q3 * yy + q4 * yz
        wy = q3 * yx + q1 * yy + q5 * yz
        wz = q4 * yx + q5 * yy + q2 * yz
        y1 = yx * vx + yy * vy + yz * vz  # y^T P1 y
        g1 = -(yx * wx + yy * wy + yz * wz)  # -y^T (P2 - P1) y
        s = 1 - lam
        if s * s * y1 <= 1.0 and lam * lam * (y1 - g1) <= 1.0:
            return True, centre[0] + s * vx, centre[1] + s * vy, centre[2] + s * vz
        zx = c0 * wx + c3 * wy + c4 * wz
        zy = c3 * wx + c1 * wy + c5 * wz
        zz = c4 * wx + c5 * wy + c2 * wz
        g2 = 2 * (wx * zx + wy * zy + wz * zz)
        f1 = (1 - 2 * lam) * g + w * g1
        f2 = -2 * g + 2 * (1 - 2 * lam) * g1 + w * g2
        if f1 > 0:
            lo = lam
        else:
            hi = lam
        nxt = lam - f1 / f2 if f2 < 0 else -1.0
        if not (lo < nxt < hi):
            nxt = 0.5 * (lo + hi)
        if abs(nxt - lam) <= 1e-13 or hi - lo <= 1e-13:
            break
        lam = nxt
    s = 1 - at
    return (True, centre[0] + s * (a0 * yx + a3 * yy + a4 * yz), centre[1] + s * (a3 * yx + a1 * yy + a5 * yz),
            centre[2] + s * (a4 * yx + a5 * yy + a2 * yz))
