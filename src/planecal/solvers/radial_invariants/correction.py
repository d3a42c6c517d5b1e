"""Step C: the radial correction (eqs. 48-49, :class:`RadialCorrection`, file format
``planecal-radial-correction``), its diagnostics and :func:`estimate_radial_correction` (steps A-C
and the joint refinement).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..._errors import FileFormatError, InputError
from ..._perf import single_threaded_blas
from ..._util import check_bool, check_int, read_json, same_version, write_json
from ...geometry.homography import apply_homography, estimate_homographies
from ...models import radial_correction as _radial_correction  # noqa: F401  (registers the model)
from ...models.radial_correction import radial_correct, radial_distort
from ...observations import Observations
from ...optim.dense import dense_lm
from ..observability import PP_REL_STD
from .centre import (
    _conic_gradient_norm,
    cross_ratio_residuals,
    estimate_distortion_centre,
    far_from_centre,
    residual_point_gradient,
)
from .coefficients import collinearity_point_gradient, collinearity_residuals, estimate_k1_k
from .lines import CollinearSet, _explicit_lines, grid_lines, quadruples, triplets

#: Step A's centre is called poorly determined when its std exceeds this fraction of the image width or
#: height (docs/methods/radial_invariants.md §2): beyond it the step-A estimate scatters by more than its
#: first-order std (RMS error/std 1.5-1.6 at 0.9-1.2 % of the image, 1.9-2.3 with a bias of 2 std at 3-4 %).
#: After the joint refinement, whose std matched the scatter up to 2 %, the bundle's PP_REL_STD applies.
CENTRE_REL_STD = 0.01

RADIAL_FORMAT = "planecal-radial-correction"
RADIAL_VERSION = 1


@dataclass
class RadialDiagnostics:
    """Diagnostics of :func:`estimate_radial_correction`.

    Attributes
    ----------
    n_lines, n_quadruples, n_triplets
        Data used.
    centre_residual
        ``"sampson"`` (pixels) or ``"paper"`` (dimensionless F).
    centre_rms, centre_condition, centre_std, centre_iterations
        Step A: residual RMS, condition number of ``J^T J``, implied standard deviation of
        ``(u0~, v0~)`` (pixels), iterations.
    centre_determined
        False when the data do not determine the centre (then ``centre`` is the start).
    k_rms, k_condition, k_std, k_iterations
        Step B: collinearity RMS (pixels), condition number (Jacobi-scaled), standard
        deviations of ``(k1', k)``.
    distortion_detected, k_determined
        Significance of ``k1'`` (3 sigma) and of ``k``.
    refined
        True if the joint refinement (docs/methods/radial_invariants.md §6 extension) was run; ``joint_rms`` its RMS and
        ``joint_std`` the standard deviations of ``(u0~, v0~, k1', k)``.
    line_labels, line_rms_before, line_rms_after
        Per collinear set (``view:row``/``view:column``): RMS distance (pixels) of its points
        from their total-least-squares line, before and after correction.
    messages
        Warnings (undetermined centre, no distortion...).
    line_bend_rms, line_noise_rms, lines_bent
        Straightness test of the collinear sets before correction (:func:`line_bending`): RMS
        distance from straight lines, noise RMS (cubic fits), and whether they bend beyond the
        noise. "No measurable radial distortion" is only said when they do not.
    """

    n_lines: int
    n_quadruples: int
    n_triplets: int
    centre_residual: str
    centre_rms: float
    centre_condition: float
    centre_std: list[float]
    centre_iterations: int
    centre_determined: bool
    k_rms: float
    k_condition: float
    k_std: list[float]
    k_iterations: int
    distortion_detected: bool
    k_determined: bool
    parametrisation: str
    refined: bool = False
    joint_rms: float | None = None
    joint_std: list[float] | None = None
    line_labels: list[str] = field(default_factory=list)
    line_rms_before: list[float] = field(default_factory=list)
    line_rms_after: list[float] = field(default_factory=list)
    messages: list[str] = field(default_factory=list)
    line_bend_rms: float | None = None
    line_noise_rms: float | None = None
    lines_bent: bool | None = None

    @property
    def collinearity_rms_after(self) -> float:
        """RMS over all lines of the per-line RMS after correction (pixels)."""
        a = np.asarray(self.line_rms_after)
        return float(np.sqrt(np.mean(a * a))) if a.size else 0.0

    @property
    def collinearity_rms_before(self) -> float:
        a = np.asarray(self.line_rms_before)
        return float(np.sqrt(np.mean(a * a))) if a.size else 0.0

    def to_dict(self) -> dict:
        d = dict(self.__dict__)
        return {k: (_finite_or_none(v)) for k, v in d.items()}

    @classmethod
    def from_dict(cls, d: dict) -> RadialDiagnostics:
        d = dict(d)
        for k in ("centre_std", "k_std", "joint_std"):
            if d.get(k) is not None:
                d[k] = [np.inf if x is None else float(x) for x in d[k]]
        for k in ("centre_condition", "k_condition"):
            if d.get(k) is None:
                d[k] = np.inf
        return cls(**d)


def _finite_or_none(v):
    if isinstance(v, float | np.floating):
        return float(v) if np.isfinite(v) else None
    if isinstance(v, list | tuple | np.ndarray):
        return [_finite_or_none(x) for x in v]
    if isinstance(v, np.bool_):
        return bool(v)
    return v


LINE_BEND_P_VALUE = 1e-3
"""Significance level of the straightness test of :func:`line_bending`."""


def line_bending(sets: Sequence[CollinearSet]) -> tuple[float, float, bool]:
    """Are the collinear sets bent beyond their own noise?

    Each set of ``n >= 5`` points is expressed in the frame of its total-least-squares line
    (``t`` along, ``d`` across) and ``d`` is fitted by a line (2 parameters) and by a cubic in
    ``t`` (4 parameters: the bow of radial distortion is even and odd in ``t``). Pooled over
    the sets, the cubic's residual gives the noise and the F test of the two extra terms
    decides whether the sets bend (p < :data:`LINE_BEND_P_VALUE`).

    Returns
    -------
    bend_rms
        RMS distance of the points from their straight lines (pixels).
    noise_rms
        RMS residual of the cubic fits, corrected for their degrees of freedom (pixels).
    bent
        True if the bending is significant.
    """
    from scipy.stats import f as f_dist

    rss1 = rss3 = 0.0
    n1 = n3 = n_pts = 0
    for ln in sets:  # one small least-squares fit per line (not per point)
        P = ln.image_points
        if len(P) < 5:
            continue
        c = P - P.mean(0)
        _, _, vt = np.linalg.svd(c, full_matrices=False)
        t, d = c @ vt[0], c @ vt[1]
        t = t / max(float(np.abs(t).max()), 1e-300)
        A = np.vander(t, 4, increasing=True)
        r1 = d - A[:, :2] @ np.linalg.lstsq(A[:, :2], d, rcond=None)[0]
        r3 = d - A @ np.linalg.lstsq(A, d, rcond=None)[0]
        rss1 += float(r1 @ r1)
        rss3 += float(r3 @ r3)
        n1 += len(P) - 2
        n3 += len(P) - 4
        n_pts += len(P)
    if n3 <= 0:
        return float("nan"), float("nan"), False
    bend = float(np.sqrt(rss1 / n_pts))
    noise = float(np.sqrt(rss3 / n3))
    if rss3 <= 1e-30 * max(rss1, 1e-300):  # exactly cubic (noise-free): bent iff rss1 > 0 measurably
        return bend, noise, bool(rss1 > 1e-20 * n_pts)
    F = ((rss1 - rss3) / (n1 - n3)) / (rss3 / n3)
    return bend, noise, bool(f_dist.sf(F, n1 - n3, n3) < LINE_BEND_P_VALUE)


def _line_rms(pts: np.ndarray) -> float:
    c = pts - pts.mean(0)
    s = np.linalg.svd(c, compute_uv=False)
    return float(s[-1] / np.sqrt(len(pts)))


@dataclass
class RadialCorrection:
    """Correction parameters ``(u0~, v0~, k1', k)`` of the explicit radial model (eqs. 48-49).

    Attributes
    ----------
    centre
        (2,) distortion centre ``(u0~, v0~)`` (pixels).
    k1p
        ``k1'`` (px^-2).
    k
        Scale factor ``d_x/d_y``.
    image_size
        ``(width, height)`` of the images the correction was estimated on, or None.
    diagnostics
        :class:`RadialDiagnostics` of the estimation, or None.
    """

    centre: np.ndarray
    k1p: float
    k: float
    image_size: tuple[int, int] | None = None
    diagnostics: RadialDiagnostics | None = None

    def __post_init__(self) -> None:
        self.centre = np.asarray(self.centre, dtype=np.float64).reshape(2)
        self.k1p = float(self.k1p)
        self.k = float(self.k)
        if not (np.all(np.isfinite(self.centre)) and np.isfinite(self.k1p) and np.isfinite(self.k) and self.k > 0):
            raise InputError(
                f"invalid radial correction: centre {self.centre.tolist()}, k1' {self.k1p}, k {self.k}"
            )

    def correct(self, pixels) -> np.ndarray:
        """Ideal pixels ``(..., 2)`` of measured pixels (eqs. 48-49)."""
        return radial_correct(pixels, self.centre, self.k1p, self.k)

    def distort(self, ideal):
        """Measured pixels whose correction is ``ideal`` ``(..., 2)`` (radial cubic); ``(pixels, valid)``."""
        return radial_distort(ideal, self.centre, self.k1p, self.k)

    def displacement(self, pixels) -> np.ndarray:
        """Correction vectors ``correct(m) - m`` (..., 2) in pixels."""
        m = np.asarray(pixels, dtype=np.float64)
        return self.correct(m) - m

    def to_dict(self) -> dict:
        d = {
            "format": RADIAL_FORMAT,
            "version": RADIAL_VERSION,
            "centre": self.centre.tolist(),
            "k1p": self.k1p,
            "k": self.k,
            "model": "ubar = u + k1p du (k^2 du^2 + dv^2), vbar = v + k1p dv (k^2 du^2 + dv^2), "
            "du = u - centre[0], dv = v - centre[1] (Wei & Ma 1994, eqs. 48-49)",
        }
        if self.image_size is not None:
            d["image_size"] = list(self.image_size)
        if self.diagnostics is not None:
            d["diagnostics"] = self.diagnostics.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict, where: str = "radial correction") -> RadialCorrection:
        if not isinstance(d, dict):
            raise FileFormatError(f"{where}: expected a JSON object")
        if d.get("format") != RADIAL_FORMAT:
            raise FileFormatError(f"{where}: format is {d.get('format')!r}, expected {RADIAL_FORMAT!r}")
        if not same_version(d.get("version"), RADIAL_VERSION):
            raise FileFormatError(f"{where}: unsupported version {d.get('version')!r} (this planecal reads 1)")
        for old, new in (("center", "centre"), ("k1", "k1p")):
            if old in d and new not in d:
                raise FileFormatError(f"{where}: field {old!r} is called {new!r}")
        try:
            diag = d.get("diagnostics")
            return cls(
                np.asarray(d["centre"], dtype=np.float64),
                float(d["k1p"]),
                float(d["k"]),
                None if d.get("image_size") is None else tuple(int(x) for x in d["image_size"]),
                None if diag is None else RadialDiagnostics.from_dict(diag),
            )
        except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
            raise FileFormatError(f"{where}: malformed radial correction ({exc})") from None

    def save(self, path: str | os.PathLike, *, force: bool = False) -> Path:
        """Write the ``planecal-radial-correction`` JSON file atomically."""
        return write_json(path, self.to_dict(), force=force)

    @classmethod
    def load(cls, path: str | os.PathLike) -> RadialCorrection:
        """Read a file written by :meth:`save`."""
        return cls.from_dict(read_json(path), str(path))


def _model_sets(sets: Sequence[CollinearSet], centre, k1p: float, k: float, observations: Observations):
    """Noise-free image points of the fitted correction and the sets' point identities.

    A view of a planar board (the grid rows and columns): its corrected points are fitted by a homography
    from the board (least squares in the image), and the board points mapped by it are distorted back by the
    correction. Other sets (``lines=`` given, 3-D targets): each set's corrected points are fitted by a line
    and a 1-D projective map from the world positions ``t`` onto it. Returns the sets with those points, the
    sets whose "points" are the global point ids (twice, to reuse :func:`quadruples` and :func:`triplets`)
    and the number of distinct points.
    """
    ids: dict = {}
    gid = [np.array([ids.setdefault((ln.view, int(i)), len(ids)) for i in ln.index]) for ln in sets]
    model = np.full((len(ids), 2), np.nan)
    views = {v.name: v for v in observations.views}
    planar = {}
    for name in {ln.view for ln in sets if ln.kind in ("row", "column")}:  # (one homography per view)
        v = views[name]
        P = v.object_points
        if len(P) >= 4 and np.ptp(P[:, 2]) <= 1e-9 * max(float(np.ptp(P[:, :2])), 1.0):
            fit = estimate_homographies(P[:, :2], radial_correct(v.image_points, centre, k1p, k), robust=False,
                                        names=[name])
            planar[name] = radial_distort(apply_homography(fit.H, P[:, :2]), centre, k1p, k)[0]
    for ln, g in zip(sets, gid):  # (one small fit per other line, as line_bending)
        if ln.kind in ("row", "column") and ln.view in planar:
            model[g] = planar[ln.view][ln.index]
            continue
        c = radial_correct(ln.image_points, centre, k1p, k)
        m = c.mean(0)
        _, _, vt = np.linalg.svd(c - m)
        s = (c - m) @ vt[0]
        t = ln.t - ln.t.mean()
        h = np.linalg.lstsq(np.c_[t, np.ones_like(t), -t * s], s, rcond=None)[0]
        ideal = m + ((h[0] * t + h[1]) / (h[2] * t + 1.0))[:, None] * vt[0]
        model[g] = radial_distort(ideal, centre, k1p, k)[0]
    msets = [CollinearSet(ln.view, ln.kind, model[g], ln.t, ln.index) for ln, g in zip(sets, gid)]
    isets = [CollinearSet(ln.view, ln.kind, np.c_[g, g].astype(np.float64), ln.t, ln.index) for ln, g in zip(sets, gid)]
    return msets, isets, len(ids)


def _scatter_rows(grad: np.ndarray, pid: np.ndarray, n_points: int) -> np.ndarray:
    """(R, 2 n_points) derivative of R residuals w.r.t. every point from (R, m, 2) per-residual gradients
    and the (R, m) ids of their points (a point shared by residuals correlates them)."""
    G = np.zeros((len(grad), n_points, 2))
    rows = np.repeat(np.arange(len(grad)), grad.shape[1])
    np.add.at(G, (rows, pid.reshape(-1).astype(np.int64)), grad.reshape(-1, 2))
    return G.reshape(len(grad), -1)


def _scaled_condition(H: np.ndarray) -> float:
    """Condition number of a normal matrix after Jacobi scaling (the unknowns differ by 1e9 in size)."""
    d = np.sqrt(np.abs(np.diag(H)))
    if not np.all(d > 0):
        return np.inf
    return float(np.linalg.cond(H / np.outer(d, d)))


def _sandwich_std(J: np.ndarray, G: np.ndarray, r_measured: np.ndarray) -> tuple[np.ndarray, float]:
    """Standard deviations of a least-squares estimate from the Jacobian ``J`` (n, p) and the residuals'
    derivative ``G`` (n, 2N) w.r.t. the image points, both at the model points: ``cov = sigma^2 B B^T``,
    ``B = (J^T J)^-1 J^T G`` (the residuals share points, so they are correlated). ``sigma^2``, the image
    noise per coordinate, is ``sum r^2 / sum |G_i|^2`` over the residuals at the measured points, times
    ``n/(n - p)``. Returns ``(std, sigma)``; ``std`` infinite where ``J^T J`` is singular."""
    n, p = J.shape
    H = J.T @ J
    gg = float(np.sum(G * G))
    if not (np.all(np.isfinite(H)) and gg > 0) or _scaled_condition(H) > 1e14:
        return np.full(p, np.inf), float("nan")
    sigma = float(np.sqrt(np.sum(r_measured**2) / gg * n / max(n - p, 1)))
    B = np.linalg.solve(H, J.T @ G)
    return sigma * np.sqrt(np.sum(B * B, 1)), sigma


def _stage_std_at_model(observations, sets, Pq, cq, Tp, cf, centre, k1p, k, quadruple_mode, triplet_mode):
    """Standard deviations of step A's centre and of step B's ``(k1', k)`` (which is conditional on that
    centre), linearised at the fitted correction's noise-free points (docs/methods/radial_invariants.md §2,
    "How well the centre is determined"): ``dC = -(J_A^T J_A)^-1 J_A^T G_A dp`` and
    ``d(k1', k) = -(J_B^T J_B)^-1 J_B^T (G_B dp + J_BC dC)``. Returns ``std`` (4,) of ``(u0~, v0~, k1', k)``."""
    msets, isets, n_pts = _model_sets(sets, centre, k1p, k, observations)
    Pm, _, _ = quadruples(msets, quadruple_mode)
    Pid, _, _ = quadruples(isets, quadruple_mode)
    used = cf.used if cf.used is not None else np.ones(len(cq), dtype=bool)
    Pm, cm, Pid, Pq = Pm[used], cq[used], Pid[used][..., 0], Pq[used]
    if cf.residual == "sampson":
        gn = _conic_gradient_norm(Pm, cm, centre)
        ok = gn > 1e-12 * np.median(gn)
        Pm, cm, Pid, Pq, gn = Pm[ok], cm[ok], Pid[ok], Pq[ok], gn[ok]
        kw = {"residual": "conic", "weights": 1.0 / gn}
        r_meas = cross_ratio_residuals(Pq, cm, centre, residual="conic",
                                       weights=1.0 / _conic_gradient_norm(Pq, cm, centre))
    else:
        kw = {"residual": "paper"}
        r_meas = cross_ratio_residuals(Pq, cm, centre, residual="paper")
    _, Ja = cross_ratio_residuals(Pm, cm, centre, jacobian=True, **kw)
    Ga = _scatter_rows(residual_point_gradient(Pm, cm, centre, **kw), Pid, n_pts)
    _, sigma = _sandwich_std(Ja, Ga, r_meas)
    Ha = Ja.T @ Ja
    if not np.isfinite(sigma) or _scaled_condition(Ha) > 1e14:
        return np.full(4, np.inf)
    dC = -np.linalg.solve(Ha, Ja.T @ Ga)                                  # (2, 2N)
    Tm, _ = triplets(msets, triplet_mode)
    Tid, _ = triplets(isets, triplet_mode)
    _, Jb = collinearity_residuals(Tm, centre, k1p, k, jacobian=True)    # (T, 4): (u0, v0, k1', k)
    Gb = _scatter_rows(collinearity_point_gradient(Tm, centre, k1p, k), Tid[..., 0], n_pts)
    Hb = Jb[:, 2:].T @ Jb[:, 2:]
    if _scaled_condition(Hb) > 1e14:
        return np.r_[sigma * np.sqrt(np.sum(dC * dC, 1)), np.inf, np.inf]
    dk = -np.linalg.solve(Hb, Jb[:, 2:].T @ (Gb + Jb[:, :2] @ dC))     # (2, 2N)
    D = np.concatenate([dC, dk])
    return sigma * np.sqrt(np.sum(D * D, 1))


def _joint_std_at_model(observations, sets, Pq, cq, Tp, x, used, quadruple_mode, triplet_mode):
    """Standard deviations of the joint refinement's ``(u0~, v0~, k1', k)`` at the model points (``used``:
    the quadruples of its last pass)."""
    msets, isets, n_pts = _model_sets(sets, x[:2], x[2], x[3], observations)
    Pm, _, _ = quadruples(msets, quadruple_mode)
    Pid, _, _ = quadruples(isets, quadruple_mode)
    Tm, _ = triplets(msets, triplet_mode)
    Tid, _ = triplets(isets, triplet_mode)
    gn = _conic_gradient_norm(Pm, cq, x[:2])
    ok = used & (gn > 1e-12 * np.median(gn))
    wq = np.where(ok, 1.0 / np.where(ok, gn, 1.0), 0.0)
    _, J = _joint_fun(Pm, cq, wq, Tm)(x, True)
    Gq = _scatter_rows(residual_point_gradient(Pm, cq, x[:2], residual="conic", weights=wq), Pid[..., 0], n_pts)
    Gt = _scatter_rows(collinearity_point_gradient(Tm, x[:2], x[2], x[3]), Tid[..., 0], n_pts)
    gm = _conic_gradient_norm(Pq, cq, x[:2])
    wm = np.where(ok, 1.0 / np.where(ok, gm, 1.0), 0.0)
    r_meas = _joint_fun(Pq, cq, wm, Tp)(x, False)
    return _sandwich_std(J, np.concatenate([Gq, Gt]), r_meas)[0]


def _joint_fun(Pq, cq, wq, T):
    def fun(x, jac):
        o = x[:2]
        if not jac:
            r1 = cross_ratio_residuals(Pq, cq, o, residual="conic", weights=wq)
            r2 = collinearity_residuals(T, o, x[2], x[3])
            return np.concatenate([r1, r2])
        r1, J1 = cross_ratio_residuals(Pq, cq, o, residual="conic", weights=wq, jacobian=True)
        r2, J2 = collinearity_residuals(T, o, x[2], x[3], jacobian=True)
        J1f = np.concatenate([J1, np.zeros((len(r1), 2))], 1)
        return np.concatenate([r1, r2]), np.concatenate([J1f, J2], 0)

    return fun


@single_threaded_blas
def estimate_radial_correction(
    observations: Observations,
    *,
    lines: Sequence | None = None,
    centre0=None,
    quadruple_mode: str = "spread",
    triplet_mode: str = "all",
    centre_residual: str = "sampson",
    parametrisation: str = "paper",
    min_line_distance: float = 0.1,
    max_centre_std: float | None = None,
    refine: bool = False,
    max_iterations: int = 100,
) -> RadialCorrection:
    """Explicit radial correction from collinear sets (Wei & Ma 1994 §IV, steps A-C).

    Parameters
    ----------
    observations
        Images of a grid target (plane poses not needed; several views are pooled).
    lines
        Collinear sets: :class:`CollinearSet` objects or ``(view name or index, point indices)``
        pairs. Default: the rows and columns of every view (:func:`grid_lines`).
    centre0
        Start of the centre search (pixels); default the frame centre ``((W-1)/2, (H-1)/2)``.
    quadruple_mode, triplet_mode
        See :func:`quadruples` and :func:`triplets`.
    centre_residual
        ``"sampson"`` (default) or ``"paper"`` (eq. 43 as printed).
    parametrisation
        ``"paper"`` (``(k1', k)`` with the special first step, eq. 47) or ``"alpha-beta"``.
    min_line_distance
        Step A uses only lines whose chord passes at least this fraction of the half image
        diagonal from the current centre (the paper's "border lines"; 0 keeps all lines). With
        noise, lines through the centre pull the solution onto themselves; 0.1 removes that
        bias on the synthetic replica (docs/methods/radial_invariants.md).
    max_centre_std
        Implied centre standard deviation (pixels) above which the centre is declared
        undetermined; default 10 % of the image diagonal.
    refine
        Joint refinement of ``(u0~, v0~, k1', k)`` over both residual sets (docs/methods/radial_invariants.md §6; an
        extension, not in the paper).

    Returns
    -------
    RadialCorrection
        With :class:`RadialDiagnostics`.

    Raises
    ------
    InputError
        Too few collinear sets (fewer than 2 quadruples of >= 4 points, or 2 triplets).
    """
    if not isinstance(observations, Observations):
        raise InputError(f"expected Observations, got {type(observations).__name__}")
    refine = check_bool(refine, "refine")
    check_int(max_iterations, "max_iterations", minimum=1)
    if not (isinstance(min_line_distance, int | float | np.number) and not isinstance(min_line_distance, bool)
            and 0.0 <= min_line_distance < 1.0):
        raise InputError(
            f"min_line_distance must be a fraction in [0, 1) of the half diagonal, got {min_line_distance!r}")
    W, H = observations.image_size
    o0 = np.array([(W - 1) / 2.0, (H - 1) / 2.0]) if centre0 is None else np.asarray(centre0, float).reshape(2)
    diag = float(np.hypot(W, H))
    if max_centre_std is None:
        max_centre_std = 0.1 * diag
    if not (np.all(np.isfinite(o0)) and -0.5 * W <= o0[0] <= 1.5 * W and -0.5 * H <= o0[1] <= 1.5 * H):
        raise InputError(
            f"centre0 {tuple(float(x) for x in o0)} lies far outside the {W} x {H} image: the distortion "
            "centre of a lens is near the image centre, and the search only converges from nearby",
            hint="start at the image centre (the default) or at a point inside the image",
        )
    sets = grid_lines(observations, min_points=3) if lines is None else _explicit_lines(observations, lines)
    if not sets:
        raise InputError(
            "no collinear sets of at least 3 points in the observations",
            hint="the target needs rows and columns of points (a grid), or pass lines= explicitly",
        )
    Pq, cq, _ = quadruples(sets, quadruple_mode)
    if len(cq) < 2:
        raise InputError(
            f"the distortion centre needs at least 2 collinear sets of >= 4 points, found {len(cq)} "
            f"(of {len(sets)} sets of >= 3 points)",
            hint="use a grid with rows and columns of at least 4 points (points on a single line do "
            "not determine the centre)",
        )
    Tp, _ = triplets(sets, triplet_mode)
    bend_rms, noise_rms, bent = line_bending(sets)
    straight = (f"the lines bend by {bend_rms:.3g} px RMS against {noise_rms:.3g} px of noise, so radial distortion "
                "IS measurable" if bent else "the lines are straight to their noise level (no measurable radial "
                "distortion)")
    messages: list[str] = []
    cf = estimate_distortion_centre(
        Pq,
        cq,
        o0,
        residual=centre_residual,
        exclude_radius=min_line_distance * diag / 2,
        max_centre_std=max_centre_std,
        max_iterations=max_iterations,
    )
    if cf.message:
        messages.append(f"{cf.message}; {straight}" + ("" if not bent else
                        ": the centre is left at the start point, the correction may be poor"))
    kf = estimate_k1_k(Tp, cf.centre, parametrisation=parametrisation, max_iterations=max_iterations)
    centre_determined = cf.determined
    if cf.determined and not kf.distortion_detected:
        # no significant distortion: whatever point step A converged to is not a centre
        centre_determined = False
        messages.append(
            f"distortion centre undetermined: k1' is not significant; {straight}; the centre is left at the "
            "start point and the correction is near the identity"
        )
        kf = estimate_k1_k(Tp, o0, parametrisation=parametrisation, max_iterations=max_iterations)
    centre_std = np.full(2, np.inf)
    if centre_determined:
        # the std at the fitted correction's noise-free points: at the measured points the derivative of
        # the cross ratios w.r.t. the centre is partly made of the noise (2-5x too small a std)
        stage_std = _stage_std_at_model(observations, sets, Pq, cq, Tp, cf, cf.centre, kf.k1p, kf.k, quadruple_mode,
                                        triplet_mode)
        centre_std = stage_std[:2]
        if not float(np.max(centre_std)) <= max_centre_std:
            centre_determined = False
            messages.append(
                f"distortion centre undetermined (its std is ({centre_std[0]:.3g}, {centre_std[1]:.3g}) px, above "
                f"max_centre_std = {max_centre_std:.3g} px); {straight}: the centre is left at the start point")
            kf = estimate_k1_k(Tp, o0, parametrisation=parametrisation, max_iterations=max_iterations)
            centre_std = np.full(2, np.inf)
    if kf.message:
        messages.append(kf.message)
    centre = cf.centre if centre_determined else o0.copy()
    k1p, k = kf.k1p, kf.k
    refined = False
    joint_rms = joint_std = None
    if refine and centre_determined and kf.distortion_detected:
        radius = min_line_distance * diag / 2

        def sampson_weights(o):  # (as step A: quadruples on lines near the centre are left out)
            gn = _conic_gradient_norm(Pq, cq, o)
            ok = (gn > 1e-12 * np.median(gn)) & far_from_centre(Pq, o, radius)
            return np.where(ok, 1.0 / np.where(ok, gn, 1.0), 0.0)

        wq = sampson_weights(centre)
        x = np.r_[centre, k1p, k]
        for _ in range(10):
            fit = dense_lm(_joint_fun(Pq, cq, wq, Tp), x, max_iterations=max_iterations)
            moved = float(np.linalg.norm(fit.x[:2] - x[:2]))
            x = fit.x
            wq = sampson_weights(x[:2])
            if moved < 1e-9:
                break
        centre, k1p, k = x[:2].copy(), float(x[2]), abs(float(x[3]))
        refined = True
        joint_rms = fit.rms
        # (at the model points, with the correlations of the residuals that share points: the LM's own std,
        # at the measured points and as if every residual were independent, was 3-70x too small)
        joint_std = _joint_std_at_model(observations, sets, Pq, cq, Tp, np.r_[centre, k1p, k], wq > 0, quadruple_mode,
                                        triplet_mode).tolist()
    final_std = np.asarray(joint_std[:2]) if refined else centre_std
    limit = PP_REL_STD if refined else CENTRE_REL_STD
    if centre_determined and (final_std[0] > limit * W or final_std[1] > limit * H):
        messages.append(
            f"the distortion centre ({centre[0]:.1f}, {centre[1]:.1f}) is poorly determined: its standard deviation "
            f"({final_std[0]:.3g}, {final_std[1]:.3g}) px exceeds {limit:.0%} of the image"
            + ("" if refined else ", and beyond that step A's estimate scatters by more than its std and is biased")
            + ": the centre is found only from the bending of the lines; use lines nearer the image border, less "
            "noise or a lens with more distortion" + ("" if refined else ", or refine jointly (refine=True)"))
    labels = [ln.label for ln in sets]
    before = [_line_rms(ln.image_points) for ln in sets]
    after = [_line_rms(radial_correct(ln.image_points, centre, k1p, k)) for ln in sets]
    diag_rec = RadialDiagnostics(
        n_lines=len(sets),
        n_quadruples=cf.n_quadruples,
        n_triplets=kf.n_triplets,
        centre_residual=centre_residual,
        centre_rms=cf.rms,
        centre_condition=cf.condition,
        centre_std=centre_std.tolist(),
        centre_iterations=cf.iterations,
        centre_determined=centre_determined,
        k_rms=kf.rms,
        k_condition=kf.condition,
        k_std=(stage_std[2:] if centre_determined else kf.std).tolist(),
        k_iterations=kf.iterations,
        distortion_detected=kf.distortion_detected,
        k_determined=kf.k_determined,
        parametrisation=parametrisation,
        refined=refined,
        joint_rms=joint_rms,
        joint_std=joint_std,
        line_labels=labels,
        line_rms_before=before,
        line_rms_after=after,
        messages=messages,
        line_bend_rms=bend_rms,
        line_noise_rms=noise_rms,
        lines_bent=bent,
    )
    return RadialCorrection(centre, k1p, k, observations.image_size, diag_rec)
