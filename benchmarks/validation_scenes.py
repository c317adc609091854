"""Validation scenes for the codec's design choices: generated here, never the shared evaluation scenes.

``capture_like(n, sh_degree, seed)`` imitates a trained capture: many small flat splats in layers on textured
surfaces (a bumpy ground, boxes, spheres, a cylinder), a spread of opacities (most faint, some opaque, a few
exactly 1), a few large faint background splats on a far sphere, floaters, and SH bands whose norms spread
like a real capture's. Its aggregate statistics (log-scales relative to the scene's extent, the opacity
quantiles, the median SH band norms and the neighbour spacing relative to splat size) were set from one
measurement of those aggregates over the shared scenes (docs/COMPRESSION.md, "Validation scenes"); nothing
else of those scenes is used. The scene's absolute scale is random, to exercise scale-free choices.

``validation_set()`` is the list every design experiment and the regression benchmark use.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from splatfield import Splats
from splatfield.example import example_scene
from splatfield.sh import C0, num_sh_coeffs

# Medians of the per-band SH norms (bands 1, 2, 3; all channels) and the median splat size relative to the
# scene diagonal (exp(-5.5) ~ 1/245) from the aggregate measurement described above.
SH_BAND_MEDIANS = (0.13, 0.23, 0.27)
LOG_SIZE_REL = -5.5


def _value_noise(pts: np.ndarray, rng: np.random.Generator, octaves: int = 4, base: float = 2.0) -> np.ndarray:
    """(N, 3) points in [0, 1]^3 -> (N, 3) smooth noise in about [-1, 1] (trilinear value noise, summed)."""
    out = np.zeros((len(pts), 3))
    amp = 1.0
    for o in range(octaves):
        res = int(base * 2 ** o) + 1
        grid = rng.uniform(-1, 1, (res + 1, res + 1, res + 1, 3))
        x = np.clip(pts, 0, 1) * res
        i = np.minimum(x.astype(int), res - 1)
        f = x - i
        acc = np.zeros_like(out)
        for dx in (0, 1):
            for dy in (0, 1):
                for dz in (0, 1):
                    w = (np.where(dx, f[:, 0], 1 - f[:, 0]) * np.where(dy, f[:, 1], 1 - f[:, 1])
                         * np.where(dz, f[:, 2], 1 - f[:, 2]))
                    acc += w[:, None] * grid[i[:, 0] + dx, i[:, 1] + dy, i[:, 2] + dz]
        out += amp * acc
        amp *= 0.5
    return out / 1.875


def _frame_from_normal(normal: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(N, 3, 3) rotations whose third column is ``normal`` and first a random tangent."""
    n = normal / np.linalg.norm(normal, axis=1, keepdims=True)
    helper = rng.normal(size=n.shape)
    t = helper - (helper * n).sum(1, keepdims=True) * n
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    b = np.cross(n, t)
    return np.stack([t, b, n], -1)


def _rotmat_to_quat(r: np.ndarray) -> np.ndarray:
    from splatfield.geometry import rotmat_to_quat

    return rotmat_to_quat(torch.from_numpy(r)).numpy()


def _surfaces(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(n, 3) points on a unit-diagonal-ish set of surfaces and their normals."""
    kinds = rng.choice(5, n, p=[0.35, 0.25, 0.2, 0.1, 0.1])
    pts = np.zeros((n, 3))
    nor = np.zeros((n, 3))
    # ground (y down is "down" in this frame: the ground lies at y = +0.2) with bumps
    g = kinds == 0
    u, v = rng.uniform(-0.5, 0.5, (2, g.sum()))
    h = 0.03 * np.sin(9 * u) * np.cos(7 * v)
    pts[g] = np.stack([u, 0.2 + h, v], 1)
    nor[g] = np.stack([-0.27 * np.cos(9 * u) * np.cos(7 * v), -np.ones_like(u),
                       0.21 * np.sin(9 * u) * np.sin(7 * v)], 1)
    # two boxes
    b = kinds == 1
    centre = np.where(rng.random(b.sum())[:, None] < 0.5, [[-0.2, 0.05, 0.1]], [[0.18, 0.0, -0.15]])
    half = np.array([0.12, 0.15, 0.1])
    face = rng.integers(0, 6, b.sum())
    axis, sign = face // 2, np.where(face % 2, 1.0, -1.0)
    local = rng.uniform(-1, 1, (b.sum(), 3))
    local[np.arange(b.sum()), axis] = sign
    pts[b] = centre + local * half
    nb = np.zeros((b.sum(), 3))
    nb[np.arange(b.sum()), axis] = sign
    nor[b] = nb
    # spheres
    s = kinds == 2
    d = rng.normal(size=(s.sum(), 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    which = rng.integers(0, 3, s.sum())
    centres = np.array([[0.0, -0.1, 0.25], [0.3, 0.1, 0.25], [-0.3, 0.08, -0.25]])[which]
    radii = np.array([0.1, 0.08, 0.12])[which]
    pts[s] = centres + radii[:, None] * d
    nor[s] = d
    # cylinder (a post)
    c = kinds == 3
    phi = rng.uniform(0, 2 * math.pi, c.sum())
    y = rng.uniform(-0.35, 0.2, c.sum())
    pts[c] = np.stack([0.04 * np.cos(phi) - 0.05, y, 0.04 * np.sin(phi) - 0.3], 1)
    nor[c] = np.stack([np.cos(phi), np.zeros_like(phi), np.sin(phi)], 1)
    # thin fronds / foliage: small randomly oriented patches in a blob
    f = kinds == 4
    pts[f] = np.array([0.35, -0.15, -0.3]) + rng.normal(size=(f.sum(), 3)) * 0.07
    nor[f] = rng.normal(size=(f.sum(), 3))
    return pts, nor


def capture_like(n: int = 30000, sh_degree: int = 3, seed: int = 0, sh_strength: float = 1.0,
                 with_parts: bool = False) -> Splats:
    """A synthetic scene with the statistics of a trained capture (see the module docstring).

    ``with_parts`` adds an int64 extras column ``part``: 0 surface, 1 far background, 2 floater (the ground
    truth of floater removal); the splats themselves are the same either way.
    """
    rng = np.random.default_rng(seed)
    scale = float(np.exp(rng.uniform(math.log(0.3), math.log(30))))  # absolute size: arbitrary
    n_bg = max(n // 200, 8)
    n_float = n // 100
    n_surf = n - n_bg - n_float
    pts, nor = _surfaces(n_surf, rng)
    rot = _frame_from_normal(nor, rng)
    # sizes: log-normal about the scene diagonal times exp(LOG_SIZE_REL), flat along the normal
    size = LOG_SIZE_REL + 0.6 + rng.normal(0, 0.6, n_surf)  # + log of the unit scene's diagonal (~1.8)
    ls = np.stack([size + rng.normal(0.3, 0.3, n_surf), size - rng.normal(0.3, 0.3, n_surf),
                   size - rng.exponential(2.5, n_surf) - 0.5], 1)
    thin = rng.random(n_surf) < 0.1  # some splats degenerate to (almost) flat discs, as optimisers leave them
    ls[thin, 2] = size[thin] - rng.uniform(8, 18, thin.sum())
    # layers: splats sit slightly in front of / behind the surface
    pts = pts + nor / np.linalg.norm(nor, axis=1, keepdims=True) * rng.normal(0, 1, (n_surf, 1)) \
        * np.exp(size)[:, None] * 0.5
    tex = _value_noise((pts + 0.6) / 1.2, rng, octaves=5, base=3.0)
    palette = rng.uniform(0.1, 0.9, (4, 3))
    mix = np.clip(0.5 + 0.5 * tex, 0, 1)
    rgb = palette[0] * (1 - mix[:, :1]) + palette[1] * mix[:, :1]
    rgb = rgb * (0.7 + 0.6 * mix[:, 1:2]) + 0.15 * (tex[:, 2:3] > 0.4) * (palette[2] - rgb)
    rgb += rng.normal(0, 0.06, rgb.shape)  # per-splat noise, as fitting leaves it
    # opacity: most faint, a tail of opaque ones, ~1.5% exactly 1
    o = np.where(rng.random(n_surf) < 0.6, rng.normal(-2.2, 1.2, n_surf), rng.normal(1.5, 1.5, n_surf))
    o[rng.random(n_surf) < 0.015] = np.inf
    # background: large faint splats on a far sphere
    d = rng.normal(size=(n_bg, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    bg_pts = d * 4.0
    bg_rot = _frame_from_normal(d, rng)
    bg_ls = np.stack([np.full(n_bg, -1.2), np.full(n_bg, -1.5), np.full(n_bg, -3.0)], 1) + rng.normal(0, 0.3,
                                                                                                     (n_bg, 3))
    bg_rgb = np.clip(0.55 + 0.25 * _value_noise((d + 1) / 2, rng, 2), 0, 1)
    bg_o = rng.normal(-1.0, 0.8, n_bg)
    # floaters
    f_pts = rng.uniform(-0.6, 0.6, (n_float, 3))
    f_rot = _frame_from_normal(rng.normal(size=(n_float, 3)), rng)
    f_ls = LOG_SIZE_REL + rng.normal(0, 0.8, (n_float, 3))
    f_rgb = rng.uniform(0, 1, (n_float, 3))
    f_o = rng.normal(-3.0, 1.0, n_float)

    means = np.concatenate([pts, bg_pts, f_pts]) * scale
    quats = _rotmat_to_quat(np.concatenate([rot, bg_rot, f_rot]))
    log_scales = np.concatenate([ls, bg_ls, f_ls]) + math.log(scale)
    opac = np.concatenate([o, bg_o, f_o])
    colors = np.concatenate([rgb, bg_rgb, f_rgb])
    k = num_sh_coeffs(sh_degree)
    sh = np.zeros((n, k, 3))
    sh[:, 0] = (colors - 0.5) / C0
    for b in range(1, sh_degree + 1):
        width = 2 * b + 1
        norm = SH_BAND_MEDIANS[b - 1] * sh_strength * np.exp(rng.normal(0, 0.6, n))
        norm[rng.random(n) < 0.1] = 0.0  # some splats never learnt view dependence
        coherent = rng.random(n) < 0.5  # specular-like: the same in all channels
        c = rng.normal(size=(n, width, 3))
        c[coherent] = c[coherent][:, :, :1]
        c /= np.linalg.norm(c.reshape(n, -1), axis=1)[:, None, None] + 1e-12
        sh[:, b * b:(b + 1) ** 2] = c * norm[:, None, None]
    perm = rng.permutation(n)  # trained files come in no particular order
    q = quats * rng.uniform(0.5, 2.0, (n, 1))  # and with unnormalised quaternions
    out = Splats.from_numpy(means=means[perm], quats=q[perm] * np.where(rng.random((n, 1)) < 0.5, -1, 1),
                            log_scales=log_scales[perm], opacity_logits=opac[perm], sh=sh[perm])
    if with_parts:
        parts = np.concatenate([np.zeros(n_surf), np.ones(n_bg), np.full(n_float, 2)]).astype(np.int64)
        out = out.with_extras(part=torch.from_numpy(parts[perm]))
    return out


def tile_like(n: int = 12000, seed: int = 0, keep: float = 0.3) -> Splats:
    """A level-of-detail tile: a capture-like scene thinned to ``keep`` of its splats, the rest grown to cover
    the same surfaces (the two larger axes by keep^-1/2, opacities raised towards 1), with SH degree 3 whose
    bands 1-3 are all zero (as the LoD tiles people ship store them)."""
    full = capture_like(int(n / keep), 3, seed=seed)
    rng = np.random.default_rng(seed + 1000)
    rows = torch.from_numpy(np.sort(rng.choice(len(full), n, replace=False)))
    s = full[rows]
    grow = torch.tensor([-0.5 * math.log(keep)] * 2 + [0.0], dtype=s.log_scales.dtype)
    alpha = 1 - (1 - s.opacities) ** 2  # two layers' worth of coverage
    sh = s.sh.clone()
    sh[:, 1:] = 0
    return Splats(means=s.means, quats=s.quats, log_scales=s.log_scales + grow,
                  opacity_logits=torch.logit(alpha.clamp(1e-6, 1 - 1e-6)), sh=sh)


def merged_tile(n: int = 18000, seed: int = 8, keep: float = 0.3) -> Splats:
    """A level-of-detail tile made as LoD pipelines make them: a capture-like SH-3 scene of n / keep splats
    decimated to n by splatfield's own merging (``lod.decimate``), bands 1-3 then zeroed."""
    return as_tile(capture_like(int(round(n / keep)), 3, seed=seed), keep)


def as_tile(s: Splats, keep: float = 0.3) -> Splats:
    """Any scene (e.g. one fitted from photos) made a level-of-detail tile as ``merged_tile`` makes one: merged
    to ``keep`` of its splats by ``lod.decimate``, bands 1-3 zeroed."""
    from splatfield.lod import decimate

    s = decimate(s, max(int(round(keep * len(s))), 1))
    sh = s.sh.clone()
    sh[:, 1:] = 0
    return Splats(means=s.means, quats=s.quats, log_scales=s.log_scales, opacity_logits=s.opacity_logits, sh=sh)


def _untied(s: Splats) -> Splats:
    """The scene with its centres moved by ~1e-6 of its size: the example's floor is a perfect grid whose
    splats tie exactly in depth from symmetric views, so that any reordering (Morton order) changes its
    renders at ~47 dB; captured scenes have no exact ties."""
    g = torch.Generator().manual_seed(1)
    return Splats(means=s.means + torch.randn(s.means.shape, generator=g) * 1e-6 * float(s.means.abs().max()),
                  quats=s.quats, log_scales=s.log_scales, opacity_logits=s.opacity_logits, sh=s.sh)


def validation_set(small: bool = False) -> dict[str, Splats]:
    """The named validation scenes (``small``: fewer splats, for quick experiments)."""
    n = 12000 if small else 40000
    scenes = {
        "capture_sh0_s1": capture_like(n, 0, seed=1),
        "capture_sh3_s2": capture_like(n, 3, seed=2),
        "capture_sh3_s3_small": capture_like(n // 4, 3, seed=3),
        "capture_sh1_s4": capture_like(n // 2, 1, seed=4, sh_strength=0.5),
        "example_sh0_s5": _untied(example_scene(0, seed=5)),
        "example_sh3_s6": _untied(example_scene(3, seed=6)),
    }
    if small:  # a random subset: the example scenes are stored object by object
        g = torch.Generator().manual_seed(0)
        scenes = {k: v[torch.randperm(len(v), generator=g)[:n]] if len(v) > n else v for k, v in scenes.items()}
    return scenes

