"""The photos at the training resolution, read lazily and cached, with their backgrounds and coarser levels.

Convention:
    - Images are float32 (H, W, 3) tensors in [0, 1], channel last as the renderer outputs them.
    - A photo with an alpha channel is kept premultiplied (colour x alpha) with its alpha, so that
      downscaling averages it correctly; its target is ``premultiplied + (1 - alpha) * background``.
    - The cache holds the training resolution as 8-bit (a quarter of float32's memory: 300 photos at 640x427
      take 0.25 GB) and the coarser levels, which are small, as float32.
    - Level ``l`` halves the training resolution ``l`` times (area averaging); its camera is the training
      camera resized to that image size, so both cover the same field of view.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from ..camera import Camera
from ..errors import SplatfieldError
from .dataset import Dataset


class ImageReadError(SplatfieldError, OSError):
    """A photo of the dataset cannot be read, or its size disagrees with its camera."""


def training_size(width: int, height: int, downscale: float | None = None,
                  max_side: int | None = None) -> tuple[int, int]:
    """The (width, height) photos of ``width`` x ``height`` are trained at: divided by ``downscale``, or
    scaled so that the longer side is at most ``max_side`` (never up); both None keeps the size."""
    if downscale is not None and max_side is not None:
        raise ValueError("give downscale or max_side, not both")
    factor = 1.0
    if downscale is not None:
        if not (downscale >= 1 and math.isfinite(downscale)):
            raise ValueError(f"downscale must be >= 1, got {downscale}")
        factor = float(downscale)
    elif max_side is not None:
        if max_side < 16:
            raise ValueError(f"max_side must be at least 16 pixels, got {max_side}")
        factor = max(1.0, max(width, height) / max_side)
    return max(1, round(width / factor)), max(1, round(height / factor))


def level_size(width: int, height: int, level: int) -> tuple[int, int]:
    """Image size at ``level`` (each level halves the previous one, rounding down, at least 1 pixel)."""
    for _ in range(level):
        width, height = max(1, width // 2), max(1, height // 2)
    return width, height


def _area_resize(image: Tensor, width: int, height: int) -> Tensor:
    """(H, W, C) -> (height, width, C) by area averaging (exact box filter for integer factors)."""
    if image.shape[0] == height and image.shape[1] == width:
        return image
    x = image.permute(2, 0, 1)[None]
    return F.interpolate(x, size=(height, width), mode="area")[0].permute(1, 2, 0).contiguous()


@dataclass
class _Entry:
    rgb: Tensor  # (H, W, 3) uint8 at level 0, else float32; premultiplied when alpha is not None
    alpha: Tensor | None  # (H, W), the same dtype

    def floats(self) -> tuple[Tensor, Tensor | None]:
        if self.rgb.dtype != torch.uint8:
            return self.rgb, self.alpha
        return self.rgb.float() / 255, None if self.alpha is None else self.alpha.float() / 255


class ViewImages:
    """Lazy, cached photos of some views of a dataset at one training resolution.

    Args:
        dataset: the views.
        downscale / max_side: the training resolution (see :func:`training_size`).
    """

    def __init__(self, dataset: Dataset, downscale: float | None = None, max_side: int | None = None) -> None:
        self.dataset = dataset
        self.downscale, self.max_side = downscale, max_side
        self.cameras = [c.resized(*training_size(c.width, c.height, downscale, max_side)) for c in dataset.cameras]
        self._cache: dict[tuple[int, int], _Entry] = {}

    def camera(self, i: int, level: int = 0) -> Camera:
        """View ``i``'s camera at ``level``."""
        cam = self.cameras[i]
        return cam if level == 0 else cam.resized(*level_size(cam.width, cam.height, level))

    def _read(self, i: int) -> _Entry:
        from PIL import Image, UnidentifiedImageError

        path, full, cam = self.dataset.image_paths[i], self.dataset.cameras[i], self.cameras[i]
        try:
            with Image.open(path) as im:
                if im.size != (full.width, full.height):
                    raise ImageReadError(f"{path}: the image is {im.size[0]}x{im.size[1]} but its camera says "
                                         f"{full.width}x{full.height}")
                has_alpha = im.mode in ("RGBA", "LA", "PA") or (im.mode == "P" and "transparency" in im.info)
                arr = np.asarray(im.convert("RGBA" if has_alpha else "RGB"))
        except (OSError, UnidentifiedImageError) as e:
            if isinstance(e, ImageReadError):
                raise
            raise ImageReadError(f"{path}: cannot read the image ({e})") from None
        if arr.dtype != np.uint8:  # 16-bit photos
            arr = (arr / np.iinfo(arr.dtype).max * 255).round().astype(np.uint8)
        img = torch.from_numpy(arr.astype(np.float32) / 255.0)
        if has_alpha:
            alpha = img[..., 3:]
            img = torch.cat([img[..., :3] * alpha, alpha], -1)
        img = (_area_resize(img, cam.width, cam.height) * 255).round().to(torch.uint8)
        return _Entry(img[..., :3].contiguous(), img[..., 3].contiguous() if has_alpha else None)

    def _entry(self, i: int, level: int) -> _Entry:
        key = (i, level)
        if key not in self._cache:
            if level == 0:
                self._cache[key] = self._read(i)
            else:
                rgb, alpha = self._entry(i, 0).floats()
                w, h = level_size(self.cameras[i].width, self.cameras[i].height, level)
                alpha = None if alpha is None else _area_resize(alpha[..., None], w, h)[..., 0]
                self._cache[key] = _Entry(_area_resize(rgb, w, h), alpha)
        return self._cache[key]

    def has_alpha(self, i: int) -> bool:
        return self._entry(i, 0).alpha is not None

    def target(self, i: int, background: Sequence[float] | Tensor, level: int = 0) -> Tensor:
        """View ``i``'s photo at ``level`` over ``background`` (which only shows through an alpha channel)."""
        rgb, alpha = self._entry(i, level).floats()
        if alpha is None:
            return rgb
        bg = torch.as_tensor(background, dtype=torch.float32)
        return rgb + (1 - alpha)[..., None] * bg

    def alpha(self, i: int, level: int = 0) -> Tensor | None:
        """View ``i``'s alpha at ``level`` (None for a photo without one)."""
        return self._entry(i, level).floats()[1]

    def preload(self, indices: Sequence[int], levels: Sequence[int] = (0,)) -> None:
        """Read (and cache) the given views now, e.g. to fail on a bad photo before a long run starts."""
        for i in indices:
            for level in levels:
                self._entry(i, level)


def uniform_background(images: ViewImages, indices: Sequence[int], colour: Sequence[float],
                       tolerance: float = 0.08, fraction: float = 0.9) -> bool:
    """Whether the photos show ``colour`` around their borders (at least ``fraction`` of the border pixels
    within ``tolerance`` in every channel, in ``fraction`` of the views): then a pixel of that colour is
    background, and the silhouettes can carve the scene's visual hull."""
    bg = torch.as_tensor(colour, dtype=torch.float32)
    hits = 0
    for i in indices:
        alpha = images.alpha(i, 0)
        if alpha is not None:
            hits += 1  # a photo with alpha has its silhouette already
            continue
        img = images.target(i, colour, 0)
        border = torch.cat([img[0], img[-1], img[:, 0], img[:, -1]])
        close = ((border - bg).abs() <= tolerance).all(-1).float().mean()
        hits += bool(close >= fraction)
    return hits >= fraction * len(indices)


def silhouette(images: ViewImages, i: int, colour: Sequence[float], level: int = 0,
               tolerance: float = 0.08) -> Tensor:
    """(H, W) bool foreground of view ``i``: alpha > 0.5, or else pixels unlike the background ``colour``."""
    alpha = images.alpha(i, level)
    if alpha is not None:
        return alpha > 0.5
    img = images.target(i, colour, level)
    return ((img - torch.as_tensor(colour, dtype=torch.float32)).abs() > tolerance).any(-1)

