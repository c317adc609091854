"""Typed errors raised by splatfield. The CLI prints their message without a traceback."""

from __future__ import annotations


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
