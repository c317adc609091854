"""Tests of splatfield.edit.transform: each statement of its ``Convention:`` block, checked on renders."""

from __future__ import annotations

import math

import pytest
import torch

import splatfield as sf
from splatfield.camera import Camera
from splatfield.edit import scale, translate
from splatfield.metrics import psnr
from splatfield.vae.data import random_training_splats


def _scene() -> sf.Splats:
    s = random_training_splats(40, 2, torch.Generator().manual_seed(1))
    return sf.Splats(
        means=torch.randn(40, 3, generator=torch.Generator().manual_seed(2)) * 0.5, quats=s.quats,
        log_scales=s.log_scales - 2, opacity_logits=s.opacity_logits, sh=s.sh)


def test_translate_moves_means_only():
    s = _scene()
    t = translate(s, (1.0, -2.0, 0.5))
    torch.testing.assert_close(t.means, s.means + torch.tensor([1.0, -2.0, 0.5]))
    for f in ("quats", "log_scales", "opacity_logits", "sh"):
        assert torch.equal(getattr(t, f), getattr(s, f))
    with pytest.raises(ValueError, match="3-vector"):
        translate(s, (1.0, 2.0))


def test_scale_about_a_pivot_multiplies_every_distance_and_size():
    s = _scene()
    pivot = torch.tensor([0.3, 0.1, -0.2])
    out = scale(s, 2.5, pivot)
    torch.testing.assert_close(out.means - pivot, (s.means - pivot) * 2.5)
    torch.testing.assert_close(out.scales, s.scales * 2.5)
    torch.testing.assert_close(out.covariances, s.covariances * 2.5**2, rtol=1e-5, atol=1e-8)
    assert torch.equal(out.sh, s.sh) and torch.equal(out.quats, s.quats)
    for bad in (0.0, -1.0, math.inf):
        with pytest.raises(ValueError, match="factor"):
            scale(s, bad)


def test_a_scaled_scene_seen_from_a_scaled_camera_looks_the_same():
    # view directions from a camera scaled about the same pivot are unchanged, so even SH colour agrees
    s = _scene()
    cam = Camera.look_at((0.4, -0.3, -4.0), (0.0, 0.0, 0.0), width=64, height=48)
    far = Camera.look_at((0.4 * 3, -0.3 * 3, -4.0 * 3), (0.0, 0.0, 0.0), width=64, height=48)
    a = sf.render(s, cam).rgb
    b = sf.render(scale(s, 3.0), far).rgb
    assert float(psnr(b, a)) > 60


def test_extras_stay_with_their_splats():
    s = _scene().with_extras(label=torch.arange(40, dtype=torch.int32))
    for moved in (translate(s, (1.0, 0.0, 0.0)), scale(s, 2.0)):
        assert moved.extras.keys() == {"label"} and moved.extras["label"] is s.extras["label"]


def test_rotate_turns_means_quats_and_sh_together():
    from _edit_scenes import camera, moved_camera
    from scipy.spatial.transform import Rotation

    from splatfield.edit import rotate

    s = _scene()
    r = Rotation.from_euler("xyz", [20, -35, 70], degrees=True).as_matrix()
    out = rotate(s, r)
    torch.testing.assert_close(out.means, s.means @ torch.tensor(r, dtype=torch.float32).T, atol=1e-6, rtol=0)
    torch.testing.assert_close(out.rotations, torch.tensor(r, dtype=torch.float32) @ s.rotations, atol=1e-5, rtol=0)
    torch.testing.assert_close(out.quats.norm(dim=1), s.quats.norm(dim=1))  # the stored length is kept
    cam = camera()
    assert float(psnr(sf.render(out, moved_camera(cam, r)).rgb, sf.render(s, cam).rgb)) > 60


def test_a_quaternion_and_its_matrix_rotate_alike():
    from splatfield.edit import rotate
    from splatfield.geometry import quat_to_rotmat

    s = _scene()
    q = torch.tensor([0.3, -0.5, 0.2, 0.8], dtype=torch.float64)
    a, b = rotate(s, q), rotate(s, quat_to_rotmat(q))
    torch.testing.assert_close(a.means, b.means)
    torch.testing.assert_close(a.rotations, b.rotations, atol=1e-6, rtol=0)
    torch.testing.assert_close(a.sh, b.sh)
    for bad in ([0.0, 0.0, 0.0, 0.0], [[1.0, 0.0], [0.0, 1.0]], torch.eye(3) * 2):
        with pytest.raises(ValueError):
            rotate(s, bad)


def test_similarity_about_a_pivot_of_a_selection_moves_only_the_selection():
    from _edit_scenes import camera, moved_camera
    from scipy.spatial.transform import Rotation

    from splatfield.edit import similarity_transform

    s = _scene().with_extras(label=torch.arange(40) % 2)
    r = Rotation.from_euler("z", 90, degrees=True).as_matrix()
    pivot, t = torch.tensor([0.2, 0.0, 0.1]), torch.tensor([0.0, 1.0, 0.0])
    mask = s.extras["label"] == 1
    out = similarity_transform(s, rotation=r, scale=2.0, translation=t, pivot=pivot, mask=mask)
    want = 2.0 * (s.means[mask] - pivot) @ torch.tensor(r, dtype=torch.float32).T + pivot + t
    torch.testing.assert_close(out.means[mask], want, atol=1e-6, rtol=0)
    for f in ("means", "quats", "log_scales", "sh"):
        assert torch.equal(getattr(out, f)[~mask], getattr(s, f)[~mask])
    assert torch.equal(out.extras["label"], s.extras["label"])
    # the whole scene under a similarity looks the same from the camera that moved with it
    whole = similarity_transform(s, rotation=r, scale=2.0, translation=t)
    cam = camera()
    assert float(psnr(sf.render(whole, moved_camera(cam, r, 2.0, t.numpy())).rgb, sf.render(s, cam).rgb)) > 60
    with pytest.raises(ValueError, match="mask"):
        similarity_transform(s, scale=2.0, mask=torch.ones(3, dtype=torch.bool))
