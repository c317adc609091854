"""Evaluation of a fitted scene against the photos: PSNR, SSIM and LPIPS per view and their means, on the test
split, the training split or all views (the evaluation 3DGS papers report)."""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import torch
from torch import Tensor

from ..metrics import psnr, ssim
from ..render import render
from ..splats import Splats
from .config import FitConfig
from .dataset import Dataset, split_views
from .images import ViewImages
from .init import WorldFrame

SPLITS = ("test", "train", "all")


@dataclass
class ViewScore:
    name: str
    psnr: float
    ssim: float
    lpips: float | None


@dataclass
class EvalResult:
    """Per-view scores and their means (``lpips`` None when its weights are not installed).

    ``images`` holds (photo, render) pairs when the evaluation was asked to keep them.
    """

    split: str
    width: int
    height: int
    views: list[ViewScore]
    images: list[tuple[Tensor, Tensor]] = field(default_factory=list, repr=False)

    def _mean(self, key: str) -> float | None:
        vals = [getattr(v, key) for v in self.views]
        if not vals or any(v is None for v in vals):
            return None
        return float(sum(vals) / len(vals))

    @property
    def psnr(self) -> float | None:
        return self._mean("psnr")

    @property
    def ssim(self) -> float | None:
        return self._mean("ssim")

    @property
    def lpips(self) -> float | None:
        return self._mean("lpips")

    def to_dict(self) -> dict:
        return {"split": self.split, "width": self.width, "height": self.height, "psnr": self.psnr,
                "ssim": self.ssim, "lpips": self.lpips, "views": [vars(v) for v in self.views]}


def _lpips_fn() -> Callable[[Tensor, Tensor], Tensor] | None:
    from ..metrics import LPIPSWeightsNotFound, lpips

    try:
        lpips(torch.zeros(32, 32, 3), torch.zeros(32, 32, 3))
    except LPIPSWeightsNotFound as e:
        warnings.warn(f"LPIPS not measured: {e}", stacklevel=3)
        return None
    return lpips


def split_indices(dataset: Dataset, config: FitConfig, split: str) -> tuple[list[int], list[int]]:
    """(views of ``split``, training views) under ``config``'s split options."""
    if split not in SPLITS:
        raise ValueError(f"split must be one of {', '.join(SPLITS)}, got {split!r}")
    train, test = split_views(dataset, config.test_every, config.test_views)
    chosen = {"test": test, "train": train, "all": list(range(len(dataset)))}[split]
    return chosen, train


@torch.no_grad()
def render_views(splats: Splats, images: ViewImages, frame: WorldFrame, views: Sequence[int],
                 background: Sequence[float]) -> list[tuple[Tensor, Tensor]]:
    """(photo, render) of each view at the training resolution; ``splats`` in the fitting frame."""
    out = []
    for i in views:
        cam = frame.camera(images.camera(i))
        rgb = render(splats, cam, background=tuple(background)).rgb.clamp(0, 1).float().cpu()
        out.append((images.target(i, background), rgb))
    return out


def score_views(pairs: Sequence[tuple[Tensor, Tensor]], names: Sequence[str], split: str,
                with_lpips: bool = True, keep_images: bool = False) -> EvalResult:
    """Scores of (photo, render) pairs."""
    lp = _lpips_fn() if with_lpips else None
    scores = []
    for name, (photo, rgb) in zip(names, pairs, strict=True):
        scores.append(ViewScore(name, float(psnr(rgb, photo)), float(ssim(rgb, photo)),
                                float(lp(rgb, photo)) if lp else None))
    h, w = (pairs[0][0].shape[:2]) if pairs else (0, 0)
    return EvalResult(split, int(w), int(h), scores, list(pairs) if keep_images else [])


def evaluate(splats: Splats, dataset: Dataset, config: FitConfig | None = None, split: str = "test",
             with_lpips: bool = True, keep_images: bool = False) -> EvalResult:
    """Render ``splats`` (in the dataset's world frame) from the views of ``split`` and score them against the
    photos, at the resolution, split and background ``config`` gives (the fit's defaults when None).

    Photos with alpha are composited over the background (black for "random"), as the render is. Renders are
    made in the fitting frame (:class:`~splatfield.fit.init.WorldFrame` of the training cameras), so that
    the renderer's near plane means what it meant in training.
    """
    config = config or FitConfig()
    views, train = split_indices(dataset, config, split)
    if not views:
        raise ValueError(f"the {split} split is empty (test_every={config.test_every})")
    downscale, max_side = config.resolution()
    images = ViewImages(dataset, downscale, max_side)
    frame = WorldFrame.of_cameras([dataset.cameras[i] for i in train])
    bg = config.background_colour() or (0.0, 0.0, 0.0)
    pairs = render_views(frame.splats_from_world(splats.to("cpu", torch.float32)), images, frame, views, bg)
    return score_views(pairs, [dataset.cameras[i].name for i in views], split, with_lpips, keep_images)
