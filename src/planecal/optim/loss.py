"""Robust loss functions for iteratively reweighted least squares.

A loss ``rho(s)`` acts on the squared residual norm ``s = |r|^2 / scale^2`` of one observation.
The bundle minimises ``0.5 * sum scale^2 rho(s)``; linearising with the weight
``w = rho'(s)`` (IRLS, the first-order Triggs correction) keeps the normal equations
positive semi-definite.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._errors import InputError

__all__ = ["Loss", "make_loss"]


@dataclass(frozen=True)
class Loss:
    """A robust loss; ``kind`` is ``"linear"`` (plain least squares), ``"huber"`` or ``"cauchy"``.

    ``scale`` is the residual norm (pixels) where the loss departs from the quadratic.
    """

    kind: str = "linear"
    scale: float = 1.0

    def rho(self, s: np.ndarray) -> np.ndarray:
        """Loss of the squared norms ``s`` (already divided by scale^2)."""
        if self.kind == "linear":
            return s
        if self.kind == "huber":
            return np.where(s <= 1.0, s, 2.0 * np.sqrt(s) - 1.0)
        return np.log1p(s)

    def weight(self, s: np.ndarray) -> np.ndarray:
        """IRLS weight ``rho'(s)``."""
        if self.kind == "linear":
            return np.ones_like(s)
        if self.kind == "huber":
            return np.where(s <= 1.0, 1.0, 1.0 / np.sqrt(np.maximum(s, 1e-300)))
        return 1.0 / (1.0 + s)


def make_loss(kind: str = "linear", scale: float = 1.0) -> Loss:
    """Validated :class:`Loss`."""
    if kind not in ("linear", "huber", "cauchy"):
        raise InputError(f"unknown loss {kind!r}; use linear, huber or cauchy")
    if not (scale > 0 and np.isfinite(scale)):
        raise InputError(f"loss scale must be a positive number, got {scale}")
    return Loss(kind, float(scale))
