"""Line plots drawn with PIL (no plotting library needed): for study curves such as PSNR against noise."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
from PIL import Image, ImageDraw

from .palette import PALETTE


def _nice_ticks(lo: float, hi: float, target: int = 6) -> list[float]:
    """Round tick values (1, 2, 5 x 10^k steps) covering [lo, hi]."""
    if not math.isfinite(lo) or not math.isfinite(hi):
        return [0.0, 1.0]
    if hi - lo < 1e-12:
        lo, hi = lo - 0.5, hi + 0.5
    raw = (hi - lo) / target
    mag = 10 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 5, 10) if m * mag >= raw)
    first = math.floor(lo / step) * step
    ticks = []
    v = first
    while v <= hi + 1e-9 * step:
        ticks.append(round(v, 10))
        v += step
    if ticks[-1] < hi:
        ticks.append(round(v, 10))
    return ticks


def line_plot(
    x: Sequence[float],
    series: Mapping[str, Sequence[float]],
    title: str = "",
    xlabel: str = "",
    ylabel: str = "",
    size: tuple[int, int] = (640, 420),
) -> np.ndarray:
    """A line plot with markers, axes, ticks, grid and legend, drawn with PIL.

    Args:
        x: (T,) x values shared by every series.
        series: name -> (T,) y values (non-finite values are skipped).
        size: (width, height) in pixels.

    Returns:
        (H, W, 3) uint8 image.
    """
    return xy_plot({name: (x, vals) for name, vals in series.items()}, title, xlabel, ylabel, size)


def xy_plot(
    series: Mapping[str, tuple[Sequence[float], Sequence[float]]],
    title: str = "",
    xlabel: str = "",
    ylabel: str = "",
    size: tuple[int, int] = (640, 420),
) -> np.ndarray:
    """Like :func:`line_plot`, but every series has x values of its own (a one-point series is a marker),
    e.g. rate-distortion curves beside single operating points.

    Args:
        series: name -> ((T,) x values, (T,) y values); points with a non-finite coordinate are skipped.

    Returns:
        (H, W, 3) uint8 image.
    """
    w, h = size
    img = Image.new("RGB", (w, h), (255, 255, 255))
    draw = ImageDraw.Draw(img)
    left, right, top, bottom = 64, 16, 30, 46
    finite = [(float(a), float(b)) for xs, ys in series.values() for a, b in zip(xs, ys, strict=True)
              if math.isfinite(float(a)) and math.isfinite(float(b))]
    yticks = _nice_ticks(min((b for _, b in finite), default=0.0), max((b for _, b in finite), default=1.0))
    xticks = _nice_ticks(min((a for a, _ in finite), default=0.0), max((a for a, _ in finite), default=1.0))
    x0, x1, y0, y1 = xticks[0], xticks[-1], yticks[0], yticks[-1]

    def px(xv: float, yv: float) -> tuple[float, float]:
        return (left + (xv - x0) / (x1 - x0) * (w - left - right),
                h - bottom - (yv - y0) / (y1 - y0) * (h - top - bottom))

    for t in yticks:
        _, yy = px(x0, t)
        draw.line([(left, yy), (w - right, yy)], fill=(228, 228, 228))
        label = f"{t:g}"
        draw.text((left - 6 - 6 * len(label), yy - 6), label, fill=(40, 40, 40))
    for t in xticks:
        xx, _ = px(t, y0)
        draw.line([(xx, top), (xx, h - bottom)], fill=(228, 228, 228))
        label = f"{t:g}"
        draw.text((xx - 3 * len(label), h - bottom + 6), label, fill=(40, 40, 40))
    draw.rectangle([left, top, w - right, h - bottom], outline=(40, 40, 40))
    draw.text((left, 8), title, fill=(0, 0, 0))
    draw.text(((w + left - right) / 2 - 3 * len(xlabel), h - 20), xlabel, fill=(0, 0, 0))
    # vertical y label: draw horizontally on its own image, then rotate
    if ylabel:
        tag = Image.new("RGB", (6 * len(ylabel) + 4, 12), (255, 255, 255))
        ImageDraw.Draw(tag).text((2, 0), ylabel, fill=(0, 0, 0))
        tag = tag.rotate(90, expand=True)
        img.paste(tag, (4, int((h - bottom + top) / 2 - tag.size[1] / 2)))
    # the legend sits at the top right, wide enough for its longest name (6 px per character)
    legend_x = w - right - max(120, 6 * max((len(n) for n in series), default=0) + 30)
    for i, (name, (xs, vals)) in enumerate(series.items()):
        colour = tuple(int(255 * c) for c in PALETTE[i % len(PALETTE)])
        pts = [px(float(a), float(b)) for a, b in zip(xs, vals, strict=True)
               if math.isfinite(float(a)) and math.isfinite(float(b))]
        if len(pts) > 1:
            draw.line(pts, fill=colour, width=2)
        for xx, yy in pts:
            draw.ellipse([xx - 3, yy - 3, xx + 3, yy + 3], fill=colour)
        ly = top + 8 + 16 * i
        draw.line([(legend_x, ly + 6), (legend_x + 20, ly + 6)], fill=colour, width=2)
        draw.text((legend_x + 26, ly), name, fill=(0, 0, 0))
    return np.asarray(img)
