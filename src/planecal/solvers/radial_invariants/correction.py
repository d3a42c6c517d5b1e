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
from ...models import radial_correction as _radial_correction  # noqa: F401  (registers the model)
from ...models.radial_correction import radial_correct, radial_distort
from ...observations import Observations
from ...optim.dense import dense_lm
from .centre import _conic_gradient_norm, cross_ratio_residuals, estimate_distortion_centre
from .coefficients import collinearity_residuals, estimate_k1_k
from .lines import CollinearSet, _explicit_lines, grid_lines, quadruples, triplets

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
    if kf.message:
        messages.append(kf.message)
    centre = cf.centre if centre_determined else o0.copy()
    k1p, k = kf.k1p, kf.k
    refined = False
    joint_rms = joint_std = None
    if refine and centre_determined and kf.distortion_detected:
        gn = _conic_gradient_norm(Pq, cq, centre)
        ok = gn > 1e-12 * np.median(gn)
        wq = np.where(ok, 1.0 / np.where(ok, gn, 1.0), 0.0)
        x = np.r_[centre, k1p, k]
        for _ in range(10):
            fit = dense_lm(_joint_fun(Pq, cq, wq, Tp), x, max_iterations=max_iterations)
            moved = float(np.linalg.norm(fit.x[:2] - x[:2]))
            x = fit.x
            gn = _conic_gradient_norm(Pq, cq, x[:2])
            ok = gn > 1e-12 * np.median(gn)
            wq = np.where(ok, 1.0 / np.where(ok, gn, 1.0), 0.0)
            if moved < 1e-9:
                break
        centre, k1p, k = x[:2].copy(), float(x[2]), abs(float(x[3]))
        refined = True
        joint_rms = fit.rms
        joint_std = fit.std.tolist()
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
        centre_std=cf.std.tolist() if centre_determined else [np.inf, np.inf],
        centre_iterations=cf.iterations,
        centre_determined=centre_determined,
        k_rms=kf.rms,
        k_condition=kf.condition,
        k_std=kf.std.tolist(),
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
