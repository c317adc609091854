"""Named per-splat attributes, activated or as stored, and selections by their ranges and by labels.

Convention:
    - Names follow graphdeco PLY properties and splat-transform 3.7's ``-V``: ``opacity``, ``scale_0..2`` and
      ``f_dc_0..2`` are activated values (opacity in [0, 1], standard deviations, DC colour); a ``_raw``
      suffix gives the stored value (logit, natural-log scale, DC coefficient). ``x, y, z``, ``rot_0..3``
      (w, x, y, z as stored, unnormalised) and ``f_rest_i`` (PLY order: channel-major, ``f_rest_{c (K-1) +
      k - 1}`` is coefficient k of channel c) are stored values.
    - Derived names: ``scale_max`` / ``scale_min`` (largest / smallest standard deviation), ``volume`` (of the
      1-sigma ellipsoid, 4/3 pi s0 s1 s2), ``r, g, b`` (the DC colour, unclamped, as ``f_dc_0..2``) and
      ``luminance`` (Rec. 709 luma of that colour: 0.2126 r + 0.7152 g + 0.0722 b).
    - One-column extras (``Splats.extras``) are attributes under their own names, in their own dtype; the
      names above take precedence.
    - Values are tensors (N,) on the splats' device; comparisons with NaN are false.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Sequence

import torch
from torch import Tensor

from ..sh import C0
from ..splats import Splats

_LUMA = (0.2126, 0.7152, 0.0722)


def _dc(channel: int) -> Callable[[Splats], Tensor]:
    return lambda s: s.sh[:, 0, channel] * C0 + 0.5


_FIXED: dict[str, tuple[str, Callable[[Splats], Tensor]]] = {
    "x": ("centre x (stored)", lambda s: s.means[:, 0]),
    "y": ("centre y (stored)", lambda s: s.means[:, 1]),
    "z": ("centre z (stored)", lambda s: s.means[:, 2]),
    "opacity": ("opacity in [0, 1]", lambda s: s.opacities),
    "opacity_raw": ("opacity logit (stored)", lambda s: s.opacity_logits),
    "scale_max": ("largest standard deviation", lambda s: s.log_scales.max(dim=1).values.exp()),
    "scale_min": ("smallest standard deviation", lambda s: s.log_scales.min(dim=1).values.exp()),
    "volume": ("volume of the 1-sigma ellipsoid, 4/3 pi s0 s1 s2",
               lambda s: (4.0 / 3.0 * math.pi) * s.log_scales.sum(dim=1).exp()),
    "r": ("DC colour, red (unclamped)", _dc(0)),
    "g": ("DC colour, green (unclamped)", _dc(1)),
    "b": ("DC colour, blue (unclamped)", _dc(2)),
    "luminance": ("Rec. 709 luma of the DC colour",
                  lambda s: sum(w * _dc(c)(s) for c, w in enumerate(_LUMA))),
}
for _i in range(3):
    _FIXED[f"scale_{_i}"] = (f"standard deviation along local axis {_i}", lambda s, i=_i: s.log_scales[:, i].exp())
    _FIXED[f"scale_{_i}_raw"] = (f"log standard deviation along local axis {_i} (stored)",
                                 lambda s, i=_i: s.log_scales[:, i])
    _FIXED[f"f_dc_{_i}"] = (f"DC colour of channel {_i} (unclamped)", _dc(_i))
    _FIXED[f"f_dc_{_i}_raw"] = (f"DC coefficient of channel {_i} (stored)", lambda s, i=_i: s.sh[:, 0, i])
for _i in range(4):
    _FIXED[f"rot_{_i}"] = (f"quaternion component {'wxyz'[_i]} (stored)", lambda s, i=_i: s.quats[:, i])

_F_REST = re.compile(r"f_rest_(\d+)")


def attribute_names(splats: Splats | None = None) -> list[str]:
    """Every fixed attribute name (``f_rest_*`` as one pattern), then ``splats``' one-column extras."""
    names = [*_FIXED, "f_rest_<i>"]
    if splats is not None:
        names += [n for n, col in splats.extras.items() if col.ndim == 1 and n not in _FIXED]
    return names


def describe_attributes() -> dict[str, str]:
    """Name -> one-line description of each fixed attribute (for help texts)."""
    return {**{name: text for name, (text, _) in _FIXED.items()},
            "f_rest_<i>": "higher SH coefficient i in PLY order (stored)"}


def attribute(splats: Splats, name: str) -> Tensor:
    """The values (N,) of attribute ``name`` (see the module's convention), detached.

    Raises:
        ValueError: an unknown name (the message lists the known ones), an ``f_rest_i`` the scene's SH
            degree lacks, or an extras column with more than one value per splat.
    """
    if name in _FIXED:
        return _FIXED[name][1](splats).detach()
    match = _F_REST.fullmatch(name)
    if match:
        rest = splats.sh.shape[1] - 1
        i = int(match.group(1))
        if i >= 3 * rest:
            raise ValueError(f"attribute {name!r} does not exist: SH degree {splats.sh_degree} has f_rest_0.."
                             f"f_rest_{3 * rest - 1}" if rest else
                             f"attribute {name!r} does not exist: the scene has SH degree 0 (no f_rest)")
        return splats.sh[:, 1 + i % rest, i // rest].detach()
    if name in splats.extras:
        col = splats.extras[name]
        if col.ndim != 1:
            raise ValueError(f"extras column {name!r} has {tuple(col.shape[1:])} values per splat; only "
                             "one-value columns are attributes")
        return col
    known = ", ".join(attribute_names(splats))
    raise ValueError(f"unknown attribute {name!r}; known: {known}")


def in_range(splats: Splats, name: str, lo: float | None = None, hi: float | None = None) -> Tensor:
    """Splats whose attribute ``name`` lies in the closed range [lo, hi] (None: unbounded on that side)."""
    values = attribute(splats, name)
    mask = torch.ones(len(splats), dtype=torch.bool, device=splats.device)
    if lo is not None:
        mask &= values >= lo
    if hi is not None:
        mask &= values <= hi
    return mask & ~torch.isnan(values) if values.is_floating_point() else mask


def has_label(splats: Splats, column: str, labels: int | Sequence[int] | Tensor) -> Tensor:
    """Splats whose extras ``column`` holds one of ``labels``."""
    if column not in splats.extras:
        raise ValueError(f"no extras column {column!r}; have {sorted(splats.extras)}")
    col = splats.extras[column]
    if col.ndim != 1:
        raise ValueError(f"extras column {column!r} has {tuple(col.shape[1:])} values per splat, not one label")
    wanted = torch.as_tensor(labels, device=col.device).reshape(-1).to(col.dtype)
    return torch.isin(col, wanted)
