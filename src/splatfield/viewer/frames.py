"""Reference frames: the exact image our renderer draws for a client's camera (SH, optional antialiasing), as
colour, depth or alpha, and two scenes composed side by side, by a swipe line or as their difference (the error
map ``compare`` writes). Everything here is ``Splats`` + :class:`~splatfield.camera.Camera` in, (H, W, 3) uint8
out; the viewer streams it as the browser's background image.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np
import torch

from ..camera import Camera
from ..imageio import error_map, to_uint8
from ..render import render
from ..splats import Splats

CHANNELS = ("rgb", "depth", "alpha")
LAYOUTS = ("side by side", "swipe", "difference")
SWIPE_LINE = (255, 255, 255)


def reference_frame(splats: Splats, camera: Camera, channel: str = "rgb",
                    background: Sequence[float] = (0.0, 0.0, 0.0), antialiased: bool = False) -> np.ndarray:
    """(H, W, 3) uint8 image of ``splats`` through ``camera``: its colour, its expected depth (near bright, far
    dark, 2%-98% of the covered pixels' range) or its accumulated opacity (white opaque)."""
    if channel not in CHANNELS:
        raise ValueError(f"unknown channel {channel!r}; choose one of {', '.join(CHANNELS)}")
    with torch.no_grad():
        out = render(splats.detach(), camera, background=background, antialiased=antialiased)
    if channel == "rgb":
        return to_uint8(out.rgb.clamp(0, 1))
    alpha = out.alpha.cpu().numpy()
    if channel == "alpha":
        return to_uint8(np.repeat(alpha[..., None], 3, -1))
    covered = alpha > 0.5
    depth = out.depth.cpu().numpy() / np.maximum(alpha, 1e-6)
    shade = np.zeros_like(alpha)
    if covered.any():
        near, far = np.quantile(depth[covered], [0.02, 0.98])
        shade = np.where(covered, 1 - np.clip((depth - near) / max(far - near, 1e-12), 0, 1) * 0.85, 0)
    return to_uint8(np.repeat(shade[..., None], 3, -1))


def half_camera(camera: Camera, side: int) -> Camera:
    """The left (``side`` 0) or right (1) half of ``camera``'s image as a camera of its own: same focal length and
    centre of projection, half the width, so that two halves side by side show two scenes from one viewpoint."""
    half = camera.width // 2
    return replace(camera, width=half if side == 0 else camera.width - half,
                   cx=camera.cx - (0 if side == 0 else half))


def compose(a: Splats, b: Splats, camera: Camera, layout: str, split: float = 0.5, channel: str = "rgb",
            background: Sequence[float] = (0.0, 0.0, 0.0), antialiased: bool = False) -> np.ndarray:
    """Scenes ``a`` and ``b`` through one ``camera`` in one image: ``"side by side"`` (each scene in its half of
    the view, A left), ``"swipe"`` (A left of ``split`` x width, B right of it, a white line between) or
    ``"difference"`` (the error map of B against A, colour only)."""
    if layout not in LAYOUTS:
        raise ValueError(f"unknown layout {layout!r}; choose one of {', '.join(LAYOUTS)}")
    if not 0.0 <= split <= 1.0:
        raise ValueError(f"split must be in [0, 1], got {split}")
    kw = {"background": background, "antialiased": antialiased}
    if layout == "side by side":
        return np.concatenate([reference_frame(a, half_camera(camera, 0), channel, **kw),
                               reference_frame(b, half_camera(camera, 1), channel, **kw)], axis=1)
    if layout == "difference":
        fa = torch.from_numpy(reference_frame(a, camera, "rgb", **kw)).float() / 255
        fb = torch.from_numpy(reference_frame(b, camera, "rgb", **kw)).float() / 255
        return error_map(fa, fb)
    image = reference_frame(a, camera, channel, **kw)
    x = int(round(split * camera.width))
    image[:, x:] = reference_frame(b, camera, channel, **kw)[:, x:]
    if 0 < x < camera.width:
        image[:, max(x - 1, 0):x + 1] = SWIPE_LINE
    return image
