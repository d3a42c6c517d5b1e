"""Whether the views of each camera of a rig fit the rig as well as they fit alone (frame pairing).

A rig matches the views of its cameras by frame name (docs/user_guide.md, "Calibrate a rig"). When
one camera's frames are numbered differently (a video frame the decoder lost renumbers every later
frame, a file list shifted by one), the rig pairs images of different board poses: every camera
still fits its own images well, but no single board pose per frame fits all cameras. The joint
bundle then converges at an RMS several times the noise, under the 5 px of the RMS warning
(exploratory test: 4.1 px, baseline 140.7 mm for a true 100 mm, each camera alone 0.01-0.05 px).

:func:`pairing_warnings` re-fits each camera's views alone, from the rig's solution: its intrinsics
as refined, one board pose per view instead of one per frame, at most :data:`PAIRING_MAX_VIEWS`
views, :data:`PAIRING_ITERATIONS` LM iterations (so the RMS alone is an upper bound of its
optimum). It warns for every camera whose RMS in the rig (over the same views) exceeds
:data:`PAIRING_FACTOR` times its RMS alone plus :data:`PAIRING_FLOOR_PX`. On a correctly paired
rig the two differ only by the few degrees of freedom the rig removes (docs/methods/factorization.md,
"Frame pairing").
"""

from __future__ import annotations

import numpy as np

from ...geometry.pose import Pose
from ...optim.lm import LMOptions, levenberg_marquardt
from ..bundle import BundleProblem, BundleSolution, BundleState, CameraBlock

__all__ = ["INTRINSICS_ITERATIONS", "PAIRING_FACTOR", "PAIRING_FLOOR_PX", "PAIRING_ITERATIONS", "PAIRING_MAX_VIEWS",
           "alone_rms", "checked_views", "intrinsics_fit_warnings", "pairing_warnings"]

#: A camera whose RMS in the rig exceeds this factor times its RMS alone (plus the floor) is warned of.
PAIRING_FACTOR = 1.3
#: Pixels added to the threshold: below it a difference is the noise of a sub-pixel detector's corners.
PAIRING_FLOOR_PX = 0.05
#: Views per camera the check refits at most (the cost of a rig of 8 cameras x 500 frames).
PAIRING_MAX_VIEWS = 40
#: LM iterations of the fit alone (from the rig's solution; its RMS is then an upper bound of the optimum alone).
PAIRING_ITERATIONS = 3
#: LM iterations of each fit of :func:`intrinsics_fit_warnings` (intrinsics refitted from values far off).
INTRINSICS_ITERATIONS = 20


def checked_views(sol: BundleSolution, c: int) -> np.ndarray:
    """The views of camera ``c`` the check uses (indices into the bundle's views): all, or
    :data:`PAIRING_MAX_VIEWS` spread evenly over the camera's views (a lost frame shifts every later
    one, so an even spread samples them)."""
    vs = sol.problem.views_of_cam[c]
    if len(vs) <= PAIRING_MAX_VIEWS:
        return vs
    return vs[np.unique(np.round(np.linspace(0, len(vs) - 1, PAIRING_MAX_VIEWS)).astype(np.int64))]


def _rms(res: np.ndarray, mask: np.ndarray) -> float:
    return float(np.sqrt(np.sum(res * res * mask[..., None]) / max(int(mask.sum()), 1)))


def alone_rms(sol: BundleSolution, c: int, free: np.ndarray | None = None,
              iterations: int = PAIRING_ITERATIONS) -> float:
    """RMS (pixels, per point) of camera ``c``'s views (:func:`checked_views`) fitted alone: its
    intrinsics and model as in the rig's bundle ``sol`` (free where they are free there, or where
    ``free``, a mask over the model's parameters, says), one board pose per view, started at the
    rig's ``cam_from_ref @ frame`` poses, ``iterations`` LM iterations; NaN for a camera with fewer
    than 2 views."""
    problem = sol.problem
    st = sol.state
    vs = checked_views(sol, c)
    if len(vs) < 2:
        return float("nan")
    cam = Pose(st.R_c[c], st.t_c[c])
    poses = [cam @ Pose(st.R_f[j], st.t_f[j]) for j in problem.vf[vs]]
    block = problem.cameras[c] if free is None else CameraBlock(problem.cameras[c].model, st.params[c], free)
    alone = BundleProblem([block], np.zeros(len(vs), dtype=np.int64), np.arange(len(vs)),
                          problem.img[vs], problem.mask[vs], problem.obj[vs], camera_free=np.zeros(1, dtype=bool),
                          frames_free=True, loss=problem.loss)
    s0 = BundleState([st.params[c].copy()], np.eye(3)[None], np.zeros((1, 3)), np.stack([p.R for p in poses]),
                     np.stack([p.t for p in poses]), np.zeros((0, 3)))
    if alone.redundancy <= 0:
        return float("nan")
    lm = levenberg_marquardt(alone, s0, LMOptions(max_iterations=iterations, redundancy=alone.redundancy))
    return _rms(alone.residuals(lm.state), alone.mask)


def intrinsics_fit_warnings(sol: BundleSolution, names: list[str],
                            held: dict[str, tuple[np.ndarray, str]]) -> tuple[list[str], list[str]]:
    """Warnings naming the cameras whose intrinsics, held fixed in the rig, do not fit their own views.

    ``held``: camera name -> (the parameters a refit frees, a mask over its model's parameters;
    the message's account of where the intrinsics came from and what to do). Each such camera's
    views (:func:`checked_views`) are fitted alone twice, one board pose per view, for
    :data:`INTRINSICS_ITERATIONS` LM iterations: with the intrinsics as held, and with those
    parameters free. A held camera is named when the first RMS exceeds :data:`PAIRING_FACTOR` times
    the second plus :data:`PAIRING_FLOOR_PX` (given fx 5 % off on the OpenCV sample pair: 0.45 px
    against 0.17 px). Its intrinsics then bias every pose of the rig and make the other cameras fit
    it worse, which is no sign of their frame pairing (:func:`pairing_warnings` is not to blame them).

    Returns
    -------
    warnings, names
        The warnings and the cameras they name.
    """
    out, bad = [], []
    for n, (free, account) in held.items():
        c = names.index(n)
        fixed = alone_rms(sol, c, iterations=INTRINSICS_ITERATIONS)
        refit = alone_rms(sol, c, free=free, iterations=INTRINSICS_ITERATIONS)
        if np.isfinite(fixed) and np.isfinite(refit) and fixed > PAIRING_FACTOR * refit + PAIRING_FLOOR_PX:
            bad.append(n)
            out.append(f"{account[0]}: with them held, each view of camera {n!r} fitted alone (its own board pose) "
                       f"leaves {fixed:.3g} px RMS, with them refitted to its views {refit:.3g} px, so every pose of "
                       f"the rig is biased by them (and the other cameras fit the rig worse for it); {account[1]}")
    return out, bad


def pairing_warnings(sol: BundleSolution, names: list[str], undecided: dict[str, list[str]] | None = None,
                     held: dict[str, tuple[np.ndarray, str]] | None = None,
                     calibrated: dict[str, float] | None = None) -> list[str]:
    """Warnings naming the cameras whose views fit the rig far worse than alone (module docstring),
    both RMS over the same views (:func:`checked_views`). ``undecided``: the cameras whose point order
    of a symmetric-looking board one shared frame could not test (:func:`planecal.solvers.rig.orient.orient_views`):
    the warning adds that their views may be numbered the other way round. ``held``: the cameras
    whose intrinsics the rig holds fixed (:func:`intrinsics_fit_warnings`, whose warnings come
    first); when one of them does not fit its own views, that explains the other cameras' misfit,
    and they are not blamed on their frame pairing. ``calibrated``: the RMS of cameras calibrated
    alone from scratch (all their views; :func:`planecal.solvers.rig.calibrate._restart_misfit_cameras`):
    the fit alone from the rig's solution stays in the rig's minimum when that is a wrong one for the
    camera's intrinsics, the calibration alone does not; the lower of the two is its RMS alone, and
    when the calibration alone is what names it, the warning adds that the rig may have stopped in a
    wrong local minimum for it."""
    first, misfit = intrinsics_fit_warnings(sol, names, held or {})
    if misfit:  # (nothing held misfits: first is empty)
        return first
    alone = {n: alone_rms(sol, c) for c, n in enumerate(names)}
    scratch = {n: r for n, r in (calibrated or {}).items() if n in alone and not r >= alone[n]}  # (NaN alone too)
    alone |= scratch
    cam_rms = {}
    for c, n in enumerate(names):
        vs = checked_views(sol, c)
        cam_rms[n] = _rms(sol.residuals[vs], sol.problem.mask[vs])
    bad = [n for n in names if np.isfinite(alone[n]) and cam_rms[n] > PAIRING_FACTOR * alone[n] + PAIRING_FLOOR_PX]
    if not bad:
        return []
    bad.sort(key=lambda n: -cam_rms[n] / alone[n])  # (worst first: with three or more cameras the renumbered one)
    which = ", ".join(f"{n!r} (RMS {cam_rms[n]:.3g} px in the rig, {alone[n]:.3g} px alone)" for n in bad)
    cams = "camera" if len(bad) == 1 else "cameras (worst first)"
    return [f"the views of {cams} {which} fit alone far better than in the rig: one board pose per frame does not "
            "fit all cameras, so frames of different board poses may be paired (frames are matched by number: a "
            "dropped, extra or renumbered frame of one camera shifts every later frame), or the cameras were not "
            "synchronised or moved against each other; check the frame numbering of "
            + ("that camera" if len(bad) == 1 else "each camera")
            + "".join(f"; and if the board looks the same turned (a chessboard of even cols + rows, a symmetric circle "
                      f"grid), the views of camera {n!r} may be numbered the other way round: it shares only frame "
                      f"{(undecided or {})[n][0]!r} with the cameras placed before it, which both numberings fit "
                      "(record frames it sees with another camera, or use a board of one orientation)"
                      for n in bad if n in (undecided or {}))
            + "".join(f"; or the rig's solution stopped in a wrong local minimum for camera {n!r} (its calibration "
                      f"alone fits its views at {alone[n]:.3g} px): start it from that calibration (intrinsics="
                      f"{{{n!r}: its calibration}}, refine_intrinsics=True; command line --intrinsics NAME=FILE "
                      "--refine-intrinsics)"
                      for n in bad if n in scratch)
            + "".join(f"; or the intrinsics held for camera {n!r} fit its own views but not the board poses of the "
                      f"others (few views determine them poorly): {(held or {})[n][1][1]}"
                      for n in bad if n in (held or {}))]
