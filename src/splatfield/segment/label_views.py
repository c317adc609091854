"""Writing a labelled scene's label images from a set of cameras: raw label PNGs (usable as masks again) and
colour-coded overlays on the renders."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import torch

from ..camera import Camera
from ..imageio import contact_sheet, save_image, save_label_image
from ..render import render
from ..splats import Splats
from .masks import image_stem
from .overlay import overlay
from .render_labels import render_labels


@dataclass(frozen=True)
class LabelViews:
    """What :func:`write_label_views` wrote."""

    labels: list[Path]
    overlays: list[Path]
    sheet: Path


def write_label_views(
    splats: Splats,
    cameras: Sequence[Camera],
    out_dir: str | os.PathLike,
    background: Sequence[float] = (0.0, 0.0, 0.0),
    on_view: Callable[[int], None] | None = None,
) -> LabelViews:
    """For every camera: ``labels/<image name>.png`` (the label values, background 0: see
    :func:`~splatfield.imageio.save_label_image`; named after the camera's image, or ``view_NNN``, so that
    ``splatfield segment --masks out/labels`` reads them back) and ``overlay_NNN.png`` (the render tinted with
    each label's colour), then ``labels_sheet.png`` with every overlay. Views whose image names are missing or
    not unique are numbered instead. Needs ``splats.extras["label"]``.
    """
    if not cameras:
        raise ValueError("write_label_views needs at least one camera")
    if "label" not in splats.extras:
        raise ValueError(f"the scene has no labels (extras['label']; it has {sorted(splats.extras) or 'no extras'}); "
                         "label it with `splatfield segment` first")
    out = Path(out_dir)
    (out / "labels").mkdir(parents=True, exist_ok=True)
    stems = [image_stem(c.name) if c.name else "" for c in cameras]
    if "" in stems or len(set(stems)) < len(stems):  # unnamed or clashing names: number the views instead
        stems = [f"view_{i:03d}" for i in range(len(cameras))]
    label_paths, overlay_paths, tiles = [], [], []
    for i, (cam, stem) in enumerate(zip(cameras, stems, strict=True)):
        image = render_labels(splats, cam)
        with torch.no_grad():
            rgb = render(splats, cam, background=background).rgb
        label_path = out / "labels" / f"{stem}.png"
        save_label_image(image, label_path)
        tinted = overlay(rgb, image)
        overlay_path = out / f"overlay_{i:03d}.png"
        save_image(tinted, overlay_path)
        label_paths.append(label_path)
        overlay_paths.append(overlay_path)
        tiles.append(tinted)
        if on_view is not None:
            on_view(i)
    sheet = out / "labels_sheet.png"
    save_image(contact_sheet(tiles, [c.name or f"view_{i}" for i, c in enumerate(cameras)]), sheet)
    return LabelViews(label_paths, overlay_paths, sheet)
