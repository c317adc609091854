"""What every writer does before it writes a byte: check the splats, and say what its format drops."""

from __future__ import annotations

import os
import warnings

import torch

from .._atomic import atomic_write
from ..errors import DataLossWarning, SplatValidationError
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


# Rows that streaming readers decode and writers encode at a time inside one chunk: their float64
# temporaries (about 1 kB per splat at SH 3) then stay near 64 MB whatever the chunk size. A multiple of
# 256, the compressed PLY chunk, so that blocks never split one of its chunks.
SUB_BLOCK = 1 << 16


def check_range(start: int, stop: int | None, count: int) -> tuple[int, int]:
    """(start, stop) of a range of splats of a file of ``count``, ``stop`` None meaning the end; ValueError
    outside ``0 <= start <= stop <= count``."""
    stop = count if stop is None else stop
    if not 0 <= start <= stop <= count:
        raise ValueError(f"splat range {start}:{stop} is outside the file's 0:{count}")
    return start, stop


def in_blocks(n: int, decode) -> Splats:
    """``decode(start, stop)`` over rows ``0..n`` in blocks of :data:`SUB_BLOCK`, concatenated."""
    if n <= SUB_BLOCK:
        return decode(0, n)
    return Splats.concat([decode(start, min(n, start + SUB_BLOCK)) for start in range(0, n, SUB_BLOCK)])


class ChunkedWriter:
    """What every streaming writer shares: an atomic target, a splat count given up front, append / close.

    Subclasses write each checked chunk in :meth:`_write` and finish the file in :meth:`_finish`. The target
    appears only when :meth:`close` finds exactly ``count`` splats written; an exception inside ``with`` (or
    :meth:`abort`) leaves no file behind and an existing target untouched.
    """

    def __init__(self, path: str | os.PathLike, count: int, sh_degree: int | None = None) -> None:
        if count < 0:
            raise ValueError(f"count must be >= 0, got {count}")
        self.path, self.count, self.sh_degree = os.fspath(path), count, sh_degree
        self.written = 0
        self._target = atomic_write(self.path)
        self._file = self._target.__enter__()

    def append(self, splats: Splats) -> None:
        """Write the next chunk (any device or floating dtype; validated as the whole-file writer validates)."""
        if self._file is None:
            raise ValueError(f"{self.path}: the writer is closed")
        s = checked_for_writing(splats, self.sh_degree)
        if self.sh_degree is None:
            self.sh_degree = s.sh_degree
        if self.written + len(s) > self.count:
            raise SplatValidationError(f"{self.path}: more than the {self.count} splats announced")
        self._write(s)
        self.written += len(s)

    def close(self) -> None:
        """Finish the file and move it into place; raises if not exactly ``count`` splats were written."""
        if self._file is None:
            return
        try:
            if self.written != self.count:
                raise SplatValidationError(f"{self.path}: {self.written} splats written, {self.count} announced")
            self._finish()
        except BaseException as e:
            self.abort(e)
            raise
        self._file = None
        self._target.__exit__(None, None, None)

    def abort(self, error: BaseException | None = None) -> None:
        """Drop the unfinished file (the target is left as it was)."""
        if self._file is None:
            return
        self._file = None
        error = error or RuntimeError("aborted")
        self._target.__exit__(type(error), error, error.__traceback__)

    def _write(self, splats: Splats) -> None:
        raise NotImplementedError

    def _finish(self) -> None:
        """Called once every splat is written, before the file moves into place."""

    def __enter__(self) -> ChunkedWriter:
        return self

    def __exit__(self, kind, error, tb) -> None:
        if kind is None:
            self.close()
        else:
            self.abort(error)
