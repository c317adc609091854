"""Tests of splatfield.plots."""

from __future__ import annotations

import numpy as np

from splatfield.palette import PALETTE
from splatfield.plots import line_plot


def test_line_plot_draws_each_series_in_its_colour():
    img = line_plot([0, 0.1, 0.3], {"a": [30.0, 29.0, 25.0], "b": [28.0, 20.0, float("nan")]}, "t", "x", "y",
                    size=(300, 200))
    assert img.shape == (200, 300, 3) and img.dtype == np.uint8
    for colour in PALETTE[:2]:
        target = np.array([int(255 * c) for c in colour])
        assert (np.abs(img.astype(int) - target).sum(-1) == 0).sum() > 20  # the line is there
    third = np.array([int(255 * c) for c in PALETTE[2]])
    assert (np.abs(img.astype(int) - third).sum(-1) == 0).sum() == 0  # no third series, no third colour


def test_xy_plot_series_keep_their_own_x_values():
    from splatfield.plots import xy_plot

    img = xy_plot({"curve": ([1.0, 2.0, 4.0], [40.0, 45.0, 50.0]), "point": ([3.0], [42.0])}, size=(300, 200))
    point = np.array([int(255 * c) for c in PALETTE[1]])
    ys, xs = np.nonzero(np.abs(img.astype(int) - point).sum(-1) == 0)
    # the lone point is a marker (plus its legend swatch at the top right): ticks run 1..4 and 40..50,
    # so (3, 42) sits two thirds across the plot area and a fifth of the way up
    marker = ys > 80
    left, right, top, bottom = 64, 16, 30, 46
    assert abs(xs[marker].mean() - (left + 2 / 3 * (300 - left - right))) < 1.5
    assert abs(ys[marker].mean() - (200 - bottom - 0.2 * (200 - top - bottom))) < 1.5


def test_legend_makes_room_for_long_names():
    from splatfield.plots import xy_plot

    name = "x" * 40
    img = xy_plot({name: ([0.0, 1.0], [0.0, 1.0])}, size=(400, 200))
    colour = np.array([int(255 * c) for c in PALETTE[0]])
    ys, xs = np.nonzero(np.abs(img.astype(int) - colour).sum(-1) == 0)
    swatch = ys == 30 + 8 + 6  # the legend's first row: top margin 30, 8 px down, line 6 px into the row
    # 40 characters of 6 px, the 20 px swatch and its gaps: it starts 270 px left of the plot's right edge
    assert xs[swatch].min() == 400 - 16 - (6 * 40 + 30)
