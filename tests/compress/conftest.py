"""Tiny scenes for the codec tests (seconds, not minutes, on two cores)."""

from __future__ import annotations

import math

import pytest
from _scenes import surface_scene

from splatfield import Splats


@pytest.fixture
def scene() -> Splats:
    return surface_scene()


@pytest.fixture
def scene_sh3() -> Splats:
    s = surface_scene(1200, 3, seed=1)
    sh = s.sh.clone()
    sh[:, 1:] *= 2.0  # clear view dependence
    sh[::3, 1:] = 0.0  # and a third without any
    sh[1::3, 4:] = 0.0  # a third with band 1 only
    return Splats(means=s.means, quats=s.quats, log_scales=s.log_scales, opacity_logits=s.opacity_logits, sh=sh)


PI = math.pi
