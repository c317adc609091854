"""The rasteriser backward's scratch memory is bounded by the image, not by threads x splats, and its
gradients do not depend on the thread count or on how many passes the bound forces."""

from __future__ import annotations

import importlib

import numba
import numpy as np
import pytest
import torch

import splatfield as sf
from splatfield.render import render

# the module, not the ``render`` function that ``splatfield.render`` re-exports under the same name
R = importlib.import_module("splatfield.render.rasterize")


def overlapping_scene(n: int, seed: int) -> sf.Splats:
    """float64 splats large enough to span several tiles, opaque enough that many pixels stop early."""
    g = torch.Generator().manual_seed(seed)
    dt = torch.float64
    means = (torch.rand(n, 3, generator=g, dtype=dt) - 0.5) * torch.tensor([3.0, 2.0, 2.0], dtype=dt)
    means[:, 2] += 4.0
    quats = torch.randn(n, 4, generator=g, dtype=dt)
    log_scales = torch.rand(n, 3, generator=g, dtype=dt) * 1.5 - 3.0
    logits = torch.randn(n, generator=g, dtype=dt) + 1.0
    sh = torch.randn(n, 4, 3, generator=g, dtype=dt) * 0.4
    return sf.Splats(means=means, quats=quats, log_scales=log_scales, opacity_logits=logits, sh=sh)


CAM = sf.Camera.look_at((0.0, 0.0, -1.0), (0.0, 0.0, 4.0), width=70, height=45, fov_y_degrees=55)
N_TILES = 5 * 3  # 70x45 pixels in 16x16 tiles


def gradients(sp: sf.Splats) -> dict[str, torch.Tensor]:
    leaf = sp.detach().requires_grad_()
    bg = torch.tensor([0.2, 0.5, 0.9], dtype=torch.float64, requires_grad=True)
    out = render(leaf, CAM, background=bg)
    g = torch.Generator().manual_seed(1)
    w = torch.randn(out.rgb.shape, generator=g, dtype=torch.float64)
    ((out.rgb * w).sum() + out.alpha.sum() + 0.1 * out.depth.sum()).backward()
    grads = {k: t.grad for k, t in leaf.tensors().items()}
    grads["background"] = bg.grad
    return grads


@pytest.fixture
def buffers_spy(monkeypatch: pytest.MonkeyPatch) -> list[tuple[object, int]]:
    """Records (plan, allocated bytes) of every backward: ``_backward_buffers`` is where the backward
    allocates all its scratch (the kernels allocate nothing larger than one tile's pixels)."""
    seen: list[tuple[object, int]] = []
    real = R._backward_buffers

    def spy(plan):
        arrays = real(plan)
        seen.append((plan, sum(a.nbytes for a in arrays)))
        return arrays

    monkeypatch.setattr(R, "_backward_buffers", spy)
    return seen


def test_scratch_does_not_grow_with_splats(monkeypatch: pytest.MonkeyPatch, buffers_spy) -> None:
    cap = 200
    monkeypatch.setattr(R, "BACKWARD_MAX_ROWS", cap)
    bound = R.backward_scratch_bound(N_TILES, cap)
    for n in (300, 1200, 4800):
        gradients(overlapping_scene(n, seed=n))
        plan, nbytes = buffers_spy[-1]
        assert nbytes == plan.scratch_nbytes <= bound, n
        assert plan.buffer_rows <= max(cap, N_TILES)
    # the biggest scene has far more intersections than one pass may hold, so the cap did the bounding
    # (the old per-thread copies, threads x visible x 10 float64, grew 16-fold over these scenes)
    plan = buffers_spy[-1][0]
    assert plan.n_passes > 20 and plan.buffer_rows * 20 < plan.n_intersections


def test_bound_for_3m_splats_on_32_threads() -> None:
    """The issue's case: 3M splats on 32 threads held 32 x 3M x 10 float64 = 7.7 GB of partial sums.
    The bound takes only the image (1280x720: 3600 tiles), so no scene size or thread count moves it."""
    old = 32 * 3_000_000 * 10 * 8
    new = R.backward_scratch_bound(80 * 45)
    assert new < 200 * 2**20 < old / 30
    assert R.backward_scratch_bound(80 * 45, 1 << 10) < new  # a smaller cap bounds it further


def test_plan_covers_every_rank_once_within_the_cap() -> None:
    rng = np.random.default_rng(0)
    per_gauss = rng.integers(0, 6, 500)
    per_gauss[123] = 40  # one Gaussian over the cap: it gets a pass of its own
    starts = np.concatenate([[0], np.cumsum(per_gauss)])
    plan = R.plan_backward(starts, n_tiles=64, max_rows=25)
    assert plan.bounds[0] == 0 and plan.bounds[-1] == 500 and (np.diff(plan.bounds) > 0).all()
    rows = np.diff(starts[plan.bounds])
    assert rows.max() == plan.buffer_rows == 40
    assert (rows[np.diff(plan.bounds) > 1] <= 25).all()
    assert R.plan_backward(np.zeros(1, np.int64), 64).n_passes == 0  # nothing visible: no pass


def test_gradients_independent_of_threads_and_passes(monkeypatch: pytest.MonkeyPatch, buffers_spy) -> None:
    max_threads = numba.config.NUMBA_NUM_THREADS
    if max_threads < 2:
        pytest.skip("numba has a single thread here")
    sp = overlapping_scene(600, seed=3)
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        single = gradients(sp)
        numba.set_num_threads(max_threads)
        multi = gradients(sp)
        monkeypatch.setattr(R, "BACKWARD_MAX_ROWS", 64)  # many passes, each tile's list split across them
        multi_pass = gradients(sp)
    finally:
        numba.set_num_threads(before)
    assert buffers_spy[0][0].n_passes == 1 and buffers_spy[2][0].n_passes > 10
    assert single["means"].abs().max() > 0 and single["opacity_logits"].abs().max() > 0
    for name, want in single.items():
        # per-intersection rows summed in a fixed order: bit-identical, not merely close
        assert torch.equal(multi[name], want), name
        assert torch.equal(multi_pass[name], want), name


def test_forward_arrays_are_released_by_the_backward() -> None:
    """The rasteriser's per-Gaussian forward arrays (0.4 GB at 3M splats) go once its backward has run,
    not when the graph dies, so they are not held while the projection's backward allocates."""
    sp = overlapping_scene(200, seed=5).requires_grad_()
    out = render(sp, CAM)
    node = out.rgb.grad_fn
    assert sum(t.numel() * t.element_size() for t in node.saved_tensors) > 0
    out.rgb.sum().backward()
    with pytest.raises(RuntimeError, match="freed"):
        node.saved_tensors  # noqa: B018 - the access itself is the check
    # and backing through it twice still works where the caller asks to keep the graph
    out2 = render(sp, CAM)
    first = torch.autograd.grad(out2.rgb.sum(), sp.means, retain_graph=True)[0]
    assert torch.equal(torch.autograd.grad(out2.rgb.sum(), sp.means)[0], first)
