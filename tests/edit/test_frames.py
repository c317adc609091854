"""Tests of splatfield.edit.frames: each statement of its ``Convention:`` block."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from _edit_scenes import camera, labelled, moved_camera, small_scene

import splatfield as sf
from splatfield.edit import apply_actions, euler_to_rotmat, from_playcanvas_frame, to_playcanvas_frame
from splatfield.edit.frames import PLAYCANVAS_FROM_PLY, rotation_in_ply_frame
from splatfield.metrics import psnr

EX, EY, EZ = np.eye(3)


def _rx(deg):
    return euler_to_rotmat((deg, 0, 0))


def test_each_euler_angle_turns_right_handedly_about_its_axis_in_degrees():
    np.testing.assert_allclose(euler_to_rotmat((0, 0, 90)) @ EX, EY, atol=1e-15)
    np.testing.assert_allclose(euler_to_rotmat((90, 0, 0)) @ EY, EZ, atol=1e-15)
    np.testing.assert_allclose(euler_to_rotmat((0, 90, 0)) @ EZ, EX, atol=1e-15)


def test_euler_order_is_x_first_then_y_then_z_about_fixed_axes():
    r = euler_to_rotmat((90, 90, 0))  # Ry(90) Rx(90): x stays under Rx, then goes to -z
    np.testing.assert_allclose(r @ EX, -EZ, atol=1e-15)
    np.testing.assert_allclose(r @ EY, EX, atol=1e-15)
    a, b, c = 30.0, 45.0, 60.0
    np.testing.assert_allclose(euler_to_rotmat((a, b, c)),
                               euler_to_rotmat((0, 0, c)) @ euler_to_rotmat((0, b, 0)) @ _rx(a), atol=1e-15)


def test_playcanvas_angles_act_on_ply_coordinates_as_the_x_and_y_angles_negated():
    a, b, c = 30.0, 45.0, 60.0
    np.testing.assert_allclose(rotation_in_ply_frame(euler_to_rotmat((a, b, c)), "playcanvas"),
                               euler_to_rotmat((-a, -b, c)), atol=1e-15)
    np.testing.assert_array_equal(rotation_in_ply_frame(euler_to_rotmat((a, b, c)), "ply"),
                                  euler_to_rotmat((a, b, c)))
    with pytest.raises(ValueError, match="frame"):
        rotation_in_ply_frame(np.eye(3), "opengl")


def test_playcanvas_frame_is_a_half_turn_about_z_exact_and_its_own_inverse():
    s = labelled(small_scene(sh_degree=3))
    pc = to_playcanvas_frame(s)
    assert torch.equal(pc.means, s.means * torch.tensor([-1.0, -1.0, 1.0]))
    assert from_playcanvas_frame(pc) == s  # bit-exact, extras included
    cam = camera()
    assert float(psnr(sf.render(pc, moved_camera(cam, PLAYCANVAS_FROM_PLY)).rgb, sf.render(s, cam).rgb)) > 60


def test_actions_read_coordinates_in_the_chosen_frame():
    s = small_scene(sh_degree=1)
    up = apply_actions(s, [("translate", "0,1,0")])  # default: PlayCanvas's frame, y up
    torch.testing.assert_close(up.means, s.means + torch.tensor([0.0, -1.0, 0.0]))
    same = apply_actions(s, [("translate", "0,1,0")], frame="ply")
    torch.testing.assert_close(same.means, s.means + torch.tensor([0.0, 1.0, 0.0]))
    kept = apply_actions(s, [("keep", "x > 0.1")])
    assert torch.equal(kept.means, s.means[s.means[:, 0] < -0.1])
