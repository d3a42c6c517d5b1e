"""3-D measurement: least-squares intersection of the lines of sight of two or more cameras.

Wei & Ma 1994 §V-B (stereo reconstruction by the midpoint of the common perpendicular),
spec ``two_plane.md`` §2.6. Any camera that implements the line-of-sight interface
``rays(pixels) -> (origins (N, 3), unit dirs (N, 3), valid (N,))`` in a common world frame
takes part: :class:`planecal.models.PosedCamera` (physical models) and
:class:`planecal.solvers.twoplane.TwoPlaneCamera` (implicit model).

For each point, with the valid rays ``(o_k, d_k)`` (``|d_k| = 1``)::

    X = argmin sum_k |(I - d_k d_k^T)(X - o_k)|^2,   i.e.   sum_k (I - d_k d_k^T) X = sum_k (I - d_k d_k^T) o_k

For two rays ``X`` is the midpoint of their common perpendicular. The reported distance is the
length of that perpendicular (two rays) or the RMS distance of ``X`` from the rays (more).
Points with fewer than two valid rays, or whose rays are (nearly) parallel (the 3x3 system is
singular to ``rcond``), are invalid: NaN and ``valid = False``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .._errors import InputError
from .._perf import single_threaded_blas

__all__ = ["Measurement", "intersect_lines", "measure"]


@dataclass
class Measurement:
    """Triangulated points.

    Attributes
    ----------
    points
        (N, 3) least-squares intersections in the world frame of the cameras (mm).
    distance
        (N,) closest-approach distance (mm): for two rays the length of the common
        perpendicular, for more the RMS distance of the point from its rays.
    valid
        (N,) False where fewer than two valid rays remain or the rays are parallel (NaN there).
    n_rays
        (N,) number of valid rays used per point.
    """

    points: np.ndarray
    distance: np.ndarray
    valid: np.ndarray
    n_rays: np.ndarray


def intersect_lines(origins, dirs, valid=None, *, rcond: float = 1e-12) -> Measurement:
    """Least-squares intersection of K lines per point, vectorised over N points.

    Parameters
    ----------
    origins, dirs
        (K, N, 3) a point of each line and its direction (need not be unit).
    valid
        (K, N) boolean, False for rays to ignore; non-finite rays are ignored too.
    rcond
        Relative smallest eigenvalue of the 3x3 normal matrix below which the point is
        undetermined (parallel rays: ``1 - cos(angle) < rcond``).

    Returns
    -------
    Measurement
    """
    o = np.asarray(origins, dtype=np.float64)
    d = np.asarray(dirs, dtype=np.float64)
    if o.ndim != 3 or o.shape[-1] != 3 or d.shape != o.shape:
        raise InputError(f"origins and dirs must have the same shape (K, N, 3), got {o.shape} and {d.shape}")
    with np.errstate(invalid="ignore", divide="ignore"):
        d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    ok = np.all(np.isfinite(o), -1) & np.all(np.isfinite(d), -1)
    if valid is not None:
        ok &= np.asarray(valid, dtype=bool).reshape(ok.shape)
    w = ok.astype(np.float64)
    o = np.where(ok[..., None], o, 0.0)
    d = np.where(ok[..., None], d, 0.0)
    P = w[..., None, None] * np.eye(3) - d[..., :, None] * d[..., None, :]  # (K, N, 3, 3)
    A = P.sum(0)
    b = np.einsum("knij,knj->ni", P, o)
    n_rays = ok.sum(0)
    ev = np.linalg.eigvalsh(A)
    good = (n_rays >= 2) & (ev[:, 0] > rcond * np.maximum(ev[:, 2], 1e-300))
    X = np.full((A.shape[0], 3), np.nan)
    if good.any():
        X[good] = np.linalg.solve(A[good], b[good][..., None])[..., 0]
    r = X[None] - o
    perp = r - np.einsum("kni,kni->kn", r, d)[..., None] * d
    dist2 = np.where(ok, np.einsum("kni,kni->kn", perp, perp), 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        rms = np.sqrt(dist2.sum(0) / np.maximum(n_rays, 1))
        two = np.sqrt(dist2).sum(0)
    dist = np.where(n_rays == 2, two, rms)
    dist[~good] = np.nan
    return Measurement(X, dist, good, n_rays)


@single_threaded_blas
def measure(cameras: Sequence, pixels, *, rcond: float = 1e-12) -> Measurement:
    """Triangulate corresponding pixels of two or more cameras (any kind with ``rays``).

    Parameters
    ----------
    cameras
        K >= 2 cameras in one world frame, each with ``rays(pixels (N, 2)) -> (origins (N, 3),
        dirs (N, 3), valid (N,))`` (:class:`~planecal.models.PosedCamera`,
        :class:`~planecal.solvers.twoplane.TwoPlaneCamera`).
    pixels
        K arrays (N, 2) of corresponding pixels (or one (K, N, 2) array); NaN marks a missing
        observation.
    rcond
        See :func:`intersect_lines`.

    Returns
    -------
    Measurement
        Points in the world frame, closest-approach distances, validity.
    """
    cams = list(cameras)
    if len(cams) < 2:
        raise InputError(f"measure needs at least two cameras, got {len(cams)}")
    for i, c in enumerate(cams):
        if not callable(getattr(c, "rays", None)):
            raise InputError(
                f"camera {i} ({type(c).__name__}) has no rays(pixels) method",
                hint="pass PosedCamera or TwoPlaneCamera objects (a calibrated camera with its pose)",
            )
    try:
        pix = [np.asarray(p, dtype=np.float64) for p in pixels]
    except (TypeError, ValueError) as exc:
        raise InputError(f"pixels: expected K arrays of shape (N, 2): {exc}") from None
    if len(pix) != len(cams):
        raise InputError(f"{len(cams)} cameras but {len(pix)} pixel arrays")
    shapes = {p.shape for p in pix}
    if len(shapes) != 1 or pix[0].ndim != 2 or pix[0].shape[1] != 2:
        raise InputError(f"pixels: expected K arrays of the same shape (N, 2), got {sorted(shapes)}")
    o, d, v = [], [], []
    for cam, p in zip(cams, pix):
        oo, dd, vv = cam.rays(p)
        o.append(np.asarray(oo, dtype=np.float64))
        d.append(np.asarray(dd, dtype=np.float64))
        v.append(np.asarray(vv, dtype=bool) & np.all(np.isfinite(p), axis=1))
    return intersect_lines(np.stack(o), np.stack(d), np.stack(v), rcond=rcond)
