"""What the report shows of a two-plane model (Wei & Ma 1994), computed from the saved model.

The implicit model has no physical parameters and its estimation reports no covariance, so its
uncertainties come from a parametric bootstrap: the two calibration planes' image points are
replaced by the model's own projections plus Gaussian noise of the RMS of its u and v projection
residuals (per coordinate, drawn independently for u and v), the model is fitted again with its
saved settings, and the spread of the re-fitted models is measured: of the perspective centre, and
of the projection of the world points seen at a grid of pixels at a given distance from the centre
(the world frame of the planes is fixed, so there is no gauge to remove). docs/report.md,
"Two-plane models".
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._errors import PlanecalError
from ..geometry.homography import apply_homography, homography_dlt
from ..observations import Observations, View
from ..solvers.twoplane import calibrate_twoplane
from ..solvers.twoplane.mapping import monomial_names
from .diff import image_grid
from .summary import format_value
from .uncertainty import rms_stdev

__all__ = ["PlaneDiagnostics", "TwoPlaneDiagnostics", "twoplane_diagnostics", "refit_twoplane", "world_unit"]


def world_unit(cam) -> str:
    """The length unit of ``cam``'s world (its calibration planes' coordinates), as its observations record
    it; "world units" when they record none (or the file holds no observations)."""
    obs = getattr(cam, "observations", None)
    return (getattr(obs, "units", None) if obs is not None else None) or "world units"


@dataclass
class PlaneDiagnostics:
    """Residuals of one calibration plane: projection (pixels) and back-projection (world unit)."""

    name: str
    image_points: np.ndarray
    residuals: np.ndarray
    rms: float
    backprojection_rms: float


@dataclass
class TwoPlaneDiagnostics:
    """Everything the report draws of a two-plane model (see :func:`twoplane_diagnostics`)."""

    facts: list
    summary: str
    parameter_rows: list
    mappings: list
    planes: list[PlaneDiagnostics] | None
    grid: np.ndarray
    nonlinearity: np.ndarray
    uncertainty: np.ndarray | None
    uncertainty_title: str
    uncertainty_note: str
    boards: list[np.ndarray]
    centre: np.ndarray
    points: np.ndarray | None
    notes: list[str] = field(default_factory=list)
    unit: str = "world units"
    """The world's length unit (:func:`world_unit`)."""


#: The LM limit of a re-fit of a model whose file does not record its own (the default of calibrate_twoplane).
DEFAULT_MAX_ITERATIONS = 100

#: The bootstrap's standard deviations are withheld when fewer than this fraction of its re-fits succeed: the
#: spread of the draws that happened to pass is not the model's.
MIN_REFIT_FRACTION = 0.5


def refit_twoplane(cam, observations: Observations, *, accept_unconverged: bool = False):
    """Fit the two-plane model again with ``cam``'s settings (its ``max_iterations`` too, where the file records
    it) to other observations of its planes.

    Raises :class:`~planecal.ConvergenceError` on an estimation that does not converge, unless
    ``accept_unconverged`` (then ``TwoPlaneResult.converged`` says so).
    """
    limit = getattr(cam, "max_iterations", None) or DEFAULT_MAX_ITERATIONS
    return calibrate_twoplane(observations, planes=list(cam.planes), order=cam.order, perspectivity=cam.perspectivity,
                              parallel=cam.parallel, margin=cam.margin, max_iterations=limit,
                              accept_unconverged=accept_unconverged)


def _failures(failed: dict[str, list[str]], trials: int) -> str:
    """"3 of the 40 re-fits failed (2 ConvergenceError: ...; 1 DegenerateGeometryError: ...)" or ""."""
    n = sum(len(v) for v in failed.values())
    if not n:
        return ""
    kinds = "; ".join(f"{len(msgs)} {kind}: {msgs[0]}" for kind, msgs in
                      sorted(failed.items(), key=lambda kv: -len(kv[1])))
    return f"{n} of the {trials} re-fits failed ({kinds})"


def _plane_diagnostics(cam) -> list[PlaneDiagnostics]:
    out = []
    for k, v in enumerate(cam.observations.views):
        proj = cam.project_world(v.world_points, extrapolate=True)
        r = proj - v.image_points
        bp = (cam.A if k == 0 else cam.B)(v.image_points) - v.object_points[:, :2]
        out.append(PlaneDiagnostics(v.name, v.image_points, r, float(np.sqrt(np.mean(np.sum(r * r, 1)))),
                                    float(np.sqrt(np.mean(np.sum(bp * bp, 1))))))
    return out


def _outline(v: View) -> np.ndarray:
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = v.object_points[ConvexHull(v.object_points[:, :2]).vertices]
    except (QhullError, ValueError):
        hull = v.object_points
    return v.world_from_board.apply(hull)


def twoplane_diagnostics(cam, *, distance: float | None = None, trials: int = 40, seed: int = 0,
                         grid: tuple[int, int] = (32, 24)) -> TwoPlaneDiagnostics:
    """Residuals, departure from a projective map, bootstrap uncertainties and geometry of ``cam``.

    ``distance``: of the uncertainty map's points from the perspective centre (world unit; default the mean
    distance of the two planes' points). ``trials``: bootstrap re-fits (0: none).
    """
    size = cam.image_size
    unit = world_unit(cam)
    notes: list[str] = []
    kind = "parallel planes (C1p-C5p)" if cam.parallel else "planes in ordinary position (C1-C5)"
    facts = [["model", f"order {cam.order}, {'with' if cam.perspectivity else 'without'} the perspectivity"],
             ["image", f"{size[0]} x {size[1]} px"], ["calibration planes", f"1 = {cam.planes[0]}, 2 = "
                                                                          f"{cam.planes[1]} ({kind})"],
             [f"perspective centre (world, {unit})", ", ".join(f"{x:.6g}" for x in cam.centre)],
             ["valid-region margin", f"{cam.margin:g} px"]]
    planes = None
    pts = None
    summary = ""
    if cam.observations is not None and len(cam.observations) == 2:
        planes = _plane_diagnostics(cam)
        pts = np.concatenate([p.image_points for p in planes])
        for p in planes:
            facts.append([f"plane {p.name}", f"projection RMS {p.rms:.4f} px, back-projection RMS "
                                             f"{p.backprojection_rms:.4g} {unit}, {len(p.image_points)} points"])
    else:
        notes.append("the model file holds no observations of its calibration planes (written by an older planecal)")
    g = image_grid(size, grid)
    q = g.reshape(-1, 2)
    inside = cam.in_region(q)
    # departure of the projection from the homography that best fits it over the region
    X2 = cam.B(q[inside])
    non = np.full(q.shape, np.nan)
    if inside.sum() >= 8:
        H = homography_dlt(X2, cam.Bbar(X2))
        non[inside] = cam.Bbar(X2) - apply_homography(H, X2)
    # bootstrap
    centre = cam.centre
    rows = []
    unc = None
    if distance is None and cam.observations is not None:
        distance = float(np.mean([np.linalg.norm(v.world_points - centre, axis=1).mean()
                                  for v in cam.observations.views]))
    title = "projection uncertainty"
    note = ""
    if planes is not None and trials >= 2:
        sigma = float(np.sqrt(np.mean(np.concatenate([p.residuals for p in planes]) ** 2)))
        o, dirs, ok = cam.rays(q)
        P = centre + distance * dirs
        rng = np.random.default_rng(seed)
        cs, qs = [], []
        failed: dict[str, list[str]] = {}
        for _ in range(trials):
            views = []
            for v, p in zip(cam.observations.views, planes):
                fitted = v.image_points + p.residuals
                views.append(View(v.name, v.object_points, fitted + rng.normal(0.0, sigma, fitted.shape), v.ids,
                                  v.world_from_board))
            try:
                fit = refit_twoplane(cam, Observations(size, views))
            except PlanecalError as exc:
                failed.setdefault(type(exc).__name__, []).append(exc.message)
                continue
            cs.append(fit.camera.centre)
            qs.append(fit.camera.project_world(np.where(ok[:, None], P, 0.0), extrapolate=True))
        lost = _failures(failed, trials)
        if lost:
            notes.append(f"bootstrap: {lost}")
        if len(cs) < max(2, MIN_REFIT_FRACTION * trials):
            why = (f"only {len(cs)} of the {trials} re-fits of the bootstrap succeeded"
                   + (f" ({lost})" if lost else ""))
            rows += [[f"centre {a} (world)", f"{v:.6g}", f"{unit} (no sigma: {why.split(' (')[0]})"]
                     for a, v in zip("XYZ", centre)]
            note = (f"no projection uncertainty: {why}; the spread of the draws that happened to pass would not be "
                    "the model's")
        if len(cs) >= max(2, MIN_REFIT_FRACTION * trials):
            cs = np.array(cs)
            qs = np.array(qs)
            sd_c = cs.std(0, ddof=1)
            rows += [[f"centre {a} (world)", format_value(v, s), unit] for a, v, s in zip("XYZ", centre, sd_c)]
            dev = qs - qs.mean(0)
            cov = np.einsum("tni,tnj->nij", dev, dev) / (len(qs) - 1)
            sd = rms_stdev(cov)
            sd[~ok] = np.nan
            unc = sd.reshape(g.shape[:-1])
            title = f"at {distance:.4g} {unit} from the centre ({len(qs)} re-fits)"
            note = (f"Standard deviation of the projection of the world point seen at each pixel at {distance:.4g} "
                    f"{unit} from the perspective centre, from {len(qs)} re-fits of the model to its calibration "
                    f"planes re-noised with {sigma:.3g} px per coordinate (the RMS of the u and v projection "
                    "residuals of both planes, drawn independently for u and v; the per-plane RMS above is of the "
                    "residual length, sqrt(2) times more for round noise); NaN "
                    "outside the calibrated region. The implicit model has no covariance to propagate, hence the "
                    "bootstrap." + (f" {lost[0].upper()}{lost[1:]}." if lost else ""))
    if unc is None and not rows:
        rows += [[f"centre {a} (world)", f"{v:.6g}", f"{unit} (no sigma: no observations saved)"]
                 for a, v in zip("XYZ", centre)]
        note = ("no projection uncertainty: the implicit model's uncertainty comes from re-fitting its saved "
                "calibration planes, which this file does not hold")
    mappings = []
    for name, m in (("A (image -> plane 1)", cam.A), ("B (image -> plane 2)", cam.B),
                    ("Bbar (plane 2 -> image)", cam.Bbar)):
        mappings.append((name, [[n, *(f"{c:.6g}" for c in m.coef[:, i])]
                                for i, n in enumerate(monomial_names(m.order, "s_u", "s_v"))]))
    if cam.Abar is not None:
        m = cam.Abar
        mappings.append(("Abar (plane 1 -> image)", [[n, *(f"{c:.6g}" for c in m.coef[:, i])]
                                                    for i, n in enumerate(monomial_names(m.order, "s_u", "s_v"))]))
    boards = [_outline(v) for v in cam.observations.views] if cam.observations is not None else [centre[None]]
    return TwoPlaneDiagnostics(facts, summary, rows, mappings, planes, g, non.reshape(g.shape), unc, title, note,
                               boards, centre, pts, notes, unit)
