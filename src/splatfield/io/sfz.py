"""splatfield's own compressed format ``.sfz`` (docs/FORMAT-SFZ.md); the codec lives in splatfield.compress.

Writing runs the compressor at a preset (default "balanced": the smallest file whose decoded scene is within
the preset's PSNR / LPIPS of the input on compare's default views); reading decodes stream by stream.
"""

from __future__ import annotations

import os
from typing import Any

from ..splats import Splats
from ._writing import checked_for_writing


def read(path: str | os.PathLike) -> Splats:
    """Decode an .sfz file. Raises SplatFormatError (naming the bad stream) for corrupt or truncated files."""
    from ..compress.pipeline import decode

    return decode(str(path))


def write(splats: Splats, path: str | os.PathLike, preset: str = "balanced", **options: Any) -> None:
    """Compress ``splats`` into ``path`` atomically; options as :func:`splatfield.compress.pipeline.compress`."""
    from ..compress.pipeline import compress
    from ..compress.pipeline import write as write_result

    s = checked_for_writing(splats)
    write_result(compress(s, preset=preset, **options), str(path))


def read_header(path: str | os.PathLike):
    """The checked container header (count, SH degree, settings, streams) without decoding any stream."""
    from ..compress.container import read_header_of

    return read_header_of(path)
