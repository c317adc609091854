"""The interface every densification strategy implements, and what a training step tells it."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass

import torch
from torch import Tensor

from ..params import GaussianParameters


@dataclass
class StepInfo:
    """What one training step's render and backward tell the strategy.

    Attributes:
        means2d_grad: (N, 2) gradient of the loss with respect to the projected centres, in pixels (None
            when the strategy did not ask for it).
        radii: (N,) pixel radii of the render; 0 where a Gaussian was culled.
        width, height: the rendered image size.
        lr_means: the step's learning rate of the means.
    """

    means2d_grad: Tensor | None
    radii: Tensor
    width: int
    height: int
    lr_means: float


class Strategy(ABC):
    """Adds, removes and moves Gaussians between optimiser steps (gsplat's ``Strategy`` split).

    A strategy's running state is tensors only (:meth:`state_tensors`), so that a checkpoint holds it and a
    resumed fit takes the same path; every random draw uses the generator it is given.
    """

    name: str = ""
    needs_means2d_grad: bool = False

    @abstractmethod
    def after_step(self, params: GaussianParameters, step: int, info: StepInfo,
                   generator: torch.Generator) -> dict[str, int]:
        """Run after optimiser step ``step`` (0-based); returns counts of what it did (for the log)."""

    def regulariser(self, params: GaussianParameters) -> Tensor | None:
        """A loss term the strategy adds to the photometric loss (None: nothing)."""
        return None

    def initial_opacity(self) -> float:
        """Opacity the first Gaussians start with."""
        return 0.1

    def initial_scale_factor(self) -> float:
        """Multiplier of the first Gaussians' nearest-neighbour size."""
        return 1.0

    def state_tensors(self) -> dict[str, Tensor]:
        return {}

    def load_state_tensors(self, saved: Mapping[str, Tensor]) -> None:  # noqa: B027  (stateless by default)
        """Restore what :meth:`state_tensors` returned."""
