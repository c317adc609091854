"""Constructions with known collision answers, and an independent reference margin (shared by
tests/edit/test_collide.py and benchmarks/bench_collide.py).

The reference never builds a hull nor solves an LP (it shares only the library's lattice of directions): it
maximises the exact gap along unit directions, ``g(d) = min_{y in B} d.y - max_{x in A} d.x``, with each
side's support ``max_i (mu_i . d + k sqrt(d^T Sigma_i d))`` (Sigma from ``Splats.covariances``), by brute
force over a dense Fibonacci set of directions followed by Nelder-Mead from the best ones. That maximum is
the margin by definition.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from scipy.optimize import minimize

from splatfield import Splats
from splatfield.edit.collide import fibonacci_sphere
from splatfield.geometry import rotmat_to_quat

OPAQUE = 4.0  # opacity logit of the constructed splats (opacity 0.98)

# Rotations whose columns are (in-plane u, in-plane v, normal): a plate facing z, x or y.
FACING = {
    "z": np.eye(3),
    "x": np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]]),  # columns y, z, x
    "y": np.array([[0.0, 1, 0], [0, 0, 1], [1, 0, 0]]),  # columns z, x, y
}


def plate(n_side: int = 21, half: float = 1.0, sigma: float = 0.03, thickness: float = 0.003,
          rotation: np.ndarray = FACING["z"], centre=(0.0, 0.0, 0.0)) -> Splats:
    """A square plate of n_side^2 flat splats on a grid over [-half, half]^2 (edges included), in-plane
    scale ``sigma`` along the plate's own axes and ``thickness`` along its normal (0: exactly flat), rotated
    so that its (u, v, normal) axes are the columns of ``rotation``, centred at ``centre``."""
    u, v = np.meshgrid(np.linspace(-half, half, n_side), np.linspace(-half, half, n_side), indexing="ij")
    local = np.stack([u.ravel(), v.ravel(), np.zeros(u.size)], 1)
    n = len(local)
    rot = torch.from_numpy(np.repeat(rotation[None], n, 0))
    log_thick = -math.inf if thickness == 0 else math.log(thickness)
    return Splats.from_numpy(
        means=local @ rotation.T + np.asarray(centre), quats=rotmat_to_quat(rot).numpy(),
        log_scales=np.tile([math.log(sigma), math.log(sigma), log_thick], (n, 1)),
        opacity_logits=np.full(n, OPAQUE), sh=np.zeros((n, 1, 3)))


def box_shell(n_side: int = 15, half: float = 1.0, sigma: float = 0.03, thickness: float = 0.003) -> Splats:
    """The surface of the cube [-half, half]^3 as six plates. Its k-sigma width along each axis is exactly
    2 (half + k sigma): the edge splats of the four side faces reach k sigma beyond, in-plane."""
    faces = []
    for axis, normal in enumerate("xyz"):
        for sign in (-1.0, 1.0):
            centre = np.zeros(3)
            centre[axis] = sign * half
            faces.append(plate(n_side, half, sigma, thickness, FACING[normal], centre))
    return Splats.concat(faces)


def ball_shell(n: int = 1500, radius: float = 1.0, sigma: float = 0.03, centre=(0.0, 0.0, 0.0)) -> Splats:
    """n isotropic splats on a sphere (a Fibonacci lattice)."""
    pts = fibonacci_sphere(n) * radius + np.asarray(centre)
    return Splats.from_numpy(means=pts, quats=np.tile([1.0, 0, 0, 0], (n, 1)),
                             log_scales=np.full((n, 3), math.log(sigma)), opacity_logits=np.full(n, OPAQUE),
                             sh=np.zeros((n, 1, 3)))


def moved(s: Splats, offset) -> Splats:
    return s.replace(means=s.means + torch.as_tensor(offset, dtype=s.dtype))


def _support(s: Splats, k: float, min_opacity: float):
    keep = s.opacities > min_opacity
    s = s[keep].to(dtype=torch.float64)
    centres = s.means.numpy()
    cov = s.covariances.numpy().reshape(-1, 9)

    def h(dirs: np.ndarray) -> np.ndarray:
        quad = (dirs[:, :, None] * dirs[:, None, :]).reshape(-1, 9)
        out = np.full(len(dirs), -np.inf)
        for start in range(0, len(centres), 4096):
            block = slice(start, start + 4096)
            vals = dirs @ centres[block].T + k * np.sqrt(np.maximum(quad @ cov[block].T, 0))
            out = np.maximum(out, vals.max(1))
        return out

    return h


def reference_margin(a: Splats, b: Splats, k: float = 2.0, min_opacity: float = 0.1,
                     n_dirs: int = 6000, starts: int = 4) -> float:
    """The margin by its definition (see the module docstring)."""
    ha, hb = _support(a, k, min_opacity), _support(b, k, min_opacity)

    def gap(dirs: np.ndarray) -> np.ndarray:
        return -hb(-dirs) - ha(dirs)

    dirs = fibonacci_sphere(n_dirs)
    values = gap(dirs)
    best = float(values.max())
    for d in dirs[np.argsort(-values)[:starts]]:
        x0 = np.array([math.asin(np.clip(d[2], -1, 1)), math.atan2(d[1], d[0])])

        def negative(x: np.ndarray) -> float:
            u = np.array([[math.cos(x[0]) * math.cos(x[1]), math.cos(x[0]) * math.sin(x[1]), math.sin(x[0])]])
            return -float(gap(u)[0])

        res = minimize(negative, x0, method="Nelder-Mead", options={"xatol": 1e-10, "fatol": 1e-13,
                                                                      "maxfev": 2000})
        best = max(best, -float(res.fun))
    return best


def extent_size(s: Splats, k: float = 2.0, min_opacity: float = 0.1) -> float:
    """The largest side of the bounding box of the significant k-sigma ellipsoids: "the scene's size"."""
    s = s[s.opacities > min_opacity].to(dtype=torch.float64)
    half = k * torch.sqrt(torch.diagonal(s.covariances, dim1=1, dim2=2))
    return float(((s.means + half).amax(0) - (s.means - half).amin(0)).max())


def touching_length(s: Splats, u: np.ndarray, k: float = 2.0, min_opacity: float = 0.1, n_dirs: int = 6000) -> float:
    """The length L for which ``s`` and ``s`` moved by L u (unit) just touch: with w(d) = h(d) + h(-d) the
    width of s's hull along d, the margin of the pair is max_d (L d.u - w(d)), zero at
    L = min over d.u > 0 of w(d) / (d.u); brute force over directions, then Nelder-Mead."""
    h = _support(s, k, min_opacity)

    def ratio(dirs: np.ndarray) -> np.ndarray:
        along = dirs @ u
        return np.where(along > 1e-3, (h(dirs) + h(-dirs)) / np.maximum(along, 1e-3), np.inf)

    dirs = fibonacci_sphere(n_dirs)
    d = dirs[int(np.argmin(ratio(dirs)))]

    def at(x: np.ndarray) -> float:
        v = np.array([[math.cos(x[0]) * math.cos(x[1]), math.cos(x[0]) * math.sin(x[1]), math.sin(x[0])]])
        return float(ratio(v)[0])

    res = minimize(at, [math.asin(np.clip(d[2], -1, 1)), math.atan2(d[1], d[0])], method="Nelder-Mead",
                   options={"xatol": 1e-10, "fatol": 1e-13, "maxfev": 2000})
    return float(res.fun)
