"""antimatter15 ``.splat``: 32 bytes per splat, no header (antimatter15/splat ``convert.py``).

Each record: position as 3 float32, linear scale as 3 float32, RGBA as 4 uint8 (colour
``(0.5 + C0 * f_dc) * 255``, alpha ``sigmoid(opacity) * 255``), rotation as 4 uint8 ``q * 128 + 128`` of
the normalised quaternion (w, x, y, z). Only the DC colour is stored: higher SH bands are dropped on write.

Conventions of this implementation:

- Colour, alpha and rotation are rounded to the nearest byte (``convert.py`` truncates), which halves the
  quantisation error; values are clamped to 0..255.
- Alpha 255 reads as opacity exactly 1 (logit +inf) and alpha 0 as opacity 0 (logit -inf), as the
  compressed-PLY reader decodes alpha 255.
- A stored rotation of all 128s (a zero quaternion) reads as the identity (1, 0, 0, 0).
- Splats keep their order unless ``write(..., sort=True)`` sorts them like ``convert.py`` (by
  ``exp(sum of log scales) * opacity``, largest first), which web viewers expect for progressive loading.
"""

from __future__ import annotations

import os
import warnings

import numpy as np
import torch

from .._atomic import atomic_write
from ..errors import DataLossWarning, SplatFormatError, SplatValidationError
from ..sh import C0
from ..splats import Splats
from ._writing import checked_for_writing, warn_extras_dropped

RECORD = np.dtype([("position", "<f4", 3), ("scale", "<f4", 3), ("rgba", "u1", 4), ("rotation", "u1", 4)])


def record_count(path: str | os.PathLike) -> int:
    """Splats in a ``.splat`` file, from its size.

    Raises:
        SplatFormatError: the size is not a multiple of 32 bytes.
    """
    size = os.path.getsize(path)
    if size % RECORD.itemsize:
        raise SplatFormatError(
            f"{os.fspath(path)}: {size} bytes is not a multiple of the {RECORD.itemsize}-byte .splat record"
        )
    return size // RECORD.itemsize


def read(path: str | os.PathLike, device: str | torch.device = "cpu", dtype: torch.dtype = torch.float32) -> Splats:
    """Read a ``.splat`` file (SH degree 0).

    Args:
        path: the file.
        device, dtype: of the returned tensors.

    Raises:
        SplatFormatError: the size is not a multiple of 32 bytes, or the records hold invalid values
            (NaN/Inf positions, non-positive or non-finite scales).
    """
    path = os.fspath(path)
    record_count(path)
    records = np.fromfile(path, dtype=RECORD)
    means = records["position"].astype(np.float32)
    with np.errstate(divide="ignore", invalid="ignore"):  # zero / negative scales fail validation below
        log_scales = np.log(records["scale"].astype(np.float64))  # float64: closer to the stored value
        rgba = records["rgba"].astype(np.float32)
        alpha = rgba[:, 3]
        opacity_logits = np.log(alpha) - np.log(255.0 - alpha)  # alpha 255 -> +inf, 0 -> -inf
    sh_dc = (rgba[:, None, :3] / 255.0 - 0.5) / C0
    quats = (records["rotation"].astype(np.float32) - 128.0) / 128.0
    quats[~quats.any(axis=1)] = (1.0, 0.0, 0.0, 0.0)
    quats /= np.linalg.norm(quats, axis=1, keepdims=True)
    splats = Splats.from_numpy(means=means, quats=quats, log_scales=log_scales, opacity_logits=opacity_logits, sh=sh_dc)
    try:
        splats.validate()
    except SplatValidationError as e:
        raise SplatFormatError(f"{path}: {e}") from None
    return splats.to(device, dtype)


def _to_byte(values: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(values), 0, 255).astype(np.uint8)


def write(splats: Splats, path: str | os.PathLike, sort: bool = False) -> None:
    """Write ``splats`` as a ``.splat`` file, atomically; SH bands above degree 0 are dropped.

    Args:
        splats: the splats; any device or floating dtype.
        path: destination; replaced only once the whole file is written.
        sort: order splats by ``exp(sum of log scales) * opacity``, largest first (as ``convert.py``);
            by default they keep their order so indices survive a round trip.

    Raises:
        SplatValidationError: the splats hold NaN, Inf outside opacity, or zero-length quaternions.

    Warns:
        DataLossWarning: the splats have SH bands above degree 0, which the format cannot hold.
    """
    s = checked_for_writing(splats)
    warn_extras_dropped(s, path, ".splat")
    if s.sh_degree > 0:
        bands = "band 1" if s.sh_degree == 1 else f"bands 1-{s.sh_degree}"
        warnings.warn(f"{os.fspath(path)}: .splat stores SH degree 0; SH {bands} of the splats dropped",
                      DataLossWarning, stacklevel=2)
    if sort:
        importance = (s.log_scales.double().sum(1).exp() * s.opacities.double()).numpy()
        s = s[torch.from_numpy(np.argsort(-importance, kind="stable"))]
    records = np.empty(len(s), dtype=RECORD)
    records["position"] = s.means.numpy()
    records["scale"] = s.log_scales.double().exp().numpy()
    records["rgba"][:, :3] = _to_byte((0.5 + C0 * s.sh[:, 0].numpy()) * 255.0)
    records["rgba"][:, 3] = _to_byte(s.opacities.numpy() * 255.0)
    records["rotation"] = _to_byte(s.unit_quats.numpy() * 128.0 + 128.0)
    with atomic_write(path) as f:
        f.write(records.tobytes())


__all__ = ["RECORD", "read", "record_count", "write"]
