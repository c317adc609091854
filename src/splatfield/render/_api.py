"""``render``: splats + camera -> images, on the CPU (numba) or CUDA (gsplat) backend."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from ..camera import Camera
from ..errors import SplatValidationError
from ..splats import FIELD_NAMES, Splats
from ._gsplat import gsplat_available, render_gsplat
from .projection import project_gaussians
from .rasterize import rasterize_gaussians

BACKENDS = ("auto", "cpu", "cuda", "gsplat")


@dataclass
class RenderOutput:
    """What :func:`render` returns.

    Attributes:
        rgb: (H, W, 3) colour, background composited with the final transmittance.
        alpha: (H, W) accumulated opacity in [0, 1].
        depth: (H, W) accumulated view-space z, sum_i w_i z_i (gsplat's "D" mode, not divided by
            alpha; divide by ``alpha`` for gsplat's "ED" expected depth).
        radii: (N,) int32 pixel radius of each splat's 3-sigma square; 0 where culled.
        n_visible: number of splats with ``radii > 0``.
        n_blends: number of (pixel, Gaussian) pairs alpha-blended; None on the gsplat backend.
        backend: "cpu" or "gsplat", whichever rendered.
        means2d: (..., N, 2) pixel centres of the projected splats as the rasteriser used them ((N, 2) on
            the CPU backend, gsplat's (1, N, 2) on CUDA); call ``retain_grad()`` on it before
            ``backward()`` to read the screen-space positional gradient (densification uses it).
    """

    rgb: Tensor
    alpha: Tensor
    depth: Tensor
    radii: Tensor
    n_visible: int
    n_blends: int | None
    backend: str
    means2d: Tensor | None = None


def _check_inputs(splats: Splats, camera: Camera, sh_degree: int | None) -> int:
    if not isinstance(splats, Splats):
        raise TypeError(f"render expects a splatfield.Splats, got {type(splats).__name__}")
    if not isinstance(camera, Camera):
        raise TypeError(f"render expects a splatfield.Camera, got {type(camera).__name__}")
    n = splats.means.shape[0] if splats.means.ndim == 2 else -1
    expected = {"means": (n, 3), "quats": (n, 4), "log_scales": (n, 3), "opacity_logits": (n,)}
    for name, shape in expected.items():
        got = tuple(getattr(splats, name).shape)
        if got != shape:
            raise SplatValidationError(f"Splats.{name} has shape {got}, expected {shape}")
    if splats.sh.ndim != 3 or splats.sh.shape[0] != n or splats.sh.shape[2] != 3:
        raise SplatValidationError(f"Splats.sh has shape {tuple(splats.sh.shape)}, expected ({n}, K, 3)")
    dtypes = {getattr(splats, f).dtype for f in FIELD_NAMES}
    if len(dtypes) > 1 or splats.dtype not in (torch.float32, torch.float64):
        raise SplatValidationError(
            f"render needs every Splats tensor as float32 or float64, got {sorted(map(str, dtypes))}"
        )
    full = splats.sh_degree
    if sh_degree is None:
        return full
    if not 0 <= sh_degree <= full:
        raise ValueError(f"sh_degree={sh_degree} is outside 0..{full}, the degree of these splats' SH")
    return sh_degree


def _background(background: Sequence[float] | Tensor, dtype: torch.dtype) -> Tensor:
    bg = background if isinstance(background, Tensor) else torch.tensor(background, dtype=torch.float64)
    if bg.shape != (3,):
        raise ValueError(f"background must be 3 values (r, g, b), got shape {tuple(bg.shape)}")
    return bg.to(dtype)


def render(
    splats: Splats,
    camera: Camera,
    background: Sequence[float] | Tensor = (0.0, 0.0, 0.0),
    sh_degree: int | None = None,
    antialiased: bool = False,
    backend: str = "auto",
) -> RenderOutput:
    """Render splats as graphdeco-inria's 3DGS rasteriser does, differentiably.

    Conventions (gsplat's): pixel (x, y) has its centre at (x + 0.5, y + 0.5); a point at view-space
    (x, y, z) projects to (fx x / z + cx, fy y / z + cy). Culling and compositing follow the reference:
    near plane z <= 0.2, EWA projection with J's x/z, y/z clamped to 1.3 tan(fov / 2), +0.3 dilation,
    3-sigma radius tile culling, 16x16 tiles, front-to-back blending with alpha <= 0.99, alpha floor
    1/255 and early stop at transmittance 1e-4. Colour is ``max(SH(dir) + 0.5, 0)`` with dir from the
    camera centre to the mean.

    Gradients reach means, quats, log_scales, opacity_logits, sh and a tensor ``background``.

    Args:
        splats: N Gaussians (float32 or float64).
        camera: pinhole camera; the image is ``camera.height`` x ``camera.width``.
        background: (3,) colour behind the splats (tuple or tensor).
        sh_degree: SH degree to evaluate, default all of ``splats.sh``.
        antialiased: multiply opacities by sqrt(det(S2D) / det(S2D + 0.3 I)) (Mip-Splatting, gsplat's
            "antialiased" rasterize mode).
        backend: "cpu" (numba tile rasteriser), "cuda" / "gsplat" (gsplat, splats on a CUDA device), or
            "auto": gsplat when the splats are on CUDA and gsplat imports, else the CPU backend
            (results are returned on the splats' device).

    Returns:
        :class:`RenderOutput` with (H, W, 3) ``rgb``, (H, W) ``alpha`` and (H, W) ``depth``.
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown render backend {backend!r}; choose one of {', '.join(BACKENDS)}")
    degree = _check_inputs(splats, camera, sh_degree)
    bg = _background(background, splats.dtype)
    on_cuda = splats.device.type == "cuda"
    if backend in ("cuda", "gsplat"):
        if not gsplat_available():
            raise RuntimeError(f"backend={backend!r} needs the gsplat package (pip install splatfield[cuda])")
        if not on_cuda:
            raise ValueError(f"backend={backend!r} needs splats on a CUDA device, got {splats.device}; "
                             "move them with splats.to('cuda') or use backend='cpu'")
    if backend in ("cuda", "gsplat") or (backend == "auto" and on_cuda and gsplat_available()):
        rgb, alpha, depth, radii, means2d = render_gsplat(splats, camera, bg, degree, antialiased)
        return RenderOutput(rgb, alpha, depth, radii, int((radii > 0).sum()), None, "gsplat", means2d)
    return _render_cpu(splats, camera, bg, degree, antialiased)


def _render_cpu(splats: Splats, camera: Camera, bg: Tensor, sh_degree: int, antialiased: bool) -> RenderOutput:
    device = splats.device
    cpu = splats if device.type == "cpu" else splats.to("cpu")  # autograd carries gradients back
    proj = project_gaussians(cpu, camera, sh_degree, antialiased)
    out = rasterize_gaussians(
        proj.means2d, proj.conics, proj.opacities, proj.colors, proj.depths, proj.radii,
        camera.width, camera.height, bg.cpu(),
    )
    return RenderOutput(
        out.rgb.to(device), out.alpha.to(device), out.depth.to(device), proj.radii.to(device),
        int(np.count_nonzero(proj.radii.numpy())), out.n_blends, "cpu", proj.means2d,
    )
