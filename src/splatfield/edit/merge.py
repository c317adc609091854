"""Merging scenes into one: SH degrees reconciled, extras columns aligned.

Convention:
    - The result holds every input's splats, in input order; SH of lower degree is zero-padded to the
      highest degree (a zero band adds no colour, so each scene renders as before).
    - Extras: the union of the inputs' columns, in order of first appearance. Where a scene lacks a column,
      its rows get ``fill[name]`` if given, else a missing-value marker: NaN for floating columns, -1 for
      signed integers (the usual "unlabelled"); an unsigned or bool column needs an explicit fill. A column
      whose dtypes differ between scenes takes their promoted dtype (``torch.promote_types``); its per-splat
      shape must agree.
    - ``source``: the name of an extras column (int64) to add with the index of the scene each splat came
      from; None adds none.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import torch
from torch import Tensor

from ..errors import SplatValidationError
from ..splats import Splats


def _missing_value(name: str, dtype: torch.dtype, fill: Mapping[str, float | int | bool]) -> float | int | bool:
    if name in fill:
        return fill[name]
    if dtype.is_floating_point or dtype.is_complex:
        return float("nan")
    if dtype != torch.bool and torch.iinfo(dtype).min < 0:
        return -1
    raise ValueError(f"extras column {name!r} ({dtype}) is missing from some scenes and has no missing-value "
                     f"marker; give one with fill={{{name!r}: ...}}")


def merge(scenes: Sequence[Splats], fill: Mapping[str, float | int | bool] | None = None,
          source: str | None = None) -> Splats:
    """One scene holding every splat of ``scenes`` (see the module's convention)."""
    if len(scenes) == 0:
        raise ValueError("merge needs at least one scene")
    fill = {} if fill is None else dict(fill)
    columns: dict[str, tuple[torch.dtype, tuple[int, ...]]] = {}
    for i, scene in enumerate(scenes):
        for name, col in scene.extras.items():
            if name not in columns:
                columns[name] = (col.dtype, tuple(col.shape[1:]))
                continue
            dtype, shape = columns[name]
            if tuple(col.shape[1:]) != shape:
                raise SplatValidationError(f"merge: extras[{name!r}] has {tuple(col.shape[1:])} values per splat in "
                                           f"scene {i} but {shape} in an earlier one")
            columns[name] = (torch.promote_types(dtype, col.dtype), shape)
    aligned = []
    for scene in scenes:
        extras: dict[str, Tensor] = {}
        for name, (dtype, shape) in columns.items():
            if name in scene.extras:
                extras[name] = scene.extras[name].to(dtype)
            else:
                extras[name] = torch.full((len(scene), *shape), _missing_value(name, dtype, fill), dtype=dtype,
                                          device=scene.device)
        aligned.append(scene.replace(extras=extras))
    if source is not None:
        if source in columns:
            raise ValueError(f"source column {source!r} already is an extras column of the scenes")
        aligned = [s.with_extras(**{source: torch.full((len(s),), i, dtype=torch.int64, device=s.device)})
                   for i, s in enumerate(aligned)]
    return Splats.concat(aligned)
