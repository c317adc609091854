"""Generated scenes: random Gaussians for tests and training, and the procedural demo scene."""

from __future__ import annotations

import math

import torch

from .sh import num_sh_coeffs, rgb_to_sh
from .splats import Splats


def random_quats(n: int, generator: torch.Generator | None = None) -> torch.Tensor:
    """(n, 4) unit quaternions uniformly distributed over SO(3) (normalised 4-d Gaussians)."""
    q = torch.randn(n, 4, generator=generator)
    return torch.nn.functional.normalize(q, dim=-1)


def random_splats(
    n: int,
    sh_degree: int = 0,
    seed: int = 0,
    extent: float = 1.0,
    log_scale_range: tuple[float, float] = (-4.0, -1.5),
    opacity_logit_range: tuple[float, float] = (-2.0, 4.0),
    higher_sh_std: float = 0.1,
) -> Splats:
    """``n`` random Gaussians in the cube [-extent, extent]^3 (deterministic for a seed)."""
    g = torch.Generator().manual_seed(seed)
    k = num_sh_coeffs(sh_degree)
    lo, hi = log_scale_range
    olo, ohi = opacity_logit_range
    sh = torch.randn(n, k, 3, generator=g) * higher_sh_std
    sh[:, 0] = torch.randn(n, 3, generator=g)
    return Splats(
        means=(torch.rand(n, 3, generator=g) * 2 - 1) * extent,
        quats=random_quats(n, g) * (0.5 + torch.rand(n, 1, generator=g)),
        log_scales=lo + (hi - lo) * torch.rand(n, 3, generator=g) + math.log(extent),
        opacity_logits=olo + (ohi - olo) * torch.rand(n, generator=g),
        sh=sh,
    )


def example_scene(sh_degree: int = 3, seed: int = 0) -> Splats:
    """A colourful procedural scene (about 40k splats): a striped torus knot over a checkered floor,
    ringed by glossy spheres whose view-dependent colour shows the higher SH bands."""
    g = torch.Generator().manual_seed(seed)
    parts = []

    # torus knot (p=2, q=3) as a tube of small elongated splats
    t = torch.rand(16000, generator=g) * 2 * math.pi
    phi = torch.rand(16000, generator=g) * 2 * math.pi
    r = torch.cos(3 * t) + 2
    centre = torch.stack([r * torch.cos(2 * t), -torch.sin(3 * t) - 1.2, r * torch.sin(2 * t)], -1) * 0.5
    tangent = torch.stack([
        -3 * torch.sin(3 * t) * torch.cos(2 * t) - 2 * r * torch.sin(2 * t),
        -3 * torch.cos(3 * t),
        -3 * torch.sin(3 * t) * torch.sin(2 * t) + 2 * r * torch.cos(2 * t),
    ], -1)
    tangent = torch.nn.functional.normalize(tangent, dim=-1)
    world_y = torch.tensor([[0.0, 1.0, 0.0]]).expand_as(tangent)
    normal = torch.nn.functional.normalize(torch.cross(tangent, world_y, -1), dim=-1)
    binormal = torch.cross(tangent, normal, -1)
    tube = 0.12
    pos = centre + tube * (torch.cos(phi)[:, None] * normal + torch.sin(phi)[:, None] * binormal)
    hue = (t / (2 * math.pi) * 3) % 1.0
    stripes = (torch.sin(t * 24) > 0).float()[:, None]
    rgb = _hsv_to_rgb(hue, torch.full_like(hue, 0.85), 0.55 + 0.4 * stripes[:, 0])
    rot = torch.stack([tangent, normal, binormal], -1)
    parts.append(_make(pos, rot, torch.tensor([-3.3, -3.6, -4.6]), rgb, 3.0, sh_degree, g))

    # checkered floor (y down: the floor lies at positive y)
    m = 120
    u, v = torch.meshgrid(torch.linspace(-3, 3, m), torch.linspace(-3, 3, m), indexing="ij")
    u, v = u.reshape(-1), v.reshape(-1)
    pos = torch.stack([u, torch.full_like(u, 0.3), v], -1)
    checker = ((torch.floor(u * 1.5) + torch.floor(v * 1.5)) % 2)[:, None]
    rgb = 0.2 + 0.6 * checker * torch.tensor([[0.9, 0.85, 0.7]]) + (1 - checker) * torch.tensor([[0.05, 0.1, 0.25]])
    rot = torch.eye(3)[[0, 2, 1]].T.expand(len(u), 3, 3)  # local z (thin axis) along world y
    parts.append(_make(pos, rot, torch.tensor([-3.2, -3.2, -7.0]), rgb, 4.0, sh_degree, g))

    # glossy spheres: strong band-1..3 SH make them change colour as the camera moves
    for i in range(6):
        a = 2 * math.pi * i / 6
        c = torch.tensor([2.2 * math.cos(a), -0.25, 2.2 * math.sin(a)])
        d = torch.nn.functional.normalize(torch.randn(2000, 3, generator=g), dim=-1)
        pos = c + 0.45 * d
        rgb = _hsv_to_rgb(torch.full((2000,), i / 6), torch.full((2000,), 0.7), torch.full((2000,), 0.8))
        rot = torch.linalg.qr(torch.randn(2000, 3, 3, generator=g))[0]
        s = _make(pos, rot, torch.tensor([-3.4, -3.4, -3.4]), rgb, 2.5, sh_degree, g)
        if sh_degree > 0:
            s.sh[:, 1:] = torch.randn(2000, num_sh_coeffs(sh_degree) - 1, 3, generator=g) * 0.25
        parts.append(s)
    return Splats.concat(parts)


def _make(pos, rot, log_scale, rgb, opacity_logit, sh_degree, g) -> Splats:
    from .geometry import rotmat_to_quat

    n = len(pos)
    sh = torch.zeros(n, num_sh_coeffs(sh_degree), 3)
    sh[:, 0] = rgb_to_sh(rgb.clamp(0, 1))
    jitter = 0.15 * torch.randn(n, 3, generator=g)
    return Splats(means=pos.float(), quats=rotmat_to_quat(rot.float()), log_scales=(log_scale + jitter).float(),
                  opacity_logits=torch.full((n,), float(opacity_logit)), sh=sh)


def _hsv_to_rgb(h: torch.Tensor, s: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    k = torch.tensor([5.0, 3.0, 1.0])
    kk = (k + h[:, None] * 6) % 6
    return v[:, None] - v[:, None] * s[:, None] * torch.clamp(torch.minimum(kk, 4 - kk), 0, 1)
