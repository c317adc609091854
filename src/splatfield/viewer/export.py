"""``export_html``: a scene as one self-contained HTML file (viser's static embedding: its client and the scene's
recorded messages in one page), to open in any browser without a server.

The page has no server to evaluate SH for a moving camera, so colours are those seen from the first orbit view
(the view the page opens on); the panel of the live viewer is not part of it.
"""

from __future__ import annotations

import os
from pathlib import Path

from .._atomic import atomic_write
from ..splats import Splats
from .app import ViewedScene, Viewer

MAX_EMBEDDED_SPLATS = 5_000_000  # the page holds 32 bytes per splat, base64'd: beyond this browsers struggle


def export_html(splats: Splats, path: str | os.PathLike, background: tuple[float, float, float] = (0.0, 0.0, 0.0),
                name: str = "scene") -> int:
    """Write ``splats`` as a standalone viewer page at ``path`` (atomically); returns the file's bytes."""
    if len(splats) > MAX_EMBEDDED_SPLATS:
        raise ValueError(f"{len(splats):,} splats are too many for one HTML page (at most {MAX_EMBEDDED_SPLATS:,}); "
                         "decimate the scene first (splatfield edit IN OUT --decimate N)")
    viewer = Viewer([ViewedScene(splats, name=name)], port=0, background=background)  # any free port
    try:
        html = viewer.server.get_scene_serializer().as_html()
    finally:
        viewer.stop()
    data = html.encode("utf-8")
    with atomic_write(Path(path)) as f:
        f.write(data)
    return len(data)

