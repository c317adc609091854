"""Splat file formats. One module per format, each with ``read(path, **options) -> Splats`` and
``write(splats, path, **options)`` (atomic); :func:`load` and :func:`save` pick the module.

Formats: ``ply`` (graphdeco-inria), ``compressed_ply`` (SuperSplat / PlayCanvas), ``spz`` (Niantic),
``splat`` (antimatter15), ``sog`` (PlayCanvas SOG v2: a ``.sog`` bundle or a folder's ``meta.json``),
``sfz`` (splatfield's compressed format; the codec is in splatfield.compress).

Scenes larger than memory: :mod:`splatfield.io.streaming` (PLY, compressed PLY and SPZ, a chunk at a time).
"""

from .dispatch import FORMATS, FileInfo, detect_format, file_info, format_from_name, load, output_format, save

__all__ = ["FORMATS", "FileInfo", "load", "save", "detect_format", "file_info", "format_from_name", "output_format"]
