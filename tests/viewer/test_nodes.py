"""What the browser's splat node is sent: unit-scaled geometry, SH colour for an eye point, label colours."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import splatfield as sf
from splatfield.example import random_splats
from splatfield.palette import PALETTE
from splatfield.sh import C0, C1
from splatfield.viewer import label_colours, needs_recolour, node_arrays, scene_unit, view_colours
from splatfield.viewer.nodes import UNLABELLED_COLOUR


def one_splat(sh_degree: int, coefficients: dict[int, float]) -> sf.Splats:
    sh = torch.zeros(1, (sh_degree + 1) ** 2, 3)
    for k, v in coefficients.items():
        sh[0, k] = v
    return sf.Splats(means=torch.zeros(1, 3), quats=torch.tensor([[1.0, 0, 0, 0]]), log_scales=torch.zeros(1, 3),
                     opacity_logits=torch.zeros(1), sh=sh)


def test_colour_follows_the_eye_through_sh_band_1():
    # coefficient 2 multiplies C1 z (graphdeco's basis); the direction runs from the eye to the splat
    s = one_splat(1, {0: 0.2, 2: 0.3})
    behind = view_colours(s, np.array([0.0, 0.0, -1.0]))  # dir +z
    front = view_colours(s, np.array([0.0, 0.0, 1.0]))  # dir -z
    np.testing.assert_allclose(behind[0], 0.5 + 0.2 * C0 + 0.3 * C1, atol=1e-6)
    np.testing.assert_allclose(front[0], 0.5 + 0.2 * C0 - 0.3 * C1, atol=1e-6)
    np.testing.assert_allclose(view_colours(s, None)[0], 0.5 + 0.2 * C0, atol=1e-6)  # no eye: DC only


def test_colours_are_clamped_to_the_displayable_range():
    assert view_colours(one_splat(0, {0: 5.0}), None)[0].tolist() == [1.0, 1.0, 1.0]
    assert view_colours(one_splat(0, {0: -5.0}), None)[0].tolist() == [0.0, 0.0, 0.0]


def test_node_geometry_is_the_scene_divided_by_its_unit():
    s = random_splats(200, 1, seed=1, extent=300.0, log_scale_range=(0.0, 2.0))
    arr = node_arrays(s, np.array([0.0, 0.0, -900.0]))
    assert arr.unit == scene_unit(s) and 128 <= arr.unit <= 512  # a power of two near the radius
    np.testing.assert_allclose(arr.centers * arr.unit, s.means.numpy(), rtol=1e-6)
    np.testing.assert_allclose(arr.covariances * arr.unit**2, s.covariances.numpy(), rtol=1e-4, atol=1e-3)
    np.testing.assert_allclose(arr.opacities[:, 0], s.opacities.numpy(), rtol=1e-6)
    assert arr.centers.dtype == np.float32 and arr.rgbs.shape == (200, 3)


def test_label_colours_cycle_the_palette_and_grey_unknown():
    out = label_colours(np.array([0, 1, len(PALETTE), -1]))
    np.testing.assert_allclose(out[0], PALETTE[0])
    np.testing.assert_allclose(out[1], PALETTE[1])
    np.testing.assert_allclose(out[2], PALETTE[0])
    np.testing.assert_allclose(out[3], UNLABELLED_COLOUR)


@pytest.mark.parametrize(("degrees", "distance", "stale"), [(4.0, 1.0, False), (6.0, 1.0, True),
                                                             (0.0, 1.1, False), (0.0, 1.3, True)])
def test_colours_are_sent_again_after_a_large_enough_move(degrees, distance, stale):
    centre = np.array([1.0, 2.0, 3.0])
    a = np.radians(degrees)
    eye = centre + distance * 4.0 * np.array([np.sin(a), 0.0, np.cos(a)])
    assert needs_recolour(centre + np.array([0.0, 0.0, 4.0]), eye, centre) is stale
    assert needs_recolour(None, eye, centre)
