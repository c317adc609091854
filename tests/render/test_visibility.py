"""Tests of splatfield.render.visibility against the renderer itself."""

from __future__ import annotations

import pytest
import torch

import splatfield as sf
from splatfield.camera import Camera
from splatfield.example import random_splats
from splatfield.render import centre_transmittance, footprint_hits, project_gaussians


@pytest.fixture(scope="module")
def scene():
    return random_splats(150, 0, seed=3, extent=0.6, log_scale_range=(-3.0, -1.8), opacity_logit_range=(-2, 3))


@pytest.fixture(scope="module")
def cam():
    return Camera.look_at((0.2, -0.3, -2.5), (0.0, 0.0, 0.0), width=48, height=40)


def test_centre_transmittance_is_what_the_splats_in_front_leave_at_the_centre_pixel(scene, cam):
    t = centre_transmittance(scene, cam)
    proj = project_gaussians(scene, cam, sh_degree=0)
    checked = 0
    for i in range(0, len(scene), 3):
        u, v = proj.means2d[i].tolist()
        if proj.radii[i] == 0 or not (0 <= u < cam.width and 0 <= v < cam.height):
            assert t[i] == 0
            continue
        in_front = proj.depths < proj.depths[i]
        alpha = sf.render(scene[in_front], cam).alpha[int(v), int(u)] if in_front.any() else torch.tensor(0.0)
        assert abs(float(1 - alpha) - float(t[i])) < 1e-6
        checked += 1
    assert checked > 20 and 0.05 < float((t > 0.5).float().mean()) < 0.95  # a mix of seen and hidden splats


def test_footprint_is_where_the_splat_alone_is_drawn(scene, cam):
    region = torch.zeros(cam.height, cam.width, dtype=torch.bool)
    region[8:20, 10:30] = True
    hits = footprint_hits(scene, cam, region)
    for i in range(0, len(scene), 5):
        drawn = sf.render(scene[i:i + 1], cam).alpha > 0
        assert bool(hits[i]) == bool((drawn & region).any()), i
    assert 0 < int(hits.sum()) < len(scene)
    with pytest.raises(ValueError, match="shape"):
        footprint_hits(scene, cam, region[:-1])
