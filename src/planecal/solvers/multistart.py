"""Several starts for the single-camera bundle; the lowest cost wins (issue 10 item 1).

docs/weak_data.md, "Several starts". On weak data -- a small board, partial views, little
tilt -- the closed forms disagree and the bundle's cost has several minima: one start can stop
at fx = 430 px where another reaches 860 px with a lower cost. :func:`closed_form_starts` builds
every start planecal knows (the paper's principal lines, the same with the principal point at
the image centre, Zhang's IAC, the principal point at the centre with the focal length from a
1-D search, and the user's); :func:`best_start` screens them with a few iterations of the
bundle, refines the promising ones fully and keeps the lowest cost. Starts whose intrinsics
agree within :data:`SAME_START_F` / :data:`SAME_START_PP` are one start (they lie in one basin),
so well-conditioned data cost one bundle as before.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .._errors import DegenerateGeometryError, PlanecalError
from .plane_pose import poses_from_homographies
from .principal_lines import initialize_principal_lines
from .zhang_iac import zhang_intrinsics

__all__ = ["Start", "closed_form_starts", "best_start", "focal_by_search", "SCREEN_ITERATIONS",
           "PROMISING_FACTOR", "SAME_START_F", "SAME_START_PP", "SEARCH_LABEL", "CENTRE_LABEL"]

#: LM iterations of the screening of a start (the bundle converges in 5-20 from a good start).
SCREEN_ITERATIONS = 6
#: A screened start is refined fully when its cost is at most this factor times the best screened cost.
PROMISING_FACTOR = 3.0
#: Two starts are one when their focal lengths differ by less than this fraction ...
SAME_START_F = 0.03
#: ... and their principal points by less than this fraction of the larger image side.
SAME_START_PP = 0.03
#: Relative cost difference below which two refined starts reached the same optimum (the earlier wins).
SAME_COST = 1e-6
SEARCH_LABEL = "focal length by a 1-D search, principal point at the image centre"
CENTRE_LABEL = "principal point at the image centre"


@dataclass
class Start:
    """One start of the bundle: intrinsics ``p0`` (model parameter vector), per-view poses
    ``R0`` (V, 3, 3), ``t0`` (V, 3) (``cam_from_board``) and the record of how it was found."""

    label: str
    p0: np.ndarray
    R0: np.ndarray
    t0: np.ndarray
    rec: dict = field(default_factory=dict)


def _plausible(f: float, pp, image_size) -> bool:
    """Initial values worth starting from: f > 0 and the principal point within the image +/- 50 %."""
    W, H = image_size
    return bool(f > 0 and -0.5 * W <= pp[0] <= 1.5 * W and -0.5 * H <= pp[1] <= 1.5 * H)


def focal_by_search(H, pp, image_size) -> float:
    """Focal length (px) minimising the non-orthonormality of ``K^-1 H`` over all views.

    The start for weak perspective and strong distortion, where the closed forms (eqs. 11/12,
    Zhang's IAC) have no positive solution: for ``K = [[f, 0, u0], [0, f, v0]]`` the first two
    columns of ``K^-1 H`` must be orthogonal and of equal length; the mean of ``cos^2`` of their
    angle plus their squared relative length difference is minimised over a geometric grid of f
    from 0.2 to 5 image widths, then refined by golden-section search.
    """
    H = np.asarray(H, dtype=np.float64)
    W, Hh = image_size

    def score(f):
        Kinv = np.array([[1.0 / f, 0.0, -pp[0] / f], [0.0, 1.0 / f, -pp[1] / f], [0.0, 0.0, 1.0]])
        M = Kinv @ H
        a, b = M[:, :, 0], M[:, :, 1]
        na, nb = np.linalg.norm(a, axis=1), np.linalg.norm(b, axis=1)
        cos = np.sum(a * b, 1) / (na * nb)
        rel = (na - nb) / (na + nb)
        return float(np.mean(cos * cos + rel * rel))

    base = float(max(W, Hh))
    grid = base * np.geomspace(0.2, 5.0, 61)
    vals = [score(f) for f in grid]
    k = int(np.argmin(vals))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    g = (np.sqrt(5.0) - 1.0) / 2.0
    a, b = np.log(lo), np.log(hi)
    for _ in range(40):  # golden section in log f
        c, d = b - g * (b - a), a + g * (b - a)
        if score(np.exp(c)) < score(np.exp(d)):
            b = d
        else:
            a = c
    return float(np.exp(0.5 * (a + b)))


def closed_form_starts(init, lens, H, obj, mask, names, image_size, centre, *, skew: bool, fix_aspect: bool,
                       fix_pp: bool) -> tuple[list[Start], list[str]]:
    """Every closed-form start that succeeds, ``init``'s first, and why the others failed.

    Order: ``principal-lines`` (the paper) -> the same with the principal point at the image
    centre (eqs. 11/12 only; the choice OpenCV makes) -> Zhang's IAC -> a 1-D search for f at the
    centre (:func:`focal_by_search`); ``zhang`` puts Zhang's IAC first. A start whose values are
    implausible (:func:`_plausible`) fails. With ``fix_pp`` the principal-lines start already
    uses the centre, so the centre start is not repeated.
    """
    def by_lines(fixed):
        pl = initialize_principal_lines(H, obj, mask, names, fixed_pp=fixed)
        if not _plausible(pl.f, pl.pp, image_size):
            raise DegenerateGeometryError(
                f"principal lines give implausible initial values (f = {pl.f:.1f}, pp = {pl.pp.round(1).tolist()})"
            )
        p0 = lens.default_params(pl.f, pl.f, pl.pp[0], pl.pp[1])
        rec = dict(f=pl.f, pp=pl.pp.tolist(), s_min=pl.s_min, lines_used=[n for n, u in zip(names, pl.used) if u])
        return p0, pl.R, pl.t, rec

    def by_zhang():
        K0 = zhang_intrinsics(H, image_size, skew=skew, fix_aspect=fix_aspect)
        if fix_pp:
            K0[0, 2], K0[1, 2] = centre
        if not _plausible(min(K0[0, 0], K0[1, 1]), K0[:2, 2], image_size):
            raise DegenerateGeometryError(f"Zhang's closed form gives implausible intrinsics {K0.round(1).tolist()}")
        p0 = lens.default_params(K0[0, 0], K0[1, 1], K0[0, 2], K0[1, 2])
        if skew:
            p0[4] = K0[0, 1]
        R0, t0 = poses_from_homographies(lens.K_from_params(p0), H)
        return p0, R0, t0, dict(K=K0.tolist())

    def by_search():
        f = focal_by_search(H, centre, image_size)
        p0 = lens.default_params(f, f, centre[0], centre[1])
        R0, t0 = poses_from_homographies(lens.K_from_params(p0), H)
        return p0, R0, t0, dict(f=f, pp=list(centre))

    lines = [("principal-lines", lambda: by_lines(centre if fix_pp else None))]
    if not fix_pp:
        lines.append((CENTRE_LABEL, lambda: by_lines(centre)))
    zhang = [("zhang", by_zhang)]
    steps = (lines + zhang if init == "principal-lines" else zhang + lines) + [(SEARCH_LABEL, by_search)]
    starts, errors = [], []
    for label, fn in steps:
        try:
            p0, R0, t0, rec = fn()
        except DegenerateGeometryError as exc:
            errors.append(f"{label}: {exc.message}")
            continue
        starts.append(Start(label, p0, R0, t0, rec))
    return starts, errors


def _same(a: np.ndarray, b: np.ndarray, size: float) -> bool:
    """Two starts' intrinsics (fx fy cx cy first) within :data:`SAME_START_F` / :data:`SAME_START_PP`."""
    return bool(np.all(np.abs(a[:2] - b[:2]) <= SAME_START_F * np.abs(b[:2]))
                and np.all(np.abs(a[2:4] - b[2:4]) <= SAME_START_PP * size))


def distinct(starts: list[Start], image_size) -> tuple[list[Start], dict[str, str]]:
    """The starts that differ from every earlier one, and which start each dropped one repeats."""
    size = float(max(image_size))
    kept: list[Start] = []
    same: dict[str, str] = {}
    for s in starts:
        twin = next((k for k in kept if _same(s.p0, k.p0, size)), None)
        if twin is None:
            kept.append(s)
        else:
            same[s.label] = twin.label
    return kept, same


def best_start(starts: list[Start], solve: Callable, finish: Callable, cost: Callable,
               image_size) -> tuple[object, Start, list[dict]]:
    """Refine the starts and return the solution of the lowest cost, its start and a row per start.

    Parameters
    ----------
    starts
        In order of preference (a later start wins only with a cost lower by more than
        :data:`SAME_COST` relative).
    solve
        ``solve(start_or_solution, max_iterations | None) -> BundleSolution`` (None: the full
        limit); it must not raise on singular normal equations (``raise_on_singular=False``).
    finish
        ``finish(solution) -> solution``: the post-processing of a fully refined start (the
        mirrored-pose check); may raise :class:`~planecal._errors.PlanecalError`.
    cost
        ``cost(solution) -> float`` (the loss the bundle minimises).

    Returns
    -------
    (solution, start, rows)
        ``rows``: per start its label, initial ``fx fy cx cy``, screened and final cost, RMS and
        status (``won``, ``refined``, ``screened out``, ``same as <label>``, ``failed: ...``).
        The solution is None when no start converged to a usable solution (the caller then
        re-runs the first start to raise its error).
    """
    kept, same = distinct(starts, image_size)
    rows = {s.label: {"start": s.label, "intrinsics": [float(v) for v in s.p0[:4]]} for s in starts}
    for lab, twin in same.items():
        rows[lab]["status"] = f"same as {twin}"

    def usable(sol) -> bool:
        p = sol.state.params[0]
        return bool(np.isfinite(cost(sol)) and p[0] > 0 and p[1] > 0)

    screened: list[tuple[Start, object, float]] = []
    if len(kept) == 1:
        screened = [(kept[0], kept[0], 0.0)]
    else:
        for s in kept:
            try:
                sol = solve(s, SCREEN_ITERATIONS)
            except (PlanecalError, np.linalg.LinAlgError) as exc:  # (a start that diverges to inf/NaN)
                rows[s.label]["status"] = f"failed: {getattr(exc, 'message', 'diverged')}"
                continue
            c = cost(sol) if usable(sol) else np.inf
            rows[s.label]["screen_cost"] = float(c)
            if np.isfinite(c):
                screened.append((s, sol, c))
            else:
                rows[s.label]["status"] = "failed: no finite cost with positive focal lengths"
    best_screen = min((c for _, _, c in screened), default=np.inf)
    results: list[tuple[Start, object, float]] = []
    for s, sol, c in screened:
        if c > PROMISING_FACTOR * best_screen:
            rows[s.label]["status"] = "screened out"
            continue
        try:
            sol = finish(solve(sol, None))
        except (PlanecalError, np.linalg.LinAlgError) as exc:
            rows[s.label]["status"] = f"failed: {getattr(exc, 'message', 'diverged')}"
            continue
        ok = sol.lm.converged and sol.rank_ok and usable(sol)
        c = cost(sol) if ok else np.inf
        rows[s.label].update(cost=float(c), rms=float(np.sqrt(np.sum(sol.residuals**2) / max(sol.problem.n_obs, 1))))
        if not ok:
            rows[s.label]["status"] = "failed: " + ("singular normal equations" if not sol.rank_ok
                                                    else sol.lm.stop_reason)
            continue
        rows[s.label]["status"] = "refined"
        results.append((s, sol, c))
    if not results:
        return None, kept[0], [rows[s.label] for s in starts]
    win = results[0]
    for r in results[1:]:
        if r[2] < win[2] * (1.0 - SAME_COST):
            win = r
    rows[win[0].label]["status"] = "won"
    return win[1], win[0], [rows[s.label] for s in starts]
