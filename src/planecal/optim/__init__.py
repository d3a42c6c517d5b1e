"""Optimiser layer: sparse Levenberg-Marquardt (Schur complement), robust losses, covariances."""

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
