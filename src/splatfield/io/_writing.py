"""What every writer does before it writes a byte: check the splats, and say what its format drops."""

from __future__ import annotations

import os
import warnings

import torch

from ..errors import DataLossWarning
from ..splats import Splats


def checked_for_writing(splats: Splats, sh_degree: int | None = None) -> Splats:
    """``splats`` detached, on the CPU, as float32 and (if given) at ``sh_degree``, validated.

    Every format stores at most float32 precision, so the float32 copy is what gets written: checking it
    also catches float64 values beyond float32's range (they become inf). Writers call this before they
    open the target, so a rejected scene leaves an existing file untouched.

    Raises:
        SplatValidationError: NaN anywhere, +-inf outside ``opacity_logits`` or zero-length quaternions,
            naming each bad field and how many splats it affects (see :meth:`Splats.validate`).
    """
    s = splats.detach().to("cpu", torch.float32)
    if sh_degree is not None:
        s = s.with_sh_degree(sh_degree)
    return s.validate()


def warn_extras_dropped(splats: Splats, path: str | os.PathLike, format_name: str) -> None:
    """One :class:`DataLossWarning` naming every ``splats.extras`` column, for a format that cannot store them.

    Only graphdeco PLY stores extras; the other writers call this, so each write warns once.
    """
    if splats.extras:
        # stacklevel 3: the warning points at whoever called the writer, not at the writer
        warnings.warn(f"{os.fspath(path)}: {format_name} cannot store per-splat extras; dropped: "
                      f"{', '.join(splats.extras)}", DataLossWarning, stacklevel=3)
