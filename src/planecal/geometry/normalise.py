"""Conditioning normalisers: the similarities that make linear estimation well conditioned.

Every linear estimator of planecal (DLT homographies, the M-matrix, Tsai's RAC, the
factorisation, the two-plane maps, the wide-angle start) first maps its points by a similarity
``T = [[s, 0, -s c], [0, 1]]`` (Hartley 1997, "In defense of the eight-point algorithm"): the
centroid ``c`` goes to the origin and the points get a fixed spread. A normaliser changes only
the rounding of the estimate, never its value, so the choice of spread is free; the callers keep
the one their reference uses:

* ``spread="mean"``: mean distance ``sqrt 2`` (Hartley's choice; homographies, two-plane maps);
* ``spread="rms"``: RMS distance 1 (the factorisation's board normaliser, the M-matrix, the
  wide-angle start);
* ``centre=False``: a pure scale about the origin (Tsai's RAC, whose unknowns are tied to the
  world origin);
* :func:`image_normaliser`: from the image size alone (the factorisation's ``N_i``).

One core (:func:`similarity_normaliser`) serves them all, batched over leading dimensions and
with an optional mask of the real points of padded batches.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

__all__ = ["similarity_normaliser", "image_normaliser", "apply_similarity"]


def similarity_normaliser(
    points,
    mask=None,
    *,
    spread: Literal["mean", "rms"] = "mean",
    radius: float | None = None,
    centre: bool = True,
    scale=None,
) -> np.ndarray:
    """Isotropic similarity ``T`` that centres the points and fixes their spread.

    Parameters
    ----------
    points
        (..., N, D) points (any unit, any D; typically 2 or 3).
    mask
        (..., N) boolean, True for the real points of a padded batch (default: all).
    spread
        ``"mean"``: the mean distance from the centroid becomes ``radius`` (default ``sqrt 2``,
        Hartley); ``"rms"``: the RMS distance becomes ``radius`` (default 1).
    radius
        Target spread (see ``spread``).
    centre
        False: no translation; the spread is measured from the origin (a pure scale).
    scale
        (...) or scalar: use this scale factor instead of the measured one (the centroid is
        still measured), e.g. one scale shared by several point sets.

    Returns
    -------
    T
        (..., D+1, D+1) with ``T (p, 1) = (s (p - c), 1)``. A set without spread (all points
        equal) gets ``s = radius``.
    """
    p = np.asarray(points, dtype=np.float64)
    D = p.shape[-1]
    coords = [p[..., k] for k in range(D)]
    if mask is None:
        w = None
        n = float(p.shape[-2])
    else:
        w = np.asarray(mask, dtype=bool).astype(np.float64)
        n = np.maximum(w.sum(-1), 1.0)

    def mean(a):
        return (a if w is None else a * w).sum(-1) / n

    if centre:
        # unmasked: the column sums of numpy's ``mean(0)``; masked: per coordinate (the DLT's)
        c = [mean(x) for x in coords] if w is not None else list(np.moveaxis(p.sum(-2) / n, -1, 0))
        d = [x - ck[..., None] for x, ck in zip(coords, c)]
    else:
        c = [np.zeros(p.shape[:-2]) for _ in coords]
        d = coords
    if scale is None:
        if spread == "mean":
            dist = np.hypot(d[0], d[1]) if D == 2 else np.sqrt(sum(x * x for x in d))
            sp = mean(dist)
            r = np.sqrt(2.0) if radius is None else radius
        elif spread == "rms":
            sp = np.sqrt(mean(sum(x * x for x in d)))
            r = 1.0 if radius is None else radius
        else:
            raise ValueError(f"similarity_normaliser: spread must be 'mean' or 'rms', got {spread!r}")
        s = r / np.where(sp > 0, sp, 1.0)
    else:
        s = np.broadcast_to(np.asarray(scale, dtype=np.float64), p.shape[:-2])
    T = np.zeros(p.shape[:-2] + (D + 1, D + 1))
    for k in range(D):
        T[..., k, k] = s
        T[..., k, D] = -s * c[k]
    T[..., D, D] = 1.0
    return T


def image_normaliser(image_size) -> np.ndarray:
    """Similarity of an image from its size alone: centre ``((W-1)/2, (H-1)/2)`` to 0, scale
    ``2/max(W, H)`` (so the image spans [-1, 1] along its longer side).

    Parameters
    ----------
    image_size
        ``(width, height)`` in pixels.

    Returns
    -------
    (3, 3) similarity.
    """
    w, h = float(image_size[0]), float(image_size[1])
    s = 2.0 / max(w, h)
    return np.array([[s, 0.0, -s * (w - 1) / 2.0], [0.0, s, -s * (h - 1) / 2.0], [0.0, 0.0, 1.0]])


def apply_similarity(T: np.ndarray, points) -> np.ndarray:
    """``s p + t`` for a normaliser ``T (..., D+1, D+1)`` and points ``(..., N, D)``."""
    p = np.asarray(points, dtype=np.float64)
    D = p.shape[-1]
    return p * T[..., 0, 0, None, None] + T[..., None, :D, D]
