"""Densification strategies (gsplat's split): the 3DGS paper's clone / split / prune / reset, and MCMC."""

from .base import StepInfo, Strategy
from .default import DefaultStrategy
from .mcmc import MCMCStrategy

__all__ = ["DefaultStrategy", "MCMCStrategy", "StepInfo", "Strategy"]
