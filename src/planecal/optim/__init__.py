"""Optimiser layer: sparse Levenberg-Marquardt (Schur complement), its dense adapter, robust losses, covariances."""

from .dense import DenseFit, DenseProblem, dense_lm, dense_system
from .lm import (
    LeastSquaresProblem,
    LMOptions,
    LMResult,
    SchurSystem,
    Stop,
    levenberg_marquardt,
    schur_covariance,
)
from .loss import Loss, make_loss

__all__ = [
    "DenseFit",
    "DenseProblem",
    "dense_lm",
    "dense_system",
    "LMOptions",
    "LMResult",
    "LeastSquaresProblem",
    "Loss",
    "SchurSystem",
    "Stop",
    "levenberg_marquardt",
    "make_loss",
    "schur_covariance",
]
