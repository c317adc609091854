"""Fitting 3DGS scenes to posed photos: datasets, the optimiser with densification, evaluation and reports."""

from .config import FitConfig
from .dataset import Dataset, load_dataset, split_views
from .evaluate import EvalResult, evaluate
from .trainer import FitDivergedError, StepStats, fit

__all__ = ["Dataset", "EvalResult", "FitConfig", "FitDivergedError", "StepStats", "evaluate", "fit", "load_dataset",
           "split_views"]
