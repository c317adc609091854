"""The densification of the 3DGS paper (graphdeco-inria), with gsplat's ``DefaultStrategy`` defaults."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import torch
from torch import Tensor

from ..params import GaussianParameters
from . import ops
from .base import StepInfo, Strategy


@dataclass
class DefaultStrategy(Strategy):
    """Clone small and split large Gaussians whose mean screen-space positional gradient is high; prune the
    nearly transparent and (after the first opacity reset) the too large; reset opacities periodically.

    The gradient is measured in normalised device coordinates (pixels x W/2, H/2), as graphdeco's threshold
    of 2e-4 is, and averaged over the steps in which the Gaussian was visible since the last refinement.

    Args:
        scene_scale: lengths ``grow_scale3d`` and ``prune_scale3d`` are relative to (the camera radius x 1.1).
        grow_grad2d: the gradient above which a Gaussian is densified.
        grow_scale3d: clone below this size (times ``scene_scale``), split above.
        prune_opacity: prune below this opacity.
        prune_scale3d: prune larger than this (times ``scene_scale``), after the first reset.
        refine_start, refine_stop, refine_every: refinement runs at steps ``refine_start < s < refine_stop``
            with ``s % refine_every == 0``.
        reset_every: opacities are clamped to 2 x ``prune_opacity`` every this many steps (before
            ``refine_stop``).
        max_splats: a budget (None: none): when more Gaussians qualify than it leaves room for, those with the
            highest gradients are densified.
    """

    scene_scale: float = 1.0
    grow_grad2d: float = 2e-4
    grow_scale3d: float = 0.01
    prune_opacity: float = 0.005
    prune_scale3d: float = 0.1
    refine_start: int = 500
    refine_stop: int = 15_000
    refine_every: int = 100
    reset_every: int = 3000
    max_splats: int | None = None

    name = "default"
    needs_means2d_grad = True

    def __post_init__(self) -> None:
        self._grad = torch.zeros(0)
        self._count = torch.zeros(0)

    def _accumulate(self, n: int, info: StepInfo) -> None:
        if info.means2d_grad is None:
            raise ValueError("the default strategy needs the gradient of the projected means")
        g = info.means2d_grad.detach().to(torch.float64).reshape(-1, 2)
        if len(self._grad) != n:  # the first step
            self._grad = torch.zeros(n, dtype=torch.float64, device=g.device)
            self._count = torch.zeros(n, dtype=torch.float64, device=g.device)
        self._grad, self._count = self._grad.to(g.device), self._count.to(g.device)  # restored on the CPU
        visible = info.radii.detach().reshape(-1).to(g.device) > 0
        ndc = g * torch.tensor([info.width / 2, info.height / 2], dtype=torch.float64, device=g.device)
        self._grad += torch.where(visible, ndc.norm(dim=-1), 0.0)
        self._count += visible

    def after_step(self, params: GaussianParameters, step: int, info: StepInfo,
                   generator: torch.Generator) -> dict[str, int]:
        if step >= self.refine_stop:
            return {}
        self._accumulate(len(params), info)
        done: dict[str, int] = {}
        if step > self.refine_start and step % self.refine_every == 0:
            done = self._refine(params, step, generator)
        if step > 0 and step % self.reset_every == 0:
            ops.reset_opacity(params, 2 * self.prune_opacity)
        return done

    def _refine(self, params: GaussianParameters, step: int, generator: torch.Generator) -> dict[str, int]:
        device = params["means"].device
        grads = (self._grad / self._count.clamp_min(1)).to(device)
        high = grads > self.grow_grad2d
        room = len(params) if self.max_splats is None else max(self.max_splats - len(params), 0)
        if int(high.sum()) > room:  # each clone or split adds one Gaussian
            keep = torch.topk(torch.where(high, grads, -1.0), room).indices
            high = torch.zeros_like(high)
            high[keep] = True
        size = params["log_scales"].detach().exp().amax(-1)
        small = size <= self.grow_scale3d * self.scene_scale
        n_clone = ops.duplicate(params, high & small)
        # clones are not split in the same refinement
        split_mask = torch.cat([high & ~small, torch.zeros(n_clone, dtype=torch.bool, device=device)])
        n_split = ops.split(params, split_mask, generator)
        opac = torch.sigmoid(params["opacity_logits"].detach())
        prune = opac < self.prune_opacity
        if step > self.reset_every:
            prune |= params["log_scales"].detach().exp().amax(-1) > self.prune_scale3d * self.scene_scale
        n_prune = ops.remove(params, prune)
        self._grad = torch.zeros(len(params), dtype=torch.float64, device=device)
        self._count = torch.zeros(len(params), dtype=torch.float64, device=device)
        return {"cloned": n_clone, "split": n_split, "pruned": n_prune}

    def initial_opacity(self) -> float:
        return 0.1

    def state_tensors(self) -> dict[str, Tensor]:
        return {"grad2d": self._grad.cpu().clone(), "count": self._count.cpu().clone()}

    def load_state_tensors(self, saved: Mapping[str, Tensor]) -> None:
        self._grad = saved["grad2d"].clone()
        self._count = saved["count"].clone()

