"""A slow, dense, pure-torch 3DGS renderer written independently of splatfield.render.

Every pixel is tested against every Gaussian, one Gaussian at a time in depth order, with the rules
of graphdeco-inria's rasteriser (see splatfield.render.render) and gsplat's pixel convention. It is
differentiable by autograd, so it also serves as the reference for the CPU backend's gradients.
"""

from __future__ import annotations

import math

import torch

from splatfield import Camera, Splats
from splatfield.sh import sh_to_color


def dense_render(
    splats: Splats,
    camera: Camera,
    background: torch.Tensor,
    sh_degree: int | None = None,
    antialiased: bool = False,
) -> dict:
    """Returns dict(rgb (H, W, 3), alpha (H, W), depth (H, W), n_blends int, radii (N,),
    terminated (H, W) bool: pixels whose compositing stopped at the 1e-4 transmittance floor)."""
    dtype = splats.dtype
    w2c = torch.as_tensor(camera.world_to_camera, dtype=dtype)
    view_r, view_t = w2c[:3, :3], w2c[:3, 3]
    p = splats.means @ view_r.T + view_t
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    fx, fy = camera.fx, camera.fy
    lim_x = 1.3 * math.tan(camera.fov_x / 2)
    lim_y = 1.3 * math.tan(camera.fov_y / 2)
    zs = torch.where(z > 0.2, z, torch.ones_like(z))  # keeps culled rows finite (their values are unused)
    xc = torch.clamp(x / zs, -lim_x, lim_x) * zs
    yc = torch.clamp(y / zs, -lim_y, lim_y) * zs
    n = len(splats)
    jac = torch.zeros(n, 2, 3, dtype=dtype)
    jac[:, 0, 0] = fx / zs
    jac[:, 0, 2] = -fx * xc / zs**2
    jac[:, 1, 1] = fy / zs
    jac[:, 1, 2] = -fy * yc / zs**2
    jw = jac @ view_r
    cov2d = jw @ splats.covariances @ jw.transpose(1, 2)
    det_raw = cov2d[:, 0, 0] * cov2d[:, 1, 1] - cov2d[:, 0, 1] ** 2
    a = cov2d[:, 0, 0] + 0.3
    b = cov2d[:, 0, 1]
    c = cov2d[:, 1, 1] + 0.3
    det = a * c - b * b
    con_a, con_b, con_c = c / det, -b / det, a / det
    mid = 0.5 * (a + c)
    lam1 = mid + torch.sqrt(torch.clamp(mid * mid - det, min=0.1))
    radius = torch.ceil(3 * torch.sqrt(lam1)).detach()
    mx = fx * x / zs + camera.cx
    my = fy * y / zs + camera.cy
    opac = torch.sigmoid(splats.opacity_logits)
    if antialiased:
        opac = opac * torch.sqrt(torch.clamp(det_raw / det, min=0))
    dirs = splats.means - torch.as_tensor(camera.center, dtype=dtype)
    colors = sh_to_color(splats.sh, dirs / dirs.norm(dim=-1, keepdim=True), sh_degree)

    w, h = camera.width, camera.height
    ntx, nty = math.ceil(w / 16), math.ceil(h / 16)
    with torch.no_grad():
        tx0 = torch.clamp(torch.floor((mx - radius) / 16), 0, ntx)
        tx1 = torch.clamp(torch.ceil((mx + radius) / 16), 0, ntx)
        ty0 = torch.clamp(torch.floor((my - radius) / 16), 0, nty)
        ty1 = torch.clamp(torch.ceil((my + radius) / 16), 0, nty)
        valid = (z > 0.2) & (det != 0) & (tx1 > tx0) & (ty1 > ty0)
    radii = torch.where(valid, radius, torch.zeros_like(radius)).to(torch.int32)

    py, px = torch.meshgrid(torch.arange(h, dtype=dtype), torch.arange(w, dtype=dtype), indexing="ij")
    tile_x, tile_y = torch.floor(px / 16), torch.floor(py / 16)
    px, py = px + 0.5, py + 0.5
    trans = torch.ones(h, w, dtype=dtype)
    rgb = torch.zeros(h, w, 3, dtype=dtype)
    depth = torch.zeros(h, w, dtype=dtype)
    done = torch.zeros(h, w, dtype=torch.bool)
    n_blends = 0
    for i in torch.argsort(z.detach(), stable=True).tolist():
        if not valid[i]:
            continue
        in_rect = (tile_x >= tx0[i]) & (tile_x < tx1[i]) & (tile_y >= ty0[i]) & (tile_y < ty1[i])
        dx, dy = mx[i] - px, my[i] - py
        power = -0.5 * (con_a[i] * dx * dx + con_c[i] * dy * dy) - con_b[i] * dx * dy
        alpha = torch.clamp(opac[i] * torch.exp(power), max=0.99)
        test_t = trans * (1 - alpha)
        candidate = in_rect & ~done & (power <= 0) & (alpha >= 1 / 255)
        stop = candidate & (test_t < 1e-4)
        blend = candidate & ~stop
        done = done | stop
        weight = torch.where(blend, alpha * trans, torch.zeros_like(trans))
        rgb = rgb + weight[..., None] * colors[i]
        depth = depth + weight * z[i]
        trans = torch.where(blend, test_t, trans)
        n_blends += int(blend.sum())
    return {
        "rgb": rgb + trans[..., None] * background,
        "alpha": 1 - trans,
        "depth": depth,
        "n_blends": n_blends,
        "radii": radii,
        "terminated": done,
    }
