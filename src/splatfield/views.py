"""Render a scene from a set of cameras into a folder: one PNG per view, the cameras and a contact sheet."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import torch

from .camera import Camera
from .imageio import contact_sheet, save_image
from .io.cameras import save_cameras
from .render import render
from .splats import Splats


@dataclass(frozen=True)
class RenderedViews:
    """What :func:`render_views` wrote."""

    images: list[Path]
    cameras: Path
    contact_sheet: Path


def render_views(
    splats: Splats,
    cameras: Sequence[Camera],
    out_dir: str | os.PathLike,
    background: Sequence[float] = (0.0, 0.0, 0.0),
    antialiased: bool = False,
    on_view: Callable[[int], None] | None = None,
) -> RenderedViews:
    """Render ``splats`` from every camera into ``out_dir`` (created): ``view_000.png`` ...,
    ``cameras.json`` (readable by :func:`splatfield.load_cameras`) and ``contact_sheet.png``.

    Every file is written atomically. ``on_view(i)`` is called after each view (progress).
    """
    if not cameras:
        raise ValueError("render_views needs at least one camera")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    images, paths = [], []
    for i, cam in enumerate(cameras):
        with torch.no_grad():
            rgb = render(splats, cam, background=background, antialiased=antialiased).rgb
        path = out / f"view_{i:03d}.png"
        save_image(rgb, path)
        images.append(rgb)
        paths.append(path)
        if on_view is not None:
            on_view(i)
    save_cameras(cameras, out / "cameras.json")
    sheet = out / "contact_sheet.png"
    save_image(contact_sheet(images, [c.name or f"view_{i}" for i, c in enumerate(cameras)]), sheet)
    return RenderedViews(paths, out / "cameras.json", sheet)
