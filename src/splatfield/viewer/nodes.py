"""What viser's Gaussian-splat node is sent: centres, covariances, RGB and opacity per splat.

viser's node takes one RGB per splat (no SH), so view-dependent colour is evaluated here for one eye point and
sent again when the camera has moved far enough (:func:`needs_recolour`). Coordinates are divided by a
per-scene unit (:func:`scene_unit`) and the node scaled back by it, because viser packs covariances as float16:
a scene in millimetres would underflow.

Convention: world frame as stored (no axis flip; viser's camera follows OpenCV's x right, y down, z forward, as
:class:`~splatfield.camera.Camera` does); colours in [0, 1] as ``max(SH(dir) + 0.5, 0)`` clamped to 1, with dir
from the eye to the splat's mean, the renderer's rule.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from ..orbit import robust_bounds
from ..palette import PALETTE
from ..sh import sh_to_color
from ..splats import Splats

RECOLOUR_DEGREES = 5.0  # the view direction to the scene centre turns this much before colours are sent again
UNLABELLED_COLOUR = (0.35, 0.35, 0.35)  # splats whose label is negative (unknown)


@dataclass
class NodeArrays:
    """Arrays for ``viser``'s ``add_gaussian_splats`` in the node's own units (world / ``unit``)."""

    centers: np.ndarray  # (N, 3) float32
    covariances: np.ndarray  # (N, 3, 3) float32
    rgbs: np.ndarray  # (N, 3) float32 in [0, 1]
    opacities: np.ndarray  # (N, 1) float32 in [0, 1]
    unit: float  # world length of one node unit: the node's scale


def scene_unit(splats: Splats) -> float:
    """A length near the scene's robust radius (a power of two, so dividing by it is exact)."""
    if len(splats) == 0:
        return 1.0
    lo, hi = robust_bounds(splats.means.detach())
    radius = float(np.linalg.norm(hi - lo)) / 2
    return 2.0 ** round(math.log2(radius)) if radius > 0 and math.isfinite(radius) else 1.0


def view_colours(splats: Splats, eye: np.ndarray | None) -> np.ndarray:
    """(N, 3) float32 colours seen from ``eye`` (world point); ``None`` or an SH-0 scene: the DC colour."""
    with torch.no_grad():
        sh = splats.sh.detach().cpu().float()
        if eye is None or splats.sh_degree == 0:
            rgb = sh_to_color(sh[:, :1], torch.zeros(len(splats), 3), 0)
        else:
            d = splats.means.detach().cpu().float() - torch.as_tensor(np.asarray(eye), dtype=torch.float32)
            d = d / d.norm(dim=-1, keepdim=True).clamp_min(1e-12)
            rgb = sh_to_color(sh, d)
    return rgb.clamp(0, 1).numpy().astype(np.float32)


def label_colours(labels: np.ndarray) -> np.ndarray:
    """(N, 3) float32 colours by label (the palette, cycling); negative labels grey."""
    labels = np.asarray(labels).astype(np.int64).reshape(-1)
    table = np.array(PALETTE, dtype=np.float32)
    out = table[np.mod(labels, len(table))]
    out[labels < 0] = UNLABELLED_COLOUR
    return out


def node_arrays(splats: Splats, eye: np.ndarray | None = None, unit: float | None = None) -> NodeArrays:
    """The node's arrays for ``splats`` coloured as seen from ``eye``; ``unit`` defaults to :func:`scene_unit`."""
    unit = scene_unit(splats) if unit is None else unit
    with torch.no_grad():
        s = splats.detach().to("cpu", torch.float32)
        centers = (s.means / unit).numpy()
        cov = (s.covariances / unit**2).numpy()
        opacities = s.opacities.numpy()[:, None]
    return NodeArrays(np.ascontiguousarray(centers, np.float32), np.ascontiguousarray(cov, np.float32),
                      view_colours(splats, eye), np.ascontiguousarray(opacities, np.float32), unit)


def needs_recolour(sent_from: np.ndarray | None, eye: np.ndarray, centre: np.ndarray,
                   degrees: float = RECOLOUR_DEGREES) -> bool:
    """Whether colours sent for an eye at ``sent_from`` are stale for one at ``eye``: the direction from the scene's
    ``centre`` to the eye turned by more than ``degrees`` (or the distance changed by more than 20%)."""
    if sent_from is None:
        return True
    a, b = np.asarray(sent_from, float) - centre, np.asarray(eye, float) - centre
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    if na == 0 or nb == 0:
        return bool(na != nb)
    angle = math.degrees(math.acos(float(np.clip(a @ b / (na * nb), -1, 1))))
    return bool(angle > degrees or abs(nb / na - 1) > 0.2)
