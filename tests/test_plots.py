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
