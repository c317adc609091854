"""Self-distillation fine-tuning after quantisation: the kept Gaussians' integers are re-chosen through the
differentiable renderer so that the *quantised* scene's renders match the original's.

Quantisation-aware, by progressive rounding: every value is held as the integer below it (in its own splat's
steps, the grid of :func:`splatfield.compress.codec.quantize`) plus a learnt offset in [0, 1] (AdaRound's
rectified sigmoid, started at the value's fractional part). The first 40% of the steps learn all offsets
freely, so the scene finds a continuous optimum that makes up for pruning and dropped SH bands; then four
stages each round and freeze another fifth of the offsets, those nearest 0 or 1 first, while the offsets
still free learn to make up for the rounding of the frozen ones; the last fifth is rounded at the end. (Plain
straight-through rounding made things worse here: a value that crosses an integer moves a whole step, and
gradient noise makes many cross.) The result is the integers themselves, re-sorted into Morton order.

There are no photos: the targets are renders of the original scene (pruned Gaussians included) from views
that the fidelity measurement does not use (orbits at three elevations, staggered from compare's, plus any
given cameras). Loss: L1 (SSIM's gradient costs five times the render's on a CPU); Adam.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np
import torch
from torch import Tensor

from ..camera import Camera
from ..sh import C0
from ..splats import Splats
from . import positions
from .codec import Quantized, gather_sh, position_levels, step_factor
from .significance import significance_cameras

VIEWS = 24
WIDTH, HEIGHT = 640, 480
LR = 0.1  # Adam's learning rate on the offsets' logits
SOFT = 0.4  # the first 40% of the steps learn free offsets
STAGES = 4  # then each of four stages rounds and freezes another fifth; the last fifth is rounded at the end
LOSS_POWER = 1.0  # the loss: mean |render - target|^LOSS_POWER (1: L1; 2: the squared error that PSNR measures)


def _soft_rounding(x: Tensor) -> tuple[Tensor, Tensor]:
    """The integer below ``x`` and the logit ``v`` whose rectified sigmoid is ``x``'s fractional part."""
    base = torch.floor(x)
    frac = ((x - base + 0.1) / 1.2).clamp(1e-4, 1 - 1e-4)
    return base, torch.logit(frac)


def _h(v: Tensor) -> Tensor:
    """AdaRound's rectified sigmoid: the learnt rounding offset in [0, 1]."""
    return (1.2 * torch.sigmoid(v) - 0.1).clamp(0, 1)


class _QuantizedParams(torch.nn.Module):
    """The kept Gaussians' values as (integer below, learnt rounding offset) in units of their own steps, and
    the fixed grid of each (level, precision, SH degree); the forward pass renders the scene they make."""

    NAMES = ("cells", "scales", "rotations", "opacities", "colors", "sh")

    def __init__(self, q: Quantized) -> None:
        super().__init__()
        assert q.continuous is not None
        pr = q.params
        s = q.continuous.to(dtype=torch.float64)
        f = torch.from_numpy(step_factor(q.levels, pr["quality"]))
        self.q = q
        self.step = {k: pr["step"][k] * f for k in pr["step"]}
        self.p = position_levels(q.scales, q.levels, pr)
        self.pos_step = torch.from_numpy(pr["position_step"] * np.exp2(self.p.astype(np.float64)))[:, None]
        self.origin = torch.tensor(pr["origin"], dtype=torch.float64)
        degree = pr["sh_degree"]
        band = torch.repeat_interleave(torch.arange(1, degree + 1),
                                       torch.tensor([2 * b + 1 for b in range(1, degree + 1)], dtype=torch.long))
        self.sh_mask = (band[None, :] <= torch.from_numpy(q.sh_degrees)[:, None]).to(torch.float64)[..., None]
        self.vq = q.sh_codebooks is not None
        if self.vq:  # the codebooks are learnt (one step for all entries); the labels stay
            self.NAMES = (*self.NAMES[:-1], "sh_codebook")
            sh_step = pr["step"]["sh"] * step_factor(np.zeros(1), pr["quality"])[0]
            self.book_offsets = np.cumsum([0] + [b.size for b in q.sh_codebooks])
            self.sh_step_vq = sh_step
        # in steps; a position's reconstruction points are the cell centres, so its "integer" is cell - 1/2
        start = {
            "cells": (s.means - self.origin) / self.pos_step - 0.5,
            "scales": s.log_scales.clamp_min(pr["thin_floor"]) / self.step["log_scale"][:, None],
            "rotations": s.quats[:, 1:] / self.step["rotation"][:, None],
            "opacities": torch.log(s.opacities) / self.step["log_opacity"],
            "colors": (s.sh[:, 0] * C0 + 0.5) / self.step["color"][:, None],
            "sh": s.sh[:, 1:] / self.step["sh"][:, None, None],
        }
        if self.vq:
            start["sh_codebook"] = torch.from_numpy(np.concatenate([b.reshape(-1) for b in q.sh_codebooks])
                                                    .astype(np.float64))
        self.base, self.frozen = {}, {}
        for name in self.NAMES:
            self.base[name], v = _soft_rounding(start[name])
            self.frozen[name] = torch.zeros_like(v, dtype=torch.bool)
            setattr(self, f"v_{name}", torch.nn.Parameter(v))

    def values(self, hard: bool = False) -> dict[str, Tensor]:
        """Per attribute, the value in steps: base + the learnt offset, rounded to 0 or 1 where frozen (or
        everywhere when ``hard``)."""
        out = {}
        for name in self.NAMES:
            h = _h(getattr(self, f"v_{name}"))
            rounded = torch.round(h.detach())
            out[name] = self.base[name] + (rounded if hard else torch.where(self.frozen[name], rounded, h))
        out["cells"] = out["cells"].clamp_min(0)
        out["opacities"] = out["opacities"].clamp_max(0)
        return out

    def freeze(self, fraction: float) -> None:
        """Round and freeze the offsets until ``fraction`` of them are frozen, those nearest 0 or 1 first (their
        rounding costs least; the ones left free learn to make up for it)."""
        for name in self.NAMES:
            h = _h(getattr(self, f"v_{name}")).detach()
            if h.numel() == 0:
                continue
            todo = int(round(fraction * h.numel())) - int(self.frozen[name].sum())
            if todo <= 0:
                continue
            closeness = (h - 0.5).abs().masked_fill(self.frozen[name], -1.0).reshape(-1)
            chosen = closeness.topk(todo).indices
            self.frozen[name].view(-1)[chosen] = True

    def forward(self, hard: bool = False) -> Splats:
        u = self.values(hard)
        means = self.origin + (u["cells"] + 0.5) * self.pos_step
        log_scales = u["scales"] * self.step["log_scale"][:, None]
        xyz = u["rotations"] * self.step["rotation"][:, None]
        w = torch.sqrt((1 - (xyz ** 2).sum(1, keepdim=True)).clamp_min(1e-12))
        log_alpha = u["opacities"] * self.step["log_opacity"]
        # alpha = 1 (stored exactly) would make the logit infinite and its gradient undefined
        logits = torch.logit(torch.exp(log_alpha).clamp(max=1 - 1e-7))
        color = u["colors"] * self.step["color"][:, None]
        sh = self._vq_sh(u["sh_codebook"]) if self.vq else u["sh"] * self.step["sh"][:, None, None] * self.sh_mask
        dc = ((color - 0.5) / C0)[:, None]
        return Splats(means=means, quats=torch.cat([w, xyz], 1), log_scales=log_scales, opacity_logits=logits,
                      sh=torch.cat([dc, sh], 1))

    def _vq_sh(self, flat: Tensor) -> Tensor:
        """(N, K - 1, 3) SH gathered from the (flattened) codebooks in ``flat`` by the fixed labels."""
        parts = []
        for b in range(1, len(self.q.sh_codebooks) + 1):
            book = flat[self.book_offsets[b - 1]:self.book_offsets[b]].reshape(-1, 2 * b + 1, 3)
            labels = torch.from_numpy(self.q.sh_labels[:, b - 1])
            parts.append(book[labels.clamp_min(0)] * (labels >= 0).to(flat.dtype)[:, None, None])
        return torch.cat(parts, 1) * self.sh_step_vq

    def quantized(self) -> Quantized:
        """The learnt integers as a :class:`Quantized`, re-sorted into Morton order. A splat whose scales
        moved into another size octave gets its position re-gridded at its new precision."""
        with torch.no_grad():
            ints = {k: v.numpy().astype(np.int64) for k, v in self.values(hard=True).items()}
        q = self.q
        books = q.sh_codebooks
        if self.vq:
            flat = ints.pop("sh_codebook")
            books = [flat[self.book_offsets[b]:self.book_offsets[b + 1]].reshape(book.shape)
                     for b, book in enumerate(q.sh_codebooks)]
            ints["sh"] = gather_sh(q.sh_labels, books, q.sh_degree)
        else:
            ints["sh"] = ints["sh"] * self.sh_mask.numpy().astype(np.int64)
        p = position_levels(ints["scales"], q.levels, q.params)
        cells = ints["cells"]
        moved = p != self.p
        if moved.any():
            x = self.origin.numpy() + (cells[moved] + 0.5) * self.pos_step.numpy()[moved]
            cells[moved] = positions.grid_coords(x, self.origin.numpy(), q.params["position_step"], p[moved])
        cell_bits = positions.choose_cell_bits(cells, p)
        order = positions.morton_order(cells, p, cell_bits)
        rows = torch.from_numpy(order)
        with torch.no_grad():
            continuous = self.forward(hard=True)
        return replace(q, levels=q.levels[order], scales=ints["scales"][order], rotations=ints["rotations"][order],
                       cells=cells[order], cell_bits=cell_bits, colors=ints["colors"][order],
                       opacities=ints["opacities"][order], sh_degrees=q.sh_degrees[order], sh=ints["sh"][order],
                       sh_labels=q.sh_labels[order] if q.sh_labels is not None else None, sh_codebooks=books,
                       source=q.source[order] if q.source is not None else None,
                       continuous=continuous[rows])


def training_cameras(splats: Splats, cameras: Sequence[Camera] = ()) -> list[Camera]:
    """The views fine-tuning learns from: :data:`VIEWS` orbit views over three elevations, plus ``cameras``."""
    return significance_cameras(splats, VIEWS, WIDTH, HEIGHT, cameras)


def finetune(q: Quantized, steps: int, original: Splats, cameras: Sequence[Camera] = (),
             targets: list[Tensor] | None = None, seed: int = 0, lr: float = LR,
             on_step: Callable[[int, float], None] | None = None) -> Quantized:
    """``q`` fine-tuned for ``steps`` steps: the integers whose renders best match ``original``'s.

    Args:
        q: from :func:`splatfield.compress.codec.quantize` (with its continuous values).
        original: the scene the renders must match (before pruning).
        cameras: extra training views beside the orbit ones.
        targets: the original's renders of ``training_cameras(original, cameras)`` (computed when None).
        lr: Adam's learning rate in quantisation steps per iteration.
        on_step: called with (step, loss) after each step.
    """
    if steps < 0:
        raise ValueError(f"fine-tuning steps must be >= 0, got {steps}")
    if steps == 0 or len(q) == 0:
        return q
    from ..render import render

    cams = training_cameras(original, cameras)
    if targets is None:
        with torch.no_grad():
            targets = [render(original, c).rgb.clamp(0, 1) for c in cams]
    model = _QuantizedParams(q)
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    g = torch.Generator().manual_seed(seed)
    soft = int(SOFT * steps)
    stage_len = max((steps - soft) // STAGES, 1)
    for step in range(steps):
        if step >= soft and (step - soft) % stage_len == 0:
            model.freeze(min((step - soft) // stage_len + 1, STAGES) / (STAGES + 1))
        v = int(torch.randint(len(cams), (1,), generator=g))
        loss = (render(model(), cams[v]).rgb - targets[v].to(torch.float64)).abs().pow(LOSS_POWER).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        if on_step is not None:
            on_step(step, float(loss.detach()))
        if not math.isfinite(float(loss.detach())):
            return q
    return model.quantized()
