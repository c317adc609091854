import copy
import dataclasses
import math
import pickle

import numpy as np
import pytest
import torch

import splatfield as sf
from splatfield import Splats, SplatValidationError
from splatfield.example import random_splats
from splatfield.geometry import quat_to_rotmat, rotmat_to_quat
from splatfield.sh import C0


def test_shapes_are_checked_and_errors_name_the_field():
    with pytest.raises(SplatValidationError, match="quats"):
        Splats(means=torch.zeros(3, 3), quats=torch.zeros(3, 3), log_scales=torch.zeros(3, 3),
               opacity_logits=torch.zeros(3), sh=torch.zeros(3, 1, 3))
    with pytest.raises(SplatValidationError, match="sh"):
        Splats(means=torch.zeros(3, 3), quats=torch.ones(3, 4), log_scales=torch.zeros(3, 3),
               opacity_logits=torch.zeros(3), sh=torch.zeros(3, 5, 3))


def test_validate_counts_bad_entries():
    s = random_splats(10, 1)
    s.means[2, 0] = float("nan")
    s.means[7, 1] = float("inf")
    s.sh[4, 2, 1] = float("nan")
    with pytest.raises(SplatValidationError) as err:
        s.validate()
    msg = str(err.value)
    assert "means: 2 of 10" in msg and "first at index 2" in msg
    assert "sh: 1 of 10" in msg


def test_infinite_opacity_logits_are_valid_and_give_exact_opacities():
    s = random_splats(4)
    s.opacity_logits[:] = torch.tensor([float("inf"), float("-inf"), 0.0, 2.0])
    s.validate()
    o = s.opacities
    assert o[0] == 1.0 and o[1] == 0.0 and not torch.isnan(o).any()
    s.opacity_logits[2] = float("nan")
    with pytest.raises(SplatValidationError, match="opacity_logits: 1 of 4"):
        s.validate()


def test_zero_quaternion_rejected():
    s = random_splats(3)
    s.quats[1] = 0
    with pytest.raises(SplatValidationError, match="zero-length"):
        s.validate()


def test_covariance_matches_rotation_and_scales():
    s = random_splats(50, seed=3).to(dtype=torch.float64)
    cov = s.covariances
    evals = torch.linalg.eigvalsh(cov)
    expected = torch.sort(s.scales**2, dim=-1).values
    assert torch.allclose(evals, expected, rtol=1e-9, atol=1e-15)
    r = s.rotations
    assert torch.allclose(r @ r.transpose(-1, -2), torch.eye(3, dtype=torch.float64).expand(50, 3, 3), atol=1e-12)
    assert torch.allclose(torch.linalg.det(r), torch.ones(50, dtype=torch.float64))


def test_rotmat_quat_round_trip_and_sign():
    q = torch.nn.functional.normalize(torch.randn(1000, 4, dtype=torch.float64), dim=-1)
    q2 = rotmat_to_quat(quat_to_rotmat(q))
    q_canon = torch.where(q[:, :1] < 0, -q, q)
    assert torch.allclose(q2, q_canon, atol=1e-10)
    assert (q2[:, 0] >= 0).all()


def test_indexing_masks_and_concat():
    s = random_splats(10, 2)
    mask = torch.arange(10) % 3 == 0
    sub = s[mask]
    assert len(sub) == 4 and torch.equal(sub.means, s.means[mask])
    assert len(s[2]) == 1 and torch.equal(s[2].means[0], s.means[2])
    assert len(s[np.array([1, 5])]) == 2
    assert len(s[2:5]) == 3
    with pytest.raises(IndexError):
        s[torch.ones(3, dtype=torch.bool)]
    both = Splats.concat([s, random_splats(5, 0)])
    assert len(both) == 15 and both.sh_degree == 2
    assert torch.equal(both.sh[10:, 1:], torch.zeros(5, 8, 3))


def test_sh_degree_change():
    s = random_splats(6, 3)
    low = s.with_sh_degree(1)
    assert low.sh_degree == 1 and torch.equal(low.sh, s.sh[:, :4])
    back = low.with_sh_degree(3)
    assert torch.equal(back.sh[:, :4], s.sh[:, :4]) and torch.equal(back.sh[:, 4:], torch.zeros(6, 12, 3))


def test_requires_grad_gives_leaves():
    s = random_splats(5, 1)
    g = s.requires_grad_()
    for t in g.tensors().values():
        assert t.is_leaf and t.requires_grad
    (g.means.sum() + g.sh.sum() + g.opacities.sum() + g.scales.sum() + g.rotations.sum()).backward()
    assert g.means.grad is not None and g.quats.grad is not None and g.log_scales.grad is not None
    assert not s.means.requires_grad


def test_to_and_numpy():
    s = random_splats(4, 1)
    d = s.to(dtype=torch.float64)
    assert d.dtype == torch.float64 and d.means.dtype == torch.float64
    arrs = s.numpy()
    assert set(arrs) == {"means", "quats", "log_scales", "opacity_logits", "sh"}
    assert Splats.from_numpy(**arrs) == s
    assert len(Splats.empty(2)) == 0 and Splats.empty(2).sh_degree == 2


# ---------------------------------------------------------------------------------------------- frozen, replace
def test_construction_is_keyword_only():
    t = random_splats(3).tensors()
    # means and log_scales have the same shape: a positional swap would pass every shape check
    with pytest.raises(TypeError, match="positional"):
        Splats(t["means"], t["quats"], t["log_scales"], t["opacity_logits"], t["sh"])  # type: ignore[misc]
    with pytest.raises(TypeError, match="positional"):
        Splats.from_numpy(*(v.numpy() for v in t.values()))  # type: ignore[misc]
    assert Splats(**t) == random_splats(3)


def test_frozen_and_replace():
    s = random_splats(6, 1, seed=1).with_extras(label=torch.arange(6))
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.means = torch.zeros(6, 3)  # type: ignore[misc]
    with pytest.raises(TypeError):
        s.extras["label"] = torch.zeros(6)  # type: ignore[index]
    moved = s.replace(means=s.means + 1)
    assert torch.equal(moved.means, s.means + 1) and moved.quats is s.quats and moved.extras.keys() == {"label"}
    assert s == random_splats(6, 1, seed=1).with_extras(label=torch.arange(6))  # the original is unchanged
    with pytest.raises(SplatValidationError, match=r"log_scales has shape \(6, 4\)"):
        s.replace(log_scales=torch.zeros(6, 4))
    with pytest.raises(TypeError, match="unknown field.*scales, colour"):
        s.replace(scales=torch.zeros(6, 3), colour=None)


def test_extras_are_a_private_copy():
    columns = {"label": torch.arange(4)}
    s = random_splats(4).replace(extras=columns)
    columns["other"] = torch.zeros(4)
    assert list(s.extras) == ["label"]


def test_pickle_and_deepcopy_keep_extras():
    s = random_splats(5, 2, seed=2).with_extras(mask=torch.tensor([True, False, True, True, False]))
    assert pickle.loads(pickle.dumps(s)) == s
    assert copy.deepcopy(s) == s


# ---------------------------------------------------------------------------------------------- conventions
def test_convention_quaternions_wxyz_any_length_and_covariance():
    theta = 0.7
    c, s_ = math.cos(theta), math.sin(theta)
    q = torch.tensor([[math.cos(theta / 2), 0.0, 0.0, math.sin(theta / 2)]], dtype=torch.float64)  # about z
    log_s = torch.tensor([[0.1, -0.5, -1.2]], dtype=torch.float64)
    z = torch.zeros(1, dtype=torch.float64)
    rot_z = torch.tensor([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]], dtype=torch.float64)
    for quats in (q, 3.0 * q, -q):  # any non-zero multiple is the same rotation
        sp = Splats(means=torch.zeros(1, 3, dtype=torch.float64), quats=quats, log_scales=log_s, opacity_logits=z,
                    sh=torch.zeros(1, 1, 3, dtype=torch.float64))
        torch.testing.assert_close(sp.rotations[0], rot_z, rtol=0, atol=1e-15)
        expected = rot_z @ torch.diag(torch.exp(2 * log_s[0])) @ rot_z.T
        torch.testing.assert_close(sp.covariances[0], expected, rtol=1e-14, atol=1e-15)
    torch.testing.assert_close(sp.scales, log_s.exp())


def test_convention_opacity_logits_and_dc_colour():
    s = random_splats(4, 1, seed=3)
    logits = torch.tensor([float("inf"), float("-inf"), 0.0, 1.5])
    s = s.replace(opacity_logits=logits)
    o = s.opacities
    assert o[0].item() == 1.0 and o[1].item() == 0.0 and o[2].item() == 0.5
    assert o[3].item() == pytest.approx(1 / (1 + math.exp(-1.5)), rel=1e-6)
    torch.testing.assert_close(s.colors, s.sh[:, 0] * C0 + 0.5)


def test_convention_world_frame_x_right_y_down_z_forward():
    cam = sf.Camera(40.0, 40.0, 16.0, 16.0, 32, 32)  # world_to_camera = identity

    def centroid(point):
        sp = Splats(means=torch.tensor([point]), quats=torch.tensor([[1.0, 0, 0, 0]]),
                    log_scales=torch.full((1, 3), math.log(0.05)), opacity_logits=torch.full((1,), 5.0),
                    sh=torch.zeros(1, 1, 3))
        alpha = sf.render(sp, cam).alpha
        if alpha.sum() == 0:
            return None
        rows, cols = torch.meshgrid(torch.arange(32.0), torch.arange(32.0), indexing="ij")
        return float((alpha * cols).sum() / alpha.sum()), float((alpha * rows).sum() / alpha.sum())

    u, v = centroid([0.0, 0.0, 3.0])
    assert u == pytest.approx(15.5, abs=0.05) and v == pytest.approx(15.5, abs=0.05)
    right, down = centroid([0.5, 0.0, 3.0]), centroid([0.0, 0.5, 3.0])
    assert right[0] > u + 5 and right[1] == pytest.approx(v, abs=0.05)  # +x is to the right
    assert down[1] > v + 5 and down[0] == pytest.approx(u, abs=0.05)  # +y is down
    assert centroid([0.0, 0.0, -3.0]) is None  # +z is forward: behind the camera nothing shows


# ---------------------------------------------------------------------------------------------- extras
def _labelled(n: int = 10, degree: int = 1) -> Splats:
    return random_splats(n, degree, seed=4).with_extras(
        label=torch.arange(n, dtype=torch.int32),
        mask=torch.arange(n) % 2 == 0,
        weight=torch.linspace(0, 1, n, dtype=torch.float64),
        normal=torch.randn(n, 3, generator=torch.Generator().manual_seed(0)),
    )


def test_extras_follow_indexing_and_masks():
    s = _labelled()
    mask = torch.arange(10) % 3 == 0
    for index, rows in ((mask, mask.nonzero()[:, 0]), (np.array([7, 2]), torch.tensor([7, 2])),
                        (torch.tensor([9, 0, 9]), torch.tensor([9, 0, 9])), (slice(2, 5), torch.arange(2, 5)),
                        (-1, torch.tensor([9]))):
        sub = s[index]
        assert list(sub.extras) == ["label", "mask", "weight", "normal"]
        for name, col in s.extras.items():
            assert sub.extras[name].dtype == col.dtype and torch.equal(sub.extras[name], col[rows])
        assert torch.equal(sub.means, s.means[rows])


def test_extras_through_to_detach_clone_sh_degree_and_requires_grad():
    s = _labelled()
    d = s.to(dtype=torch.float64)
    assert d.dtype == torch.float64
    assert {n: c.dtype for n, c in d.extras.items()} == {n: c.dtype for n, c in s.extras.items()}
    assert d.extras["label"].dtype == torch.int32 and d.extras["normal"].dtype == torch.float32
    c = s.clone()
    assert c == s and c.extras["label"].data_ptr() != s.extras["label"].data_ptr()
    assert s.detach() == s and s.with_sh_degree(3).extras.keys() == s.extras.keys()
    g = s.requires_grad_()
    assert g.means.requires_grad and all(g.extras[n] is s.extras[n] for n in s.extras)


def test_extras_in_eq_and_repr():
    s = _labelled()
    assert s == _labelled()
    assert s != s.without_extras("mask")
    assert s != s.with_extras(label=s.extras["label"] + 1)
    assert s != s.with_extras(label=s.extras["label"].long())  # same values, another dtype
    assert repr(s).endswith("extras=[label, mask, weight, normal])")
    assert "extras" not in repr(s.without_extras())


def test_with_and_without_extras():
    s = _labelled()
    t = s.with_extras(label=torch.zeros(10, dtype=torch.uint8), lod=torch.ones(10, dtype=torch.int16))
    assert list(t.extras) == ["label", "mask", "weight", "normal", "lod"] and t.extras["label"].dtype == torch.uint8
    assert list(s.without_extras("mask", "weight").extras) == ["label", "normal"]
    assert s.without_extras().extras == {}
    with pytest.raises(KeyError, match="'segment', 'lod'"):
        s.without_extras("segment", "label", "lod")


@pytest.mark.parametrize(("extras", "match"), [
    ({"label": torch.zeros(9)}, r"extras\['label'\] has shape \(9,\), expected leading dimension N=10"),
    ({"label": torch.tensor(1)}, r"has shape \(\), expected leading dimension N=10"),
    ({"bad name": torch.zeros(10)}, "name 'bad name' must be an identifier"),
    ({"means": torch.zeros(10, 3)}, "name 'means' must be an identifier other than means, quats"),
    ({"label": np.zeros(10)}, r"extras\['label'\] must be a torch.Tensor, got ndarray"),
    ({"label": torch.zeros(10, device="meta")}, r"extras\['label'\] is on meta, the splats on cpu"),
])
def test_extras_validation(extras, match):
    with pytest.raises(SplatValidationError, match=match):
        random_splats(10).replace(extras=extras)
    with pytest.raises(SplatValidationError, match="must be a mapping"):
        random_splats(10).replace(extras=[torch.zeros(10)])


def test_concat_aligns_extras_by_name():
    a = _labelled(10, 1)
    b = random_splats(4, 0, seed=5)
    b = b.with_extras(**{name: a.extras[name][:4].flip(0) for name in reversed(list(a.extras))})
    both = Splats.concat([a, b])
    assert len(both) == 14 and both.sh_degree == 1 and list(both.extras) == list(a.extras)
    for name, col in a.extras.items():
        assert torch.equal(both.extras[name], torch.cat([col, b.extras[name]]))


def test_concat_refuses_mismatched_extras():
    a = _labelled(10, 1)
    with pytest.raises(SplatValidationError, match=r"part 1 has extras \[\] but part 0 has \['label', 'mask'"):
        Splats.concat([a, random_splats(3)])
    with pytest.raises(SplatValidationError, match=r"extras\['label'\] is torch.int64 \(\) per splat in part 1"):
        Splats.concat([a, a.with_extras(label=a.extras["label"].long())])
    with pytest.raises(SplatValidationError, match=r"extras\['normal'\] is torch.float32 \(2,\)"):
        Splats.concat([a, a.with_extras(normal=a.extras["normal"][:, :2])])


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_extras_move_to_cuda_and_back():
    s = _labelled().with_extras(u16=torch.arange(10).to(torch.uint16))
    g = s.to("cuda")
    assert all(col.device.type == "cuda" for col in g.extras.values())
    assert Splats.concat([g, g[g.extras["mask"]]]).to("cpu") == Splats.concat([s, s[s.extras["mask"]]])
