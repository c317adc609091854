"""Writing images: PNGs (atomic), contact sheets, side-by-side strips and error maps."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence

import numpy as np
import torch
from PIL import Image, ImageDraw

from ._atomic import atomic_write


def to_uint8(image: torch.Tensor | np.ndarray) -> np.ndarray:
    """(H, W, 3) or (H, W) float image in [0, 1] -> uint8 array (values clipped, NaN -> 0)."""
    arr = image.detach().cpu().numpy() if isinstance(image, torch.Tensor) else np.asarray(image)
    arr = np.nan_to_num(arr.astype(np.float32), nan=0.0)
    return (np.clip(arr, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def save_image(image: torch.Tensor | np.ndarray, path: str | os.PathLike) -> None:
    """Save a float image in [0, 1] (H, W, 3) / (H, W) or a uint8 array as PNG, atomically."""
    arr = np.asarray(image) if isinstance(image, np.ndarray) and image.dtype == np.uint8 else to_uint8(image)
    with atomic_write(path, "wb") as f:
        Image.fromarray(arr).save(f, format="PNG")


def read_image(path: str | os.PathLike) -> torch.Tensor:
    """Read an image file as a float (H, W, 3) tensor in [0, 1]."""
    with Image.open(path) as im:
        return torch.from_numpy(np.asarray(im.convert("RGB"), dtype=np.float32) / 255.0)


def contact_sheet(
    images: Sequence[torch.Tensor | np.ndarray],
    labels: Sequence[str] | None = None,
    columns: int | None = None,
    max_tile_width: int = 320,
) -> np.ndarray:
    """Tile images (each (H, W, 3) float or uint8) into one uint8 grid with optional labels."""
    if not images:
        raise ValueError("contact_sheet needs at least one image")
    tiles = [Image.fromarray(im if isinstance(im, np.ndarray) and im.dtype == np.uint8 else to_uint8(im))
             for im in images]
    w0, h0 = tiles[0].size
    scale = min(1.0, max_tile_width / w0)
    tw, th = max(1, round(w0 * scale)), max(1, round(h0 * scale))
    cols = columns or math.ceil(math.sqrt(len(tiles)))
    rows = math.ceil(len(tiles) / cols)
    label_h = 14 if labels else 0
    sheet = Image.new("RGB", (cols * tw, rows * (th + label_h)), (24, 24, 24))
    draw = ImageDraw.Draw(sheet)
    for i, tile in enumerate(tiles):
        r, c = divmod(i, cols)
        x, y = c * tw, r * (th + label_h)
        sheet.paste(tile.resize((tw, th), Image.Resampling.BILINEAR), (x, y + label_h))
        if labels:
            draw.text((x + 3, y + 1), labels[i], fill=(230, 230, 230))
    return np.asarray(sheet)


def error_map(a: torch.Tensor, b: torch.Tensor, max_error: float = 0.25) -> np.ndarray:
    """False-colour map of the per-pixel mean absolute difference of two (H, W, 3) images (uint8)."""
    err = (a.detach().cpu().float() - b.detach().cpu().float()).abs().mean(-1).numpy() / max_error
    err = np.clip(err, 0.0, 1.0)
    # a perceptually ordered black-red-yellow-white ramp
    rgb = np.stack([np.clip(3 * err, 0, 1), np.clip(3 * err - 1, 0, 1), np.clip(3 * err - 2, 0, 1)], -1)
    return to_uint8(rgb)


def save_label_image(labels: torch.Tensor | np.ndarray, path: str | os.PathLike) -> None:
    """Save an (H, W) integer label image as a PNG of the label values, atomically: 8-bit grey when every value
    fits in 0..255, else 16-bit; negative values (background, unknown) are stored as 0."""
    lab = np.asarray(labels.cpu().numpy() if isinstance(labels, torch.Tensor) else labels)
    if lab.ndim != 2 or not np.issubdtype(lab.dtype, np.integer):
        raise ValueError(f"a label image is (H, W) integers, got {lab.dtype} {lab.shape}")
    lab = np.maximum(lab.astype(np.int64), 0)
    if lab.size and lab.max() > 65535:
        raise ValueError(f"label {int(lab.max())} does not fit a 16-bit PNG (0..65535)")
    image = Image.fromarray(lab.astype(np.uint8)) if not lab.size or lab.max() < 256 else \
        Image.fromarray(lab.astype(np.uint16))
    with atomic_write(path, "wb") as f:
        image.save(f, format="PNG")


def read_label_image(path: str | os.PathLike) -> np.ndarray:
    """Read a label image (a segmentation mask) as (H, W) int64 label values.

    Grey (8 / 16 / 32-bit), bilevel and palette PNGs give their stored values (a palette image's indices). A
    colour image whose channels are equal gives its grey value; any other colour image gives each colour its
    24-bit value r * 65536 + g * 256 + b, the same in every image (black stays 0). Alpha is ignored.
    """
    with Image.open(path) as im:
        if im.mode in ("1", "L", "P", "I", "I;16", "I;16B", "I;16L", "I;16N"):
            return np.asarray(im).astype(np.int64)
        rgb = np.asarray(im.convert("RGB")).astype(np.int64)
    if (rgb[..., 0] == rgb[..., 1]).all() and (rgb[..., 1] == rgb[..., 2]).all():
        return rgb[..., 0]
    return (rgb[..., 0] << 16) | (rgb[..., 1] << 8) | rgb[..., 2]
