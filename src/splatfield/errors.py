"""Typed errors raised by splatfield. The CLI prints their message without a traceback."""

from __future__ import annotations


def one_line(e: BaseException | str) -> str:
    """An error's message on one line (an OS error as ``FILE: reason``, not ``[Errno 2] ...: 'FILE'``), or
    its type's name when it has no message."""
    if isinstance(e, OSError) and e.strerror and e.filename is not None:
        e = f"{e.filename}: {e.strerror}"
    text = " ".join(str(e).split())
    return text or type(e).__name__


class SplatfieldError(Exception):
    """Base class of every error splatfield raises on purpose."""


class SplatFormatError(SplatfieldError, ValueError):
    """A file is not a valid splat file of the format it claims to be (bad magic, truncated, ...)."""


class SplatValidationError(SplatfieldError, ValueError):
    """A `Splats` object has inconsistent shapes or non-finite values."""


class CameraFormatError(SplatfieldError, ValueError):
    """A camera file (COLMAP, transforms.json, splatfield JSON) cannot be read."""


class ModelFileError(SplatfieldError, ValueError):
    """A VAE model file cannot be used: not a safetensors file (or cut short), not a splatfield model, or
    weights that do not fit the architecture its metadata describes."""


class ConfigMismatchError(SplatfieldError, ValueError):
    """A training config does not fit what the run continues from: the ``init`` model's architecture, or
    the saved config of the run being resumed."""


class FormatRangeError(SplatfieldError, ValueError):
    """Valid splats hold values the target format cannot store (e.g. SPZ positions beyond its fixed point)."""


class LatentsFormatError(SplatfieldError, ValueError):
    """A file is not a latents file as `Latents.save` writes it (not an .npz, missing or malformed arrays)."""


class LatentsModelError(SplatfieldError, ValueError):
    """Latents were written by another model than the codec asked to decode them."""


class SplatfieldWarning(UserWarning):
    """Base class of the warnings splatfield issues on purpose. The CLI prints each on one line."""


class DataLossWarning(SplatfieldWarning):
    """Data was dropped because a format cannot hold it (e.g. SH bands above degree 0 written to .splat)."""
