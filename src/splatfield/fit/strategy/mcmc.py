"""3D Gaussian Splatting as Markov Chain Monte Carlo (Kheradmand et al. 2024), with gsplat's ``MCMCStrategy``
defaults: a fixed budget of Gaussians, so that time and memory per step stay bounded."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from ..params import GaussianParameters
from . import ops
from .base import StepInfo, Strategy


@dataclass
class MCMCStrategy(Strategy):
    """Relocate dead Gaussians (opacity <= ``min_opacity``) onto live ones and grow by ``growth`` per refinement
    up to ``max_splats``, with the paper's opacity / scale correction; perturb every mean each step with noise
    ``noise_lr`` x lr_means, shaped by its covariance and gated to the nearly transparent; regularise opacity
    and size (L1 on sigmoid(logits) and on exp(log_scales), each weighted 0.01).

    Args:
        max_splats: the budget.
        growth: the count is multiplied by this (at most up to the budget) at each refinement.
        refine_start, refine_stop, refine_every: refinement at steps ``refine_start < s < refine_stop`` with
            ``s % refine_every == 0``.
    """

    max_splats: int = 1_000_000
    growth: float = 1.05
    min_opacity: float = 0.005
    noise_lr: float = 5e5
    refine_start: int = 500
    refine_stop: int = 25_000
    refine_every: int = 100
    opacity_reg: float = 0.01
    scale_reg: float = 0.01

    name = "mcmc"

    def after_step(self, params: GaussianParameters, step: int, info: StepInfo,
                   generator: torch.Generator) -> dict[str, int]:
        done: dict[str, int] = {}
        if self.refine_start < step < self.refine_stop and step % self.refine_every == 0:
            dead = torch.sigmoid(params["opacity_logits"].detach()) <= self.min_opacity
            done["relocated"] = ops.relocate(params, dead, self.min_opacity, generator)
            target = min(self.max_splats, int(self.growth * len(params)))
            done["added"] = ops.sample_add(params, target - len(params), self.min_opacity, generator)
        ops.inject_noise(params, info.lr_means * self.noise_lr, generator, self.min_opacity)
        return done

    def regulariser(self, params: GaussianParameters) -> Tensor | None:
        return (self.opacity_reg * torch.sigmoid(params["opacity_logits"]).mean()
                + self.scale_reg * params["log_scales"].exp().mean())

    def initial_opacity(self) -> float:
        return 0.5

    def initial_scale_factor(self) -> float:
        return 0.1
