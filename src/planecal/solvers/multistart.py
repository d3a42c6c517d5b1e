"""Several starts for the single-camera bundle; the lowest cost wins (docs/weak_data.md).

docs/weak_data.md, "Several starts". On weak data -- a small board, partial views, little
tilt -- the closed forms disagree and the bundle's cost has several minima: one start can stop
at fx = 430 px where another reaches 860 px with a lower cost. :func:`closed_form_starts` builds
every start planecal knows (the paper's principal lines, the same with the principal point at
the image centre, Zhang's IAC, the principal point at the centre with the focal length from a
1-D search, and the user's); :func:`best_start` refines the first, skips the starts that lie in
the basin of the best solution so far (:data:`BASIN_F`, :data:`BASIN_PP`), screens the others
with a few iterations of the bundle, refines the promising ones fully and keeps the lowest cost.
On well-conditioned data every start lies in the first one's basin: one bundle, as before.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .._errors import DegenerateGeometryError, PlanecalError
from .plane_pose import poses_from_homographies
from .principal_lines import focal_from_homographies, initialize_principal_lines
from .zhang_iac import zhang_intrinsics

__all__ = ["Start", "closed_form_starts", "best_start", "focal_by_search", "SCREEN_ITERATIONS",
           "PROMISING_FACTOR", "BASIN_F", "BASIN_PP", "SEARCH_LABEL", "CENTRE_LABEL",
           "IAC_CENTRE_LABEL", "focal_at_centre", "plausible"]

#: LM iterations of the screening of a start (the bundle converges in 5-20 from a good start).
SCREEN_ITERATIONS = 6
#: A screened start is refined fully when its cost is at most this factor times the best screened cost.
PROMISING_FACTOR = 3.0
#: A start lies in the basin of a solution when its focal lengths differ by less than this fraction ...
BASIN_F = 0.25
#: ... and its principal point by less than this fraction of the larger image side.
BASIN_PP = 0.12
#: The basin rule skips a start only when the best solution's fx, fy have sigma below this fraction.
FIRM_F = 0.01
#: Relative cost difference below which two refined starts reached the same optimum (the earlier wins).
SAME_COST = 1e-6
SEARCH_LABEL = "focal length by a 1-D search, principal point at the image centre"
IAC_CENTRE_LABEL = "focal lengths in closed form, principal point at the image centre"
CENTRE_LABEL = "principal point at the image centre"


@dataclass
class Start:
    """One start of the bundle: intrinsics ``p0`` (model parameter vector), per-view poses
    ``R0`` (V, 3, 3), ``t0`` (V, 3) (``cam_from_board``) and the record of how it was found.

    A start may be built lazily: ``complete() -> (p0, R0, t0, rec)`` then gives the final values
    (``p0`` is a cheap estimate until then, enough to tell whether the start lies in the basin
    of a solution already found); :meth:`ready` calls it once, then ``fixup`` (:meth:`adjust`).
    """

    label: str
    p0: np.ndarray
    R0: np.ndarray | None = None
    t0: np.ndarray | None = None
    rec: dict = field(default_factory=dict)
    complete: Callable | None = None
    fixup: Callable | None = None

    def adjust(self, fixup: Callable) -> None:
        """Apply ``fixup(p0) -> p0`` (e.g. the user's start values) now and after :meth:`ready`."""
        self.fixup = fixup
        self.p0 = fixup(self.p0)

    def ready(self) -> Start:
        if self.complete is not None:
            p0, self.R0, self.t0, extra = self.complete()
            self.p0 = p0 if self.fixup is None else self.fixup(p0)
            self.rec.update(extra)
            self.complete = None
        return self


def plausible(f: float, pp, image_size) -> bool:
    """Initial values worth starting from: f > 0 and the principal point within the image +/- 50 %."""
    W, H = image_size
    return bool(f > 0 and -0.5 * W <= pp[0] <= 1.5 * W and -0.5 * H <= pp[1] <= 1.5 * H)


def _orthonormality(H: np.ndarray, pp, f: np.ndarray) -> np.ndarray:
    """Mean over the views of ``cos^2`` of the angle between the first two columns of ``K^-1 H``
    plus their squared relative length difference, for each focal length of ``f`` (G,)."""
    f = np.asarray(f, dtype=np.float64).reshape(-1)
    # K^-1 h = ((h0 - u0 h2) / f, (h1 - v0 h2) / f, h2) for a column h: with s = 1 / f^2 the dot
    # products of the columns a, b are s (image part) + (h2 part), per view, for every f at once
    c = H[:, :2, :2] - np.asarray(pp, dtype=np.float64)[None, :, None] * H[:, 2:, :2]  # (V, 2, 2)
    img = np.einsum("vka,vkb->vab", c, c)  # (V, 2, 2): columns' image-part dot products
    far = H[:, 2, :2, None] * H[:, 2, None, :2]  # (V, 2, 2)
    s = 1.0 / (f * f)[:, None]  # (G, 1)
    aa = s * img[:, 0, 0] + far[:, 0, 0]
    bb = s * img[:, 1, 1] + far[:, 1, 1]
    ab = s * img[:, 0, 1] + far[:, 0, 1]
    na, nb = np.sqrt(aa), np.sqrt(bb)
    cos = ab / (na * nb)
    rel = (na - nb) / (na + nb)
    return np.mean(cos * cos + rel * rel, axis=-1)


def _focal_grid(H, pp, image_size) -> tuple[float, float, float]:
    """The best focal length of a geometric grid of 61 from 0.2 to 5 image widths, and its neighbours."""
    grid = float(max(image_size)) * np.geomspace(0.2, 5.0, 61)
    k = int(np.argmin(_orthonormality(H, pp, grid)))
    return grid[k], grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]


def focal_by_search(H, pp, image_size) -> float:
    """Focal length (px) minimising the non-orthonormality of ``K^-1 H`` over all views.

    The start for weak perspective and strong distortion, where the closed forms (eqs. 11/12,
    Zhang's IAC) have no positive solution: for ``K = [[f, 0, u0], [0, f, v0]]`` the first two
    columns of ``K^-1 H`` must be orthogonal and of equal length; the mean of ``cos^2`` of their
    angle plus their squared relative length difference is minimised over a geometric grid of f
    from 0.2 to 5 image widths, then refined by golden-section search.
    """
    H = np.asarray(H, dtype=np.float64)
    _, lo, hi = _focal_grid(H, pp, image_size)
    g = (np.sqrt(5.0) - 1.0) / 2.0
    a, b = np.log(lo), np.log(hi)
    for _ in range(40):  # golden section in log f
        c, d = b - g * (b - a), a + g * (b - a)
        sc, sd = _orthonormality(H, pp, np.exp([c, d]))
        if sc < sd:
            b = d
        else:
            a = c
    return float(np.exp(0.5 * (a + b)))


def focal_at_centre(H, centre, *, fix_aspect: bool = False) -> tuple[float, float]:
    """Focal lengths ``(fx, fy)`` (px) in closed form with the principal point at ``centre`` and no skew.

    With the principal point known, the image of the absolute conic in centred pixels is
    ``omega = diag(1/fx^2, 1/fy^2, 1)`` and each homography's first two columns ``h, v`` give
    Zhang's two linear constraints ``h^T omega v = 0`` and ``h^T omega h = v^T omega v`` in the two
    unknowns ``1/fx^2, 1/fy^2`` (one unknown with ``fix_aspect``), the second written as the
    orthogonality of the diagonals ``(h + v) / 2`` and ``(h - v) / 2``; least squares over all
    views, each view's ``h, v`` scaled by one factor (OpenCV scales ``h`` and ``v`` to unit
    length each, which biases the second constraint: exact homographies then give focal lengths
    off by 2 %). This is the start of OpenCV's
    ``calibrateCamera`` for planar targets, and like OpenCV it takes the magnitudes of the
    solution where distortion or noise make it negative: on weak data -- little tilt, strong
    distortion -- the full IAC (3 or 5 unknowns) often has no positive solution, while these
    magnitudes still start the bundle in the basin of the optimum (weak set 124 of
    :mod:`planecal.sim.weak`, true fx 949 px: the 1-D search gives 790 px and a worse minimum).

    Raises
    ------
    DegenerateGeometryError
        The views do not constrain the focal length (a zero or non-finite solution).
    """
    H = np.asarray(H, dtype=np.float64)
    T = np.array([[1.0, 0.0, -centre[0]], [0.0, 1.0, -centre[1]], [0.0, 0.0, 1.0]])
    G = T @ H
    G = G / np.linalg.norm(G[:, :, :2], axis=(1, 2))[:, None, None]  # one scale per view: the constraints hold
    h, v = G[:, :, 0], G[:, :, 1]
    d1, d2 = 0.5 * (h + v), 0.5 * (h - v)  # omega-orthogonal iff h and v have equal omega-norms
    A = np.concatenate([h[:, :2] * v[:, :2], d1[:, :2] * d2[:, :2]])  # (2V, 2)
    b = -np.concatenate([h[:, 2] * v[:, 2], d1[:, 2] * d2[:, 2]])
    if fix_aspect:
        A = A.sum(1, keepdims=True)
    x = np.abs(np.linalg.lstsq(A, b, rcond=None)[0])
    if not np.all(np.isfinite(x)) or np.any(x <= 0):
        raise DegenerateGeometryError("the homographies do not constrain the focal length with the principal point "
                                      "at the image centre")
    f = 1.0 / np.sqrt(x)
    return (float(f[0]), float(f[0])) if fix_aspect else (float(f[0]), float(f[1]))


def closed_form_starts(init, lens, H, obj, mask, names, image_size, centre, *, skew: bool, fix_aspect: bool,
                       fix_pp: bool) -> tuple[list[Start], list[str]]:
    """Every closed-form start that succeeds, ``init``'s first, and why the others failed.

    Order: ``principal-lines`` (the paper) -> the same with the principal point at the image
    centre (eqs. 11/12 only) -> Zhang's IAC -> the focal lengths in closed form at the centre
    (:func:`focal_at_centre`, OpenCV's start) -> a 1-D search for f at the centre
    (:func:`focal_by_search`); ``zhang`` puts Zhang's IAC first. A start whose values are
    implausible (:func:`plausible`) fails. With ``fix_pp`` the principal-lines start already
    uses the centre, so the centre start is not repeated.

    Only the paper's start (principal point estimated) is built in full here. The others are
    lazy (:attr:`Start.complete`): their intrinsics are computed now, which is all the basin
    rule of :func:`best_start` needs to skip them, and their poses (for the 1-D search also its
    golden-section refinement of the grid's f) only when they are tried.
    """
    def implausible(f, pp):
        return DegenerateGeometryError(
            f"principal lines give implausible initial values (f = {f:.1f}, pp = {np.round(pp, 1).tolist()})")

    def by_lines(fixed):
        pl = initialize_principal_lines(H, obj, mask, names, fixed_pp=fixed)
        if not plausible(pl.f, pl.pp, image_size):
            raise implausible(pl.f, pl.pp)
        p0 = lens.default_params(pl.f, pl.f, pl.pp[0], pl.pp[1])
        rec = dict(f=pl.f, pp=pl.pp.tolist(), s_min=pl.s_min, lines_used=[n for n, u in zip(names, pl.used) if u])
        return p0, pl.R, pl.t, rec

    def by_lines_at(pp):  # f now (eqs. 11/12: what the basin rule needs), the exterior if it is tried
        pp = np.asarray(pp, dtype=np.float64)
        f = focal_from_homographies(H, pp)
        if not plausible(f, pp, image_size):
            raise implausible(f, pp)
        return lens.default_params(f, f, pp[0], pp[1]), None, None, {}, lambda: by_lines(pp)

    def by_zhang():
        K0 = zhang_intrinsics(H, image_size, skew=skew, fix_aspect=fix_aspect)
        if fix_pp:
            K0[0, 2], K0[1, 2] = centre
        if not plausible(min(K0[0, 0], K0[1, 1]), K0[:2, 2], image_size):
            raise DegenerateGeometryError(f"Zhang's closed form gives implausible intrinsics {K0.round(1).tolist()}")
        p0 = lens.default_params(K0[0, 0], K0[1, 1], K0[0, 2], K0[1, 2])
        if skew:
            p0[4] = K0[0, 1]
        return p0, None, None, dict(K=K0.tolist()), poses_of(p0)

    def by_iac_centre():
        fx, fy = focal_at_centre(H, centre, fix_aspect=fix_aspect)
        if not plausible(min(fx, fy), centre, image_size):
            raise DegenerateGeometryError(f"implausible focal lengths {fx:.1f}, {fy:.1f}")
        p0 = lens.default_params(fx, fy, centre[0], centre[1])
        return p0, None, None, dict(fx=fx, fy=fy, pp=list(centre)), poses_of(p0)

    def by_search():  # the grid's focal length tells the basin; the golden section only if it is tried
        f = _focal_grid(np.asarray(H, dtype=np.float64), centre, image_size)[0]
        return lens.default_params(f, f, centre[0], centre[1]), None, None, {}, search_complete

    def search_complete():
        f = focal_by_search(H, centre, image_size)
        p0 = lens.default_params(f, f, centre[0], centre[1])
        return (p0, *poses_from_homographies(lens.K_from_params(p0), H), dict(f=f, pp=list(centre)))

    def poses_of(p0):
        return lambda: (p0, *poses_from_homographies(lens.K_from_params(p0), H), {})

    lines = [("principal-lines", (lambda: by_lines_at(centre)) if fix_pp else (lambda: (*by_lines(None), None)))]
    if not fix_pp:
        lines.append((CENTRE_LABEL, lambda: by_lines_at(centre)))
    zhang = [("zhang", by_zhang)]
    steps = ((lines + zhang if init == "principal-lines" else zhang + lines)
             + [(IAC_CENTRE_LABEL, by_iac_centre), (SEARCH_LABEL, by_search)])
    starts, errors = [], []
    for label, fn in steps:
        try:
            p0, R0, t0, rec, complete = fn()
        except DegenerateGeometryError as exc:
            errors.append(f"{label}: {exc.message}")
            continue
        starts.append(Start(label, p0, R0, t0, rec, complete))
    return starts, errors


def _near(p: np.ndarray, q: np.ndarray, size: float) -> bool:
    """Start intrinsics ``p`` in the basin of the solution ``q`` (fx fy cx cy first): focal lengths
    within :data:`BASIN_F` and principal points within :data:`BASIN_PP` of the larger image side."""
    return bool(np.all(np.abs(p[:2] - q[:2]) <= BASIN_F * np.abs(q[:2]))
                and np.all(np.abs(p[2:4] - q[2:4]) <= BASIN_PP * size))


def firm_solution(sol) -> bool:
    """Whether a bundle solution is well determined: sigma of fx, fy below :data:`FIRM_F` of their
    values. The basin rule of :func:`best_start` applies to such solutions only: on weak data nearby
    starts may reach other minima."""
    std = sol.camera_std(0)[:2]
    return bool(np.all(np.isfinite(std)) and np.all(std <= FIRM_F * np.abs(sol.state.params[0][:2])))


def best_start(starts: list[Start], solve: Callable, finish: Callable, cost: Callable,
               image_size) -> tuple[object, Start, list[dict]]:
    """Refine the starts and return the solution of the lowest cost, its start and a row per start.

    The first start is refined fully (the one bundle of well-conditioned data). Each further
    start is skipped when its intrinsics lie in the basin of the best solution so far
    (:func:`_near`: the closed forms of good data, biased by the lens distortion, scatter by
    up to 20 % about the optimum and all lead there) and that solution is well determined
    (sigma of fx, fy below :data:`FIRM_F`); otherwise it is screened with
    :data:`SCREEN_ITERATIONS` iterations and refined fully when its cost is then at most
    :data:`PROMISING_FACTOR` times the best cost. Beside a solution that is not well determined
    (weak data: the minima lie close together, and a start that looks worse after a few
    iterations can end lower) every start is refined fully. A refined start wins with a cost
    lower by more than :data:`SAME_COST` relative.

    Parameters
    ----------
    starts
        In order of preference.
    solve
        ``solve(start_or_solution, max_iterations | None) -> BundleSolution`` (None: the full
        limit); it must not raise on singular normal equations (``raise_on_singular=False``).
    finish
        ``finish(solution) -> solution``: the post-processing of a fully refined start (the
        mirrored-pose check).
    cost
        ``cost(solution) -> float`` (the loss the bundle minimises).

    Returns
    -------
    (solution, start, rows)
        ``rows``: per start its label, initial ``fx fy cx cy``, screened and final cost, RMS and
        status (``won``, ``refined``, ``screened out``, ``in the basin of <label>``,
        ``failed: ...``). The solution is None when no start converged to a usable solution (the
        caller then re-runs the first start to raise its error).
    """
    size = float(max(image_size))
    rows = {s.label: {"start": s.label, "intrinsics": [float(v) for v in s.p0[:4]]} for s in starts}

    def usable(sol) -> bool:
        p = sol.state.params[0]
        return bool(np.isfinite(cost(sol)) and p[0] > 0 and p[1] > 0)

    def fail(s, exc):
        rows[s.label]["status"] = f"failed: {getattr(exc, 'message', 'diverged')}"

    firm = firm_solution

    best: tuple[Start, object, float] | None = None
    for s in starts:
        if best is not None and _near(s.p0, best[1].state.params[0], size) and firm(best[1]):
            rows[s.label]["status"] = f"in the basin of {best[0].label}"
            continue
        x = s.ready()
        if best is not None and firm(best[1]):  # (on weak data every start is refined fully)
            try:
                x = solve(s, SCREEN_ITERATIONS)
            except (PlanecalError, np.linalg.LinAlgError) as exc:  # (a start that diverges to inf/NaN)
                fail(s, exc)
                continue
            c = cost(x) if usable(x) else np.inf
            rows[s.label]["screen_cost"] = float(c)
            if not c <= PROMISING_FACTOR * best[2]:
                rows[s.label]["status"] = "screened out"
                continue
        try:
            sol = finish(solve(x, None))
        except (PlanecalError, np.linalg.LinAlgError) as exc:
            fail(s, exc)
            continue
        ok = sol.lm.converged and sol.rank_ok and usable(sol)
        c = cost(sol) if ok else np.inf
        rows[s.label].update(cost=float(c), rms=float(np.sqrt(np.sum(sol.residuals**2) / max(sol.problem.n_obs, 1))))
        if not ok:
            rows[s.label]["status"] = "failed: " + ("singular normal equations" if not sol.rank_ok
                                                    else sol.lm.stop_reason)
            continue
        rows[s.label]["status"] = "refined"
        if best is None or c < best[2] * (1.0 - SAME_COST):
            best = (s, sol, c)
    if best is None:
        return None, starts[0], [rows[s.label] for s in starts]
    rows[best[0].label]["status"] = "won"
    return best[1], best[0], [rows[s.label] for s in starts]
