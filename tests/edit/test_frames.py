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
    up = apply_actions(s, [("translate", "0,1,0")], frame="playcanvas")  # PlayCanvas's frame: y up
    torch.testing.assert_close(up.means, s.means + torch.tensor([0.0, -1.0, 0.0]))
    same = apply_actions(s, [("translate", "0,1,0")], frame="ply")
    torch.testing.assert_close(same.means, s.means + torch.tensor([0.0, 1.0, 0.0]))
    kept = apply_actions(s, [("keep", "x > 0.1")], frame="playcanvas")
    assert torch.equal(kept.means, s.means[s.means[:, 0] < -0.1])


def test_the_default_frame_is_the_scenes_own():
    s = small_scene(sh_degree=2)
    moved = apply_actions(s, [("translate", "1,2,3")])
    assert torch.equal(moved.means, (s.means.double() + torch.tensor([1.0, 2.0, 3.0], dtype=torch.float64)).float())
    assert torch.equal(moved.quats, s.quats) and torch.equal(moved.sh, s.sh)
    kept = apply_actions(s, [("keep", "x > 0.1")])
    assert torch.equal(kept.means, s.means[s.means[:, 0] > 0.1])
    actions = [("rotate", "10,-20,35"), ("crop-box", "-0.3,-0.2,-0.3,0.2,0.3,0.25"), ("scale", "1.5")]
    assert apply_actions(s, actions) == apply_actions(s, actions, frame="ply")


def test_a_splat_transform_line_in_the_files_frame_has_x_and_y_negated():
    # docs/EDIT.md: -t x,y,z is --translate -x,-y,z; -r a,b,c is --rotate -a,-b,c; -B x,y,z,X,Y,Z is
    # --crop-box -X,-Y,z,-x,-y,Z
    s = small_scene(200, sh_degree=3)
    theirs = apply_actions(s, [("rotate", "30,45,60"), ("translate", "0.1,-0.2,0.3"),
                               ("crop-box", "-0.3,-0.3,-0.3,0.2,0.3,0.25")], frame="playcanvas")
    ours = apply_actions(s, [("rotate", "-30,-45,60"), ("translate", "-0.1,0.2,0.3"),
                             ("crop-box", "-0.2,-0.3,-0.3,0.3,0.3,0.25")])
    assert 0 < len(ours) == len(theirs) < len(s)
    torch.testing.assert_close(ours.means, theirs.means, atol=1e-6, rtol=0)
    torch.testing.assert_close(ours.sh, theirs.sh, atol=1e-5, rtol=0)
