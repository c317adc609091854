"""benchmarks/sh_spread.py's rule for the training generator's band spread, on known statistics."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from sh_spread import training_spread  # noqa: E402


def _rows(stds, corr, zero):
    return [{"band": b, "std": s, "channel_corr": corr, "zero_share": z}
            for b, (s, z) in enumerate(zip(stds, zero, strict=True), 1)]


def test_scenes_count_one_each_and_unused_bands_are_left_out():
    stats = {"capture": _rows((0.2, 0.2, 0.2), 0.8, (0.0, 0.0, 0.0)),
             # a big fit whose band 3 was never unlocked: its zero band neither lowers its level nor its corr
             "fit": _rows((0.02, 0.04, 0.0), 0.5, (0.0, 0.0, 1.0))}
    line = training_spread(stats)
    assert "--band-sh-std 0.200 0.200 0.200" in line  # the strongest scene's stds
    # corr: mean over the five used bands; range: (0.02 + 0.04) / 2 / 0.2
    assert f"--sh-channel-corr {(3 * 0.8 + 2 * 0.5) / 5:.2f}" in line
    assert line.endswith("--sh-spread-range 0.15 1")


def test_one_scene_gives_no_range():
    assert training_spread({"only": _rows((0.1, 0.2, 0.3), 0.6, (0.0, 0.0, 0.0))}).endswith(
        "--band-sh-std 0.100 0.200 0.300 --sh-channel-corr 0.60 --sh-spread-range 1.00 1")


def test_no_scene_with_view_dependent_colour_is_an_error():
    with pytest.raises(ValueError, match="no real scene"):
        training_spread({"flat": _rows((0.0, 0.0, 0.0), 0.0, (1.0, 1.0, 1.0))})
