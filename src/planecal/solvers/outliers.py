"""Outlier rejection: remove points whose residual exceeds K sigma0 and re-solve (docs/weak_data.md).

docs/weak_data.md, "Outlier rejection". ``reject_outliers=K`` (``--reject-outliers K``): after a
solve, in every view the worst point with a residual coordinate above ``K * sigma0`` (the test of
the outlier report, :func:`~planecal.solvers.results.result_from_bundle`, at K instead of 3) is
removed and the problem solved again, until no point is above (at most :data:`MAX_ROUNDS`
rounds). One point per view and round: a gross error drags its view's pose, and the neighbours it
pushes over the threshold come back under it once it is gone. A view left with fewer than
:data:`~planecal.observations.MIN_VIEW_POINTS` (6) points, the fewest a view is calibrated from, is
removed whole (its remaining points are listed too). The result
lists every removed point as ``(view, point id, residual px, round)``. Off by default: removing
points changes the estimate, and on clean data a K below about 4 removes sound points.

K must be at least :data:`MIN_REJECT_OUTLIERS` = 2.5 (:func:`check_reject_outliers`, which says
why with the figures): below it the rule trims a Gaussian sample instead of finding its outliers.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from ..observations import Observations, RigObservations
from .options import MIN_REJECT_OUTLIERS, MIN_VIEW_POINTS, SIGMA0_FLOOR_PX, check_reject_outliers

__all__ = ["check_reject_outliers", "outlier_rows", "reject_outliers", "remove_points", "MAX_ROUNDS",
           "MIN_REJECT_OUTLIERS", "REPORT_K"]

#: Most re-solves of :func:`reject_outliers`.
MAX_ROUNDS = 8
#: The outlier report (``outliers`` of a result) lists the points with a residual coordinate above
#: ``REPORT_K * sigma0``.
REPORT_K = 3.0


def above(res: np.ndarray, thr: float) -> np.ndarray:
    """The one rule of the outlier report and of :func:`reject_outliers`: a point whose residual
    has a coordinate above ``thr`` px (``res``: (..., 2) residuals). sigma0 is the standard deviation
    of one coordinate, so the test is per coordinate (NaN ``thr``: no point)."""
    return np.abs(res).max(-1) > thr


def point_ids(view, first: np.ndarray | None = None) -> np.ndarray:
    """How the rows of ``outliers`` and ``removed_points`` name the points of ``view``: its ids, or
    for a view without ids the index of each point in the view as first given (``first``, the
    indices left after :func:`reject_outliers` removed some; by default the positions)."""
    if view.ids is not None:
        return view.ids
    return np.arange(len(view)) if first is None else first


def outlier_rows(names, residuals, views, sigma0: float, firsts: dict | None = None) -> list[tuple[str, int, float]]:
    """The outlier report of a single-camera result: ``(view, point id, residual norm px)`` of every
    point with a residual coordinate above ``REPORT_K * sigma0`` (:func:`above`; a sigma0 below
    ``SIGMA0_FLOOR_PX`` counts as that floor; none for a sigma0 that is not finite: not evaluated).

    ``names``, ``residuals`` ((N_v, 2) per view) and ``views`` (the
    :class:`~planecal.observations.View` they belong to) per view; ``firsts[name]``: the first
    indices of the points of a view without ids (:func:`point_ids`).
    """
    thr = REPORT_K * max(float(sigma0), SIGMA0_FLOOR_PX) if np.isfinite(sigma0) else np.nan
    residuals = list(residuals)
    if not residuals or not np.isfinite(thr):
        return []
    n = np.array([len(r) for r in residuals])
    big = np.flatnonzero(above(np.concatenate(residuals), thr))  # (all views at once: a loop over the flagged)
    if not len(big):
        return []
    start = np.concatenate([[0], np.cumsum(n)])
    view = np.searchsorted(start, big, side="right") - 1
    names, views = list(names), list(views)
    rows = []
    for i, g in zip(view, big):
        k = int(g - start[i])
        res = residuals[i][k]
        rows.append((names[i], int(point_ids(views[i], (firsts or {}).get(names[i]))[k]), float(np.hypot(*res))))
    return rows


def rig_outlier_rows(result, firsts: dict | None = None) -> list[tuple[str, str, int, float]]:
    """The outlier report of a rig result: ``(camera, frame, point id, residual norm px)``, each
    camera's views as a single camera's (:func:`outlier_rows`) against the rig's sigma0; a point is
    named as in ``removed_points`` (its id, or its index in the view as first given: ``firsts[(camera,
    frame)]``). Empty without observations (files written before they were saved)."""
    if result.observations is None:
        return []
    rows = []
    for n, cam in result.cameras.items():
        views = {v.name: v for v in result.observations.cameras[n].views}
        mine = {m: f for (c, m), f in (firsts or {}).items() if c == n}
        rows += [(n, *row) for row in outlier_rows(cam.view_names, cam.residuals, [views[m] for m in cam.view_names],
                                                   result.sigma0, mine)]
    return rows


def remove_points(obs: Observations, flagged: dict[str, np.ndarray]) -> Observations:
    """``obs`` without the points ``flagged[view name]`` (a boolean mask over the view's points)."""
    views = []
    for v in obs.views:
        bad = flagged.get(v.name)
        if bad is None or not bad.any():
            views.append(v)
            continue
        keep = ~bad
        if keep.any():  # (a view without points is dropped)
            views.append(replace(v, object_points=v.object_points[keep], image_points=v.image_points[keep],
                                 ids=None if v.ids is None else v.ids[keep]))
    return replace(obs, views=views)  # (skipped images and their reasons kept)


def _worst_above(views, thr: float, index: dict, camera: str | None = None
                 ) -> tuple[dict[str, np.ndarray], list[tuple[str, int, float]]]:
    """``views``: ``(name, residuals (N, 2), view)`` triples. Per view the worst point with a
    coordinate above ``thr`` (px) as a mask over its points, and the removed-point rows
    ``(view, id, residual px)``; a view that would keep fewer than :data:`MIN_VIEW_POINTS` (6) points, the
    fewest a view is calibrated from, loses all.

    A point's id is its view's id or, for a view without ids, its index in the view as first
    given: ``index[(camera, view)]`` holds the first indices of the points left in such a view
    (updated here for the points flagged; absent until the view loses one).
    """
    flagged, rows = {}, []
    for name, res, v in views:
        norm = np.sqrt(np.sum(res * res, -1))
        big = above(res, thr)
        if not big.any():
            continue
        # the worst point of the view only: a gross error drags its view's pose, which pushes
        # sound neighbours over the threshold until it is gone
        bad = np.zeros(len(v), dtype=bool)
        bad[int(np.argmax(np.where(big, norm, -1.0)))] = True
        if len(v) - int(bad.sum()) < MIN_VIEW_POINTS:  # (with 4 or 5 points left the next solve dropped the view,
            bad = np.ones(len(v), dtype=bool)           # its points, outliers too, listed nowhere)
        ids = point_ids(v, index.get((camera, name)))
        if v.ids is None:
            index[(camera, name)] = ids[~bad]
        flagged[name] = bad
        rows += [(name, int(i), float(r)) for i, r in zip(ids[bad], norm[bad])]
    return flagged, rows


def _threshold(result, k: float) -> float:
    return k * max(float(result.sigma0), SIGMA0_FLOOR_PX)


def _flags(result, k: float, index: dict) -> tuple[dict, list[tuple]]:
    """The points of a single-camera result above ``k * sigma0`` (:func:`_worst_above`)."""
    return _worst_above(zip(result.view_names, result.residuals, result.observations.views), _threshold(result, k),
                        index)


def _rig_flags(result, k: float, index: dict) -> tuple[dict, list[tuple]]:
    """The same for a rig result: per camera its flagged views, rows ``(camera, frame, id, residual px)``
    (one threshold ``k * sigma0`` for all cameras: sigma0 is the rig's, as in its outlier report).
    One point per camera and view and round, as for a single camera; one per frame (the board pose its
    cameras share) removed no fewer sound points on the benchmark's rigs and took up to twice the rounds."""
    flagged, rows = {}, []
    for n, cam in result.cameras.items():
        views = {v.name: v for v in result.observations.cameras[n].views}
        f, r = _worst_above(((m, res, views[m]) for m, res in zip(cam.view_names, cam.residuals)),
                            _threshold(result, k), index, n)
        if f:
            flagged[n] = f
        rows += [(n, *row) for row in r]
    return flagged, rows


def _remove_rig_points(rig: RigObservations, flagged: dict[str, dict[str, np.ndarray]]) -> RigObservations:
    return RigObservations({n: remove_points(o, flagged[n]) if n in flagged else o for n, o in rig.cameras.items()})


def reject_outliers(solve: Callable, obs: Observations | RigObservations, k: float):
    """Solve, remove the points above ``k`` sigma0, solve again, until none (``MAX_ROUNDS`` at most).

    ``solve(observations) -> CalibrationResult`` (a result with ``observations``, ``residuals``,
    ``view_names`` and ``sigma0``), or for :class:`~planecal.observations.RigObservations`
    ``solve(rig observations) -> RigResult`` (each camera's views tested as a single camera's,
    against the rig's sigma0). Returns the last result with ``removed_points`` set: every removed
    point as ``(view, id, residual px, round)`` (a rig: ``(camera, frame, id, residual px,
    round)``), the residual of the solve that removed it; ``options["reject_outliers"]`` records K
    and the rounds.
    """
    rig = isinstance(obs, RigObservations)
    flags, remove = (_rig_flags, _remove_rig_points) if rig else (_flags, remove_points)
    result = solve(obs)
    removed: list[tuple] = []
    rounds = 0
    index: dict = {}  # the first indices of the points left in the views without ids
    while rounds < MAX_ROUNDS:
        flagged, rows = flags(result, k, index)
        if not rows:
            break
        rounds += 1
        removed += [(*row, rounds) for row in rows]
        # from the observations the solve used: a rig turns the views of a symmetric board
        # (planecal.solvers.rig.orient), and the flags index the points of those
        obs = remove(result.observations, flagged)
        result = solve(obs)
    result.removed_points = removed
    # the report of points above 3 sigma0 names them as removed_points does
    if rig:
        result.outliers = rig_outlier_rows(result, index)
    else:
        firsts = {name: ids for (_, name), ids in index.items()}
        result.outliers = outlier_rows(result.view_names, result.residuals, result.observations.views, result.sigma0,
                                       firsts)
    result.options = dict(result.options)
    left = bool(flags(result, k, {})[1])
    result.options["reject_outliers"] = {"k": k, "rounds": rounds, "converged": not left}
    if left:
        result.warnings = list(result.warnings) + [
            f"outlier rejection stopped after {MAX_ROUNDS} rounds with points still above {k:g} sigma0"]
    return result
