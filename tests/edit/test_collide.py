"""Tests of splatfield.edit.collide on constructions whose answer is known: analytic where the geometry gives
it, else the reference margin of _collide_cases (a brute-force search over directions of the exact supports,
without hulls or LPs). The bar of issue 11 is a margin within 5% of the scene's size; these assert 0.1%."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch
from _collide_cases import (
    FACING,
    ball_shell,
    box_shell,
    extent_size,
    moved,
    plate,
    reference_margin,
)
from scipy.optimize import minimize

from splatfield import Splats
from splatfield.edit import Collision, collide
from splatfield.errors import SplatValidationError
from splatfield.example import random_splats

K, SIGMA, THICK = 2.0, 0.03, 0.003  # the constructions' defaults (_collide_cases)
PRECISION = 1e-3  # of the scene's size


@pytest.fixture(scope="module")
def box() -> Splats:
    return box_shell()


BOX_WIDTH = 2 * (1 + K * SIGMA)  # exact: the side faces' edge splats reach k sigma beyond the cube, in-plane


@pytest.mark.parametrize(("gap", "verdict"), [(0.3, "disjoint"), (0.0, "touching"), (-0.2, "overlapping")])
def test_box_and_its_translated_copy(box, gap, verdict):
    """Translated along x by its width + gap: the facing faces are flat squares, so the margin is the gap
    (distance when positive, penetration depth when negative: the overlap along x is the smallest)."""
    r = collide(box, moved(box, [BOX_WIDTH + gap, 0, 0]))
    assert r.verdict == verdict
    assert abs(r.margin - gap) <= PRECISION * extent_size(box)
    assert r.margin <= r.margin_bound + 1e-12 and r.margin_bound - r.margin < 0.1 * K * SIGMA
    np.testing.assert_allclose(r.direction, [1, 0, 0], atol=1e-3)
    if gap > 0:
        assert not r.intersect and r.contacts == 0 and r.contact_box is None
        assert not r.contact_mask_a.any() and not r.contact_mask_b.any()
    if gap < 0:
        assert r.intersect and r.contacts > 0
        # contacts only where the copies overlap: x in [1 + k sigma - 0.2, 1 + k sigma]
        lo, hi = r.contact_box
        assert 1 + K * SIGMA + gap - 1e-9 <= lo[0] <= hi[0] <= 1 + K * SIGMA + 1e-9
        touching_a = box.means[r.contact_mask_a]
        assert len(touching_a) == r.contacts_a > 0
        assert float(touching_a[:, 0].min()) >= 1 + gap - K * SIGMA - 1e-6


def test_margin_is_symmetric(box):
    b = moved(box, [BOX_WIDTH + 0.1, 0.3, 0.2])
    ab, ba = collide(box, b), collide(b, box)
    assert ab.margin == pytest.approx(ba.margin, abs=1e-9)
    np.testing.assert_allclose(ab.direction, -ba.direction, atol=1e-6)


def test_moving_b_by_minus_margin_along_direction_touches():
    a = random_splats(800, seed=3, log_scale_range=(-4.5, -3.0))
    for offset in ([2.6, 0.4, -0.3], [1.2, 0.9, 0.5]):  # disjoint, then overlapping
        b = moved(a, offset)
        r = collide(a, b)
        touched = collide(a, moved(b, -r.margin * r.direction))
        assert abs(touched.margin) <= 1e-4 * r.size, (r.margin, touched.margin)


@pytest.mark.parametrize("seed", [0, 1])
def test_generic_scene_translated_diagonally_matches_reference(seed):
    a = random_splats(1000, seed=seed, log_scale_range=(-4.5, -2.5))
    u = np.array([1.0, 0.5, -0.3])
    u /= np.linalg.norm(u)
    size = extent_size(a)
    verdicts = set()
    for length in (0.5 * size, 1.35 * size, 1.8 * size):  # the cube's width along u is about 1.4 sizes
        b = moved(a, length * u)
        r = collide(a, b)
        expected = reference_margin(a, b, n_dirs=3000, starts=3)
        assert abs(r.margin - expected) <= PRECISION * size, (length, r.margin, expected)
        verdict = "disjoint" if expected > r.tolerance else "touching" if expected >= -r.tolerance else "overlapping"
        assert r.verdict == verdict
        verdicts.add(verdict)
    assert verdicts == {"disjoint", "overlapping"}


def test_crossing_thin_plates():
    """Plates in z = 0 and x = 0 cross along the y axis: the shortest separating move is along x (or z) by
    half a plate plus both extents: 1 + k sigma + k thickness. They touch along the crossing line."""
    a, b = plate(), plate(rotation=FACING["x"])
    r = collide(a, b)
    assert r.verdict == "overlapping" and r.intersect
    assert r.margin == pytest.approx(-(1 + K * SIGMA + K * THICK), abs=PRECISION * 2)
    lo, hi = r.contact_box
    assert np.all(np.abs([lo[0], hi[0], lo[2], hi[2]]) <= K * SIGMA + 1e-9)
    assert lo[1] <= -0.9 and hi[1] >= 0.9  # the whole crossing line
    # the splats of a in contact lie along the line x = 0
    assert float(a.means[r.contact_mask_a][:, 0].abs().max()) <= 2 * K * SIGMA


def test_tilted_crossing_plates_match_reference():
    tilt = math.radians(40)
    rot = torch.tensor([[math.cos(tilt), 0, math.sin(tilt)], [0, 1, 0], [-math.sin(tilt), 0, math.cos(tilt)]])
    a, b = plate(), plate(rotation=rot.numpy() @ FACING["x"], centre=(0.2, 0.1, 0.0))
    r = collide(a, b)
    assert r.verdict == "overlapping" and r.contacts > 0
    assert r.margin == pytest.approx(reference_margin(a, b), abs=PRECISION * 2)


def test_plates_apart_in_a_t():
    """A plate standing in x = 0 with its lower edge 0.2 above a plate in z = 0: the gap between the
    k-sigma extents is 0.2 - k sigma (the standing plate's edge, in-plane) - k thickness."""
    a, b = plate(), plate(rotation=FACING["x"], centre=(0, 0, 1.2))
    r = collide(a, b)
    assert r.verdict == "disjoint" and not r.intersect
    assert r.margin == pytest.approx(0.2 - K * SIGMA - K * THICK, abs=PRECISION * 2)
    np.testing.assert_allclose(r.direction, [0, 0, 1], atol=1e-3)


def test_exactly_flat_coplanar_plates():
    """Zero thickness (log-scale -inf): every point of both sides lies in one plane. Overlapping in that
    plane they have no volume in common, so the shortest separating move (along the normal) is 0: touching,
    with Gaussians in contact."""
    a = plate(thickness=0)
    b = moved(a, [2 + 2 * K * SIGMA + 0.1, 0, 0])
    r = collide(a, b)
    assert r.verdict == "disjoint" and r.margin == pytest.approx(0.1, abs=1e-6)
    over = collide(a, moved(a, [1.0, 0.0, 0.0]))
    assert over.verdict == "touching" and abs(over.margin) <= 1e-6 and over.contacts > 0


def test_ball_inside_a_shell_overlaps_by_hull_only():
    outer, inner = ball_shell(1500, 1.0), ball_shell(600, 0.4)
    r = collide(outer, inner)
    assert r.verdict == "hulls-overlap" and not r.intersect and r.contacts == 0
    # the inner ball must leave through the shell: about 1 + 0.4 + both extents
    assert r.margin == pytest.approx(reference_margin(outer, inner), abs=PRECISION * 2.12)
    assert r.margin == pytest.approx(-(1.4 + 2 * K * SIGMA), abs=0.01)


@pytest.mark.parametrize("gap", [0.2, -0.3])
def test_convex_shell_with_every_splat_on_its_hull(gap):
    """A dense sphere of splats: all of them reach the hull, too many to sample (the support-point path)."""
    a = ball_shell(9000, 1.0, 0.01)
    b = moved(a, [2 * (1 + K * 0.01) + gap, 0, 0])
    r = collide(a, b)
    assert r.verdict == ("disjoint" if gap > 0 else "overlapping")
    assert len(r.hull_a) <= 4096
    assert r.margin == pytest.approx(reference_margin(a, b, n_dirs=2000, starts=2), abs=PRECISION * 2.04)
    assert r.margin == pytest.approx(gap, abs=0.002)  # two balls: the gap between the spheres


def _single(centre, sigma, opacity_logit=4.0) -> Splats:
    return Splats.from_numpy(means=np.array([centre], float), quats=np.array([[1.0, 0, 0, 0]]),
                             log_scales=np.full((1, 3), math.log(sigma)), opacity_logits=np.array([opacity_logit]),
                             sh=np.zeros((1, 1, 3)))


@pytest.mark.parametrize("k", [1.0, 2.0, 3.0])
def test_two_balls_margin_scales_with_k(k):
    a, b = _single([0, 0, 0], 0.1), _single([1.0, 0.2, 0.0], 0.05)
    r = collide(a, b, k=k)
    assert r.margin == pytest.approx(math.hypot(1.0, 0.2) - k * 0.15, abs=1e-6)
    assert r.k == k


def test_two_balls_touch_exactly_at_the_sum_of_radii():
    a = _single([0, 0, 0], 0.1)
    assert collide(a, _single([0.3 - 1e-6, 0, 0], 0.05)).intersect  # k = 2: radii 0.2 + 0.1
    assert not collide(a, _single([0.3 + 1e-6, 0, 0], 0.05)).intersect


def test_min_opacity_ignores_a_faint_floater(box):
    gap = 0.3
    b = moved(box, [BOX_WIDTH + gap, 0, 0])
    floater = _single([1 + K * SIGMA + gap / 2, 0, 0], 0.05, opacity_logit=math.log(0.05 / 0.95))
    a = Splats.concat([box, floater])
    assert collide(a, b).margin == pytest.approx(gap, abs=1e-6)  # opacity 0.05 <= 0.1: ignored
    counted = collide(a, b, min_opacity=0.01)
    assert counted.margin == pytest.approx(gap / 2 - K * 0.05, abs=1e-6)


def test_selection_masks_index_the_selection(box):
    face = box[box.means[:, 0] > 0.99]  # a selection: the +x face of the box, and the edges on it
    b = moved(box, [BOX_WIDTH - 0.1, 0, 0])
    r = collide(face, b)
    assert r.contact_mask_a.shape == (len(face),) and r.contact_mask_b.shape == (len(b),)
    assert r.contacts_a > 0 and r.margin == pytest.approx(-0.1, abs=1e-6)


def _primal_touch_scale(c1, s1, c2, s2) -> float:
    """min over x of max(q1(x), q2(x)) by SLSQP (q: squared Mahalanobis distance): the ellipsoids
    intersect iff this is <= 1. A different method from the library's dual search over lambda."""
    i1, i2 = np.linalg.inv(s1), np.linalg.inv(s2)

    def obj(v):
        return v[3]

    cons = [{"type": "ineq", "fun": lambda v: v[3] - (v[:3] - c1) @ i1 @ (v[:3] - c1)},
            {"type": "ineq", "fun": lambda v: v[3] - (v[:3] - c2) @ i2 @ (v[:3] - c2)}]
    x0 = (c1 + c2) / 2
    start = np.r_[x0, max((x0 - c1) @ i1 @ (x0 - c1), (x0 - c2) @ i2 @ (x0 - c2))]
    return float(minimize(obj, start, method="SLSQP", constraints=cons, options={"ftol": 1e-12,
                                                                               "maxiter": 200}).fun)


def test_contact_pairs_match_an_independent_test():
    a = random_splats(40, seed=5, log_scale_range=(-2.5, -1.2), opacity_logit_range=(1.0, 3.0))
    b = moved(random_splats(40, seed=6, log_scale_range=(-2.5, -1.2), opacity_logit_range=(1.0, 3.0)),
              [0.9, 0.0, 0.0])
    r = collide(a, b)
    sa, sb = a.to(dtype=torch.float64), b.to(dtype=torch.float64)
    cov_a, cov_b = (sa.covariances * K * K).numpy(), (sb.covariances * K * K).numpy()
    ma, mb = sa.means.numpy(), sb.means.numpy()
    ra, rb = K * sa.scales.amax(1).numpy(), K * sb.scales.amax(1).numpy()
    pairs, ambiguous = 0, 0
    touched_a, touched_b = np.zeros(len(a), bool), np.zeros(len(b), bool)
    for i in range(len(a)):
        for j in range(len(b)):
            if np.linalg.norm(ma[i] - mb[j]) > ra[i] + rb[j]:
                continue
            t = _primal_touch_scale(ma[i], cov_a[i], mb[j], cov_b[j])
            if abs(t - 1) < 1e-4:
                ambiguous += 1
            elif t < 1:
                pairs += 1
                touched_a[i] = touched_b[j] = True
    assert pairs > 20 and ambiguous == 0
    assert r.contacts == pairs
    np.testing.assert_array_equal(r.contact_mask_a.numpy(), touched_a)
    np.testing.assert_array_equal(r.contact_mask_b.numpy(), touched_b)


def test_summary_is_json(box):
    r = collide(box, moved(box, [BOX_WIDTH - 0.2, 0, 0]))
    assert isinstance(r, Collision)
    d = json.loads(json.dumps(r.to_dict()))
    assert d["intersect"] is True and d["verdict"] == "overlapping" and d["contacts"] == r.contacts
    assert d["contacts_a"] == r.contacts_a and len(d["contact_box"]["min"]) == 3
    assert d["margin"] == pytest.approx(-0.2, abs=1e-6) and d["significant_a"] == len(box)


def test_bad_arguments(box):
    for kwargs in ({"k": 0}, {"k": math.nan}, {"min_opacity": 1.0}, {"min_opacity": -0.1}, {"tolerance": -1.0}):
        with pytest.raises(ValueError):
            collide(box, box, **kwargs)
    with pytest.raises(ValueError, match="b has no splat with opacity above"):
        collide(box, box.replace(opacity_logits=torch.full((len(box),), -5.0)))


def test_non_finite_significant_splats_raise(box):
    means = box.means.clone()
    means[3, 1] = math.nan
    with pytest.raises(SplatValidationError, match="a has 1 significant splats with non-finite"):
        collide(box.replace(means=means), box)
