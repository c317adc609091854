"""Similarity transforms of a scene or of a selection: translation, rotation and uniform scaling about a pivot.

Convention:
    - Points and offsets are in the scene's world frame and units (the frame of :class:`~splatfield.Splats`);
      every transform maps ``x -> s R (x - pivot) + pivot + t`` with R a proper rotation (active, column
      vectors, :mod:`splatfield.geometry`), s > 0 and t a translation; rotations are given as a (3, 3)
      matrix or a quaternion (w, x, y, z) of any non-zero length.
    - ``scale(s, f)`` multiplies every distance by ``f``: means move away from the pivot and every standard
      deviation grows by ``f`` (log-scales + log f), so the scene looks the same, only larger.
    - A rotation turns each splat with the scene: quaternions become ``q_R * q`` (Hamilton product; the
      stored length of ``q`` is kept) and SH bands 1-3 are rotated by their Wigner-D matrices
      (:mod:`splatfield.edit.sh_rotation`), so view-dependent colour turns with the scene. Translation and
      uniform scaling change no direction: rotations, opacities and SH stay as they are.
    - With ``mask`` (N,) bool only the selected splats move; the others, and every extras column, are kept.
    - Arithmetic is float64; results are cast back to the splats' dtype.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch
from torch import Tensor

from ..geometry import quat_to_rotmat, rotmat_to_quat
from ..splats import Splats
from .sh_rotation import check_rotation, rotate_sh

RotationLike = Tensor | np.ndarray | Sequence[float] | Sequence[Sequence[float]]


def as_rotation_matrix(rotation: RotationLike) -> np.ndarray:
    """A (3, 3) float64 rotation matrix from a matrix or a quaternion (w, x, y, z) of non-zero length.

    Raises:
        ValueError: another shape, a zero quaternion, or a matrix that is not a proper rotation.
    """
    arr = rotation.detach().cpu().numpy() if isinstance(rotation, Tensor) else rotation
    arr = np.asarray(arr, dtype=np.float64)
    if arr.shape == (4,):
        if not np.isfinite(arr).all() or not np.any(arr):
            raise ValueError(f"a rotation quaternion must be finite and non-zero, got {arr.tolist()}")
        return quat_to_rotmat(torch.from_numpy(arr)).numpy()
    if arr.shape != (3, 3):
        raise ValueError(f"a rotation is a 3x3 matrix or a quaternion (w, x, y, z), got shape {arr.shape}")
    return check_rotation(arr)


def _vector(value: Sequence[float] | Tensor, what: str) -> Tensor:
    v = torch.as_tensor(value, dtype=torch.float64).cpu()
    if v.shape != (3,) or not torch.isfinite(v).all():
        raise ValueError(f"{what} must be a finite 3-vector, got {value!r}")
    return v


def _rotation_quat(rotation: RotationLike, r: np.ndarray) -> Tensor:
    """(4,) float64 unit quaternion of ``rotation``: a quaternion as given (normalised), so that a turn and
    its inverse (the conjugate) undo each other bit-exactly; a matrix's from :func:`rotmat_to_quat`."""
    arr = np.asarray(rotation.detach().cpu().numpy() if isinstance(rotation, Tensor) else rotation, np.float64)
    if arr.shape == (4,):
        return torch.from_numpy(arr / np.linalg.norm(arr))
    return rotmat_to_quat(torch.from_numpy(r))


def _quat_multiply(a: Tensor, b: Tensor) -> Tensor:
    """Hamilton product ``a * b`` of (w, x, y, z) quaternions, broadcasting (..., 4)."""
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ], dim=-1)


def similarity_transform(
    splats: Splats,
    rotation: RotationLike | None = None,
    scale: float = 1.0,
    translation: Sequence[float] | Tensor = (0.0, 0.0, 0.0),
    pivot: Sequence[float] | Tensor = (0.0, 0.0, 0.0),
    mask: Tensor | None = None,
) -> Splats:
    """``splats`` (or the rows of ``mask``) mapped by ``x -> scale R (x - pivot) + pivot + translation``.

    Args:
        rotation: (3, 3) matrix or quaternion (w, x, y, z); None for no rotation.
        scale: uniform factor, finite and > 0.
        translation, pivot: 3-vectors in the scene's frame.
        mask: (N,) bool; None transforms every splat.
    """
    if not (math.isfinite(scale) and scale > 0):
        raise ValueError(f"scale factor must be finite and > 0, got {scale!r}")
    t, p = _vector(translation, "translation"), _vector(pivot, "pivot")
    r = None if rotation is None else as_rotation_matrix(rotation)
    if mask is not None:
        mask = torch.as_tensor(mask, device=splats.device)
        if mask.dtype != torch.bool or mask.shape != (len(splats),):
            raise ValueError(f"mask must be a bool tensor of shape ({len(splats)},), got {mask.dtype} "
                             f"{tuple(mask.shape)}")
    rows = slice(None) if mask is None else mask
    part = splats.tensors() if mask is None else {name: value[rows] for name, value in splats.tensors().items()}
    dev = splats.device
    x = part["means"].to(torch.float64) - p.to(dev)
    changed: dict[str, Tensor] = {}
    if r is not None:
        r64 = torch.from_numpy(r).to(dev)
        x = x @ r64.T
        changed["quats"] = _quat_multiply(_rotation_quat(rotation, r).to(dev), part["quats"].to(torch.float64))
        changed["sh"] = rotate_sh(part["sh"], r)
    changed["means"] = scale * x + (p + t).to(dev)
    if scale != 1.0:
        changed["log_scales"] = part["log_scales"].to(torch.float64) + math.log(scale)
    out = {}
    for name, value in changed.items():
        value = value.to(splats.dtype)
        if mask is None:
            out[name] = value
        else:
            full = getattr(splats, name).clone()
            full[rows] = value
            out[name] = full
    return splats.replace(**out)


def translate(splats: Splats, offset: Sequence[float] | Tensor, mask: Tensor | None = None) -> Splats:
    """``splats`` (or the rows of ``mask``) moved by ``offset`` (3,)."""
    _vector(offset, "offset")
    return similarity_transform(splats, translation=offset, mask=mask)


def rotate(splats: Splats, rotation: RotationLike, pivot: Sequence[float] | Tensor = (0.0, 0.0, 0.0),
           mask: Tensor | None = None) -> Splats:
    """``splats`` (or the rows of ``mask``) turned by ``rotation`` (matrix or quaternion) about ``pivot``."""
    return similarity_transform(splats, rotation=rotation, pivot=pivot, mask=mask)


def scale(splats: Splats, factor: float, pivot: Sequence[float] | Tensor = (0.0, 0.0, 0.0),
          mask: Tensor | None = None) -> Splats:
    """``splats`` (or the rows of ``mask``) scaled uniformly by ``factor`` (> 0) about ``pivot`` (3,): means
    and sizes together."""
    if not (math.isfinite(factor) and factor > 0):
        raise ValueError(f"scale factor must be finite and > 0, got {factor!r}")
    return similarity_transform(splats, scale=factor, pivot=pivot, mask=mask)
