"""3-D measurement: least-squares intersection of the lines of sight of two or more cameras.

Wei & Ma 1994 §V-B (stereo reconstruction by the midpoint of the common perpendicular),
docs/methods/twoplane.md §1.2. Any camera that implements the line-of-sight interface
``rays(pixels) -> (origins (N, 3), unit dirs (N, 3), valid (N,))`` in a common world frame
(:class:`planecal.models.LineOfSight`) takes part: :class:`planecal.models.PosedCamera`
(physical models), :class:`planecal.solvers.twoplane.TwoPlaneCamera` (implicit model) and
:class:`planecal.solvers.radial_invariants.CorrectedPosedCamera` (corrected pixels).

For each point, with the valid rays ``(o_k, d_k)`` (``|d_k| = 1``)::

    X = argmin sum_k |(I - d_k d_k^T)(X - o_k)|^2,   i.e.   sum_k (I - d_k d_k^T) X = sum_k (I - d_k d_k^T) o_k

For two rays ``X`` is the midpoint of their common perpendicular. The reported distance is the
length of that perpendicular (two rays) or the RMS distance of ``X`` from the rays (more).

A point is **invalid** (NaN, ``valid = False``, and ``reason`` says why) when

* fewer than two valid lines of sight remain (not seen, outside a camera's valid region);
* the 3x3 system is singular to ``rcond`` (exactly parallel lines of sight);
* its **triangulation angle** is below ``min_angle_deg`` (default
  :data:`MIN_TRIANGULATION_ANGLE_DEG` = 1 degree). The triangulation angle of a point is the
  largest angle, over the pairs of its cameras, between the lines from the point to the two
  perspective centres (the cameras' ``centre``, or the centre of a ``cam_from_world`` pose;
  for a camera without either, its line-of-sight direction). It is 0 for the same camera
  given twice or two cameras at one place, whatever the pixels: their lines of sight then
  meet at the common centre (distance 0), an answer that measures nothing. The depth error
  grows as ``1/angle``: at 1 degree, 0.1 px of noise at f = 1000 px already gives ~1 % of
  the distance.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .._errors import InputError
from .._perf import single_threaded_blas
from .._util import as_real_array, is_real
from ..models.camera import LineOfSight
from ..observations import outside_image

__all__ = ["Measurement", "MIN_TRIANGULATION_ANGLE_DEG", "intersect_lines", "measure"]

MIN_TRIANGULATION_ANGLE_DEG = 1.0


@dataclass
class Measurement:
    """Triangulated points.

    Attributes
    ----------
    points
        (N, 3) least-squares intersections in the world frame of the cameras, in its length unit (that
        of the cameras' calibration: their board or plane coordinates, e.g. mm; ``units`` of their
        observations, which ``planecal measure`` records).
    distance
        (N,) closest-approach distance (the same unit): for two rays the length of the common
        perpendicular, for more the RMS distance of the point from its rays.
    valid
        (N,) False where fewer than two valid rays remain, the rays are parallel or the
        triangulation angle is below the threshold (NaN there).
    n_rays
        (N,) number of valid rays used per point.
    angle_deg
        (N,) triangulation angle (degrees; see the module docstring), NaN with fewer than two
        rays.
    reason
        (N,) why each point is invalid (``""`` for a valid point).
    """

    points: np.ndarray
    distance: np.ndarray
    valid: np.ndarray
    n_rays: np.ndarray
    angle_deg: np.ndarray | None = None
    reason: list[str] | None = None


def intersect_lines(origins, dirs, valid=None, *, rcond: float = 1e-12, centres=None,
                    min_angle_deg: float = MIN_TRIANGULATION_ANGLE_DEG) -> Measurement:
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
    centres
        (K, 3) or (K, N, 3) perspective centres of the lines' cameras (world), NaN where
        unknown: the triangulation angle is measured between the lines from the point to the
        centres; without a centre, the line's direction is used.
    min_angle_deg
        Smallest accepted triangulation angle (degrees, >= 0); see the module docstring.

    Returns
    -------
    Measurement
    """
    o = np.asarray(origins, dtype=np.float64)
    d = np.asarray(dirs, dtype=np.float64)
    if o.ndim != 3 or o.shape[-1] != 3 or d.shape != o.shape:
        raise InputError(f"origins and dirs must have the same shape (K, N, 3), got {o.shape} and {d.shape}")
    if not (is_real(min_angle_deg) and 0.0 <= min_angle_deg < 90.0):  # (no "1", True or NaN)
        raise InputError(f"min_angle_deg must be a number of degrees in [0, 90), got {min_angle_deg!r}")
    min_angle = float(min_angle_deg)
    if not (is_real(rcond) and 0.0 <= rcond < 1.0):  # (NaN made every point invalid without a word)
        raise InputError(f"rcond must be a number in [0, 1) (the relative smallest eigenvalue), got {rcond!r}",
                         hint="leave it at its default 1e-12 unless you know why")
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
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
    solvable = (n_rays >= 2) & (ev[:, 0] > rcond * np.maximum(ev[:, 2], 1e-300))
    X = np.full((A.shape[0], 3), np.nan)
    if solvable.any():
        X[solvable] = np.linalg.solve(A[solvable], b[solvable][..., None])[..., 0]
    angle = _triangulation_angle(X, d, ok, centres)
    good = solvable & (angle >= min_angle)
    r = X[None] - o
    perp = r - np.einsum("kni,kni->kn", r, d)[..., None] * d
    dist2 = np.where(ok, np.einsum("kni,kni->kn", perp, perp), 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        rms = np.sqrt(dist2.sum(0) / np.maximum(n_rays, 1))
        two = np.sqrt(dist2).sum(0)
    dist = np.where(n_rays == 2, two, rms)
    dist[~good] = np.nan
    X[~good] = np.nan
    reason = [""] * len(good)
    for k in np.flatnonzero(~good):  # invalid points only, to word their reason
        if n_rays[k] < 2:
            reason[k] = f"fewer than two valid lines of sight ({int(n_rays[k])})"
        elif not solvable[k]:
            reason[k] = "parallel lines of sight: the intersection is undetermined"
        else:
            reason[k] = (f"triangulation angle {angle[k]:.3g} deg below min_angle_deg = {min_angle:g} "
                         "(the same camera twice, cameras at one place, or a point too far away)")
    return Measurement(X, dist, good, n_rays, angle, reason)


def _triangulation_angle(X, d, ok, centres) -> np.ndarray:
    """(N,) largest angle (deg, in [0, 90]) between the lines of sight of each point's pairs of rays.

    The line of ray k is taken from the point X to its camera centre where the centre is known
    (and X is), else along the ray's direction ``d`` (K, N, 3). 0 when a centre coincides with
    X (a point at a camera centre is not measured by that camera).
    """
    u = d.copy()
    if centres is not None:
        c = np.asarray(centres, dtype=np.float64)
        c = np.broadcast_to(c[:, None, :] if c.ndim == 2 else c, d.shape)
        have = np.all(np.isfinite(c), -1) & np.all(np.isfinite(X), -1)[None]
        u = np.where(have[..., None], c - np.where(np.isfinite(X), X, 0.0)[None], d)
    K = u.shape[0]
    best = np.full(u.shape[1], np.nan)
    for i in range(K):  # K (cameras) is small; vectorised over the points
        for j in range(i + 1, K):
            s = np.linalg.norm(np.cross(u[i], u[j]), axis=-1)
            cth = np.abs(np.einsum("ni,ni->n", u[i], u[j]))
            a = np.degrees(np.arctan2(s, cth))
            a = np.where(ok[i] & ok[j], a, np.nan)
            best = np.fmax(best, a)
    return best


@single_threaded_blas
def measure(cameras: Sequence[LineOfSight], pixels: ArrayLike | Sequence[ArrayLike], *, rcond: float = 1e-12,
            min_angle_deg: float = MIN_TRIANGULATION_ANGLE_DEG) -> Measurement:
    """Triangulate corresponding pixels of two or more cameras (any :class:`~planecal.models.LineOfSight`).

    Parameters
    ----------
    cameras
        K >= 2 cameras in one world frame, each with ``rays(pixels (N, 2)) -> (origins (N, 3),
        dirs (N, 3), valid (N,))``: :class:`~planecal.models.PosedCamera`,
        :class:`~planecal.solvers.twoplane.TwoPlaneCamera`,
        :class:`~planecal.solvers.radial_invariants.CorrectedPosedCamera`; or a
        :class:`~planecal.solvers.results.CalibrationResult` with ``cam_from_world`` (``planecal.load`` of a
        known-plane calibration), taken as its posed camera, as ``planecal measure --camera`` does.
    pixels
        K arrays (N, 2) of corresponding pixels (or one (K, N, 2) array); NaN marks a missing
        observation.
    rcond, min_angle_deg
        See :func:`intersect_lines`: points whose lines of sight are parallel or meet at a
        triangulation angle below ``min_angle_deg`` (default 1 degree) are invalid, with the
        reason in :attr:`Measurement.reason`.

    Returns
    -------
    Measurement
        Points (N, 3) in the world frame (the cameras' length unit, e.g. mm), closest-approach
        distances, validity, triangulation angles (degrees).

    Raises
    ------
    InputError
        Fewer than two cameras; pixels not K arrays of one shape (N, 2), or not one per camera; a
        pixel outside its camera's image or infinite; a result without ``cam_from_world``;
        ``rcond`` outside [0, 1) or ``min_angle_deg`` outside [0, 90).

    """
    cams = [_line_of_sight(c, i) for i, c in enumerate(cameras)]
    if len(cams) < 2:
        raise InputError(f"measure needs at least two cameras, got {len(cams)}")
    try:
        pix = [as_real_array(p, f"pixels of camera {i}", "an array of shape (N, 2)") for i, p in enumerate(pixels)]
    except TypeError as exc:
        raise InputError(f"pixels: expected K arrays of shape (N, 2): {exc}") from None
    if len(pix) != len(cams):
        raise InputError(f"{len(cams)} cameras but {len(pix)} pixel arrays")
    shapes = {p.shape for p in pix}
    if len(shapes) != 1 or pix[0].ndim != 2 or pix[0].shape[1] != 2:
        raise InputError(f"pixels: expected K arrays of the same shape (N, 2), got {sorted(shapes)}")
    for i, (cam, p) in enumerate(zip(cams, pix)):
        size = getattr(cam, "image_size", None) or getattr(getattr(cam, "camera", None), "image_size", None)
        bad = np.isinf(p).any(1)
        if size is not None:
            bad |= outside_image(p, size)
        if bad.any():
            k = int(np.argmax(bad))
            where = f" outside its {size[0]} x {size[1]} image" if size is not None else " not finite"
            raise InputError(f"pixels of camera {i}: point {k} ({p[k, 0]:.6g}, {p[k, 1]:.6g}) lies{where}",
                             hint="give pixels of each camera's image; NaN (null in a file) marks a point it "
                             "does not see")
    o, d, v = [], [], []
    centres = np.stack([_centre(c) for c in cams])
    for cam, p in zip(cams, pix):
        oo, dd, vv = cam.rays(p)
        o.append(np.asarray(oo, dtype=np.float64))
        d.append(np.asarray(dd, dtype=np.float64))
        v.append(np.asarray(vv, dtype=bool) & np.all(np.isfinite(p), axis=1))
    m = intersect_lines(np.stack(o), np.stack(d), np.stack(v), rcond=rcond, centres=centres,
                        min_angle_deg=min_angle_deg)
    given = np.stack([np.all(np.isfinite(p), axis=1) for p in pix])  # (K, N) a pixel was given
    lost = given & ~np.stack(v)  # given, but no line of sight there
    for k in np.flatnonzero((m.n_rays < 2) & lost.any(0)):
        which = [i for i in range(len(cams)) if lost[i, k]]
        two_plane = any(hasattr(cams[i], "margin") for i in which)
        m.reason[k] += (f": camera{'s' if len(which) > 1 else ''} {', '.join(map(str, which))} "
                        f"{'have' if len(which) > 1 else 'has'} no line of sight at the pixel given (outside "
                        "its valid region" + ("; a two-plane model's is the image region it was calibrated "
                                              "on, grown by calibrate-twoplane --margin PX" if two_plane else "")
                        + ")")
    return m


def posed_from_result(result, where: str, rig_form: str = "RigResult.posed_camera(name)"):
    """The line of sight of a :class:`~planecal.solvers.results.CalibrationResult` with ``cam_from_world``
    (a calibration from planes at known positions): its posed camera, or the C'M-matrix camera on
    corrected pixels when the result holds its radial correction. ``where`` names it in the error (a
    result without a world pose); ``rig_form``: how the caller's user names a rig's camera."""
    if result.cam_from_world is None:
        raise InputError(
            f"{where} has no world pose (cam_from_world): it was calibrated from a board at unknown poses, so its "
            "lines of sight are not in a common world frame",
            hint="use a calibration from planes at known positions (Tsai, Classic, M-matrix), a two-plane "
            f"model, or a camera of a rig result ({rig_form})",
        )
    from ..models.camera import PosedCamera

    rc = result.options.get("radial_correction") if isinstance(result.options, dict) else None
    if rc is not None:
        from .radial_invariants import CorrectedPosedCamera, RadialCorrection

        return CorrectedPosedCamera(RadialCorrection.from_dict(rc, f"{where}: radial_correction"), result.camera,
                                    result.cam_from_world)
    return PosedCamera(result.camera, result.cam_from_world)


def _line_of_sight(cam, i: int):
    """``cam`` as a :class:`~planecal.models.LineOfSight`: as given, or the posed camera of a
    :class:`~planecal.solvers.results.CalibrationResult` with ``cam_from_world`` (:func:`posed_from_result`),
    as ``planecal measure --camera`` takes it (:func:`planecal.io.readers.load_measuring_camera`)."""
    if callable(getattr(cam, "rays", None)):
        return cam
    from .results import CalibrationResult

    if isinstance(cam, CalibrationResult):
        return posed_from_result(cam, f"camera {i} (a calibration result)")
    raise InputError(
        f"camera {i} ({type(cam).__name__}) has no rays(pixels) method: no lines of sight",
        hint="pass cameras in one world frame: a TwoPlaneCamera, a CalibrationResult with cam_from_world, a "
        "PosedCamera(camera, cam_from_world) (a rig camera: RigResult.posed_camera(name)); "
        "planecal.io.readers.load_measuring_camera(path) reads any file planecal measure --camera takes",
    )


def _centre(cam) -> np.ndarray:
    """(3,) perspective centre of a camera in the world frame, NaN if it has none."""
    c = getattr(cam, "centre", None)
    if c is None and getattr(cam, "cam_from_world", None) is not None:
        c = cam.cam_from_world.centre
    try:
        c = np.asarray(c, dtype=np.float64).reshape(3)
    except (TypeError, ValueError):
        return np.full(3, np.nan)
    return c
