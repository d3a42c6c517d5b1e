"""Calibration of the implicit two-plane model from two planes at known relative positions.

Wei & Ma 1994 §II-III (seed ``002``), docs/methods/twoplane.md §1-§6.

Without the perspectivity (TP1, TP2 in the paper's §V): four independent mappings, each fitted
by :func:`~planecal.solvers.twoplane.mapping.fit_rational_map` (normalised linear 1st-order start,
LM on the destination residual): ``A`` (image -> plane 1, mm), ``B`` (image -> plane 2), ``Abar``
and ``Bbar`` (plane -> image, pixels). The centre is the least-squares intersection of the lines
of sight of a pixel grid over the calibrated region (§2.6).

With the perspectivity (TP1pers, TP2pers): ``B = C A`` (eq. 30) with ``C = reshape(N gamma)`` on
the null space of the coordinate-free constraints (§3.4); ``(A, gamma)`` minimise (§3.5)::

    E = sum_pi1 |(X1, Y1) - pi(A uhat)|^2 + sum_pi2 |(X2, Y2) - pi(C A uhat)|^2      (mm^2)

by LM with analytic Jacobians (both blocks of unit norm), started from the 1st-order ``A`` of the
plane-1 points and the homography ``C0`` between the plane-1 images of the plane-2 points and
their plane-2 coordinates, projected on the constraint space. The centre follows by Lemma 3
(eq. 37; by the ray intersection when ``k1`` or ``k2`` is near 0), and a single ``Bbar`` is fitted
to the plane-2 points and the plane-1 points mapped by ``C`` (eqs. 38, 39, §3.7). With order 1,
Lemma 4 gives the camera matrix and ``K, R, t`` in closed form (§4).

Preconditions: two views whose ``world_from_board`` is known (board points on ``Z = 0``), with at
least 4/9/15 non-collinear points per plane and mapping for order 1/2/3 (with the
perspectivity: 4 per plane and 6/10/16 in all), neither plane through the camera centre.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from itertools import combinations

import numpy as np

from ..._errors import ConvergenceError, DegenerateGeometryError, InputError
from ..._perf import single_threaded_blas
from ..._util import check_bool, check_int
from ...geometry.normalise import apply_similarity, similarity_normaliser
from ...geometry.pose import Pose
from ...models.camera import Camera, PosedCamera
from ...observations import Observations, View
from ..results import own_copy
from .camera import TwoPlaneCamera
from .mapping import (
    ORDERS,
    POLE_GRID,
    RationalMap,
    ValidRegion,
    _dehom_jac,
    _first_order_normalised,
    check_no_pole,
    embed_first_order,
    finish_map,
    fit_rational_map,
    map_residuals,
    min_points,
    monomials,
    n_monomials,
    pole_barrier,
    run_sphere_lm,
)
from .perspectivity import (
    PARALLEL_TOL,
    CameraMatrix,
    PerspectivityCheck,
    camera_matrix_lemma4,
    constraint_matrix,
    constraint_residuals,
    ls_centre,
    perspective_centre,
    perspectivity_basis,
    planes_parallel,
)

__all__ = ["calibrate_twoplane", "TwoPlaneResult", "PhysicalParameters", "saved_result", "select_planes"]

_ORD = {1: "1st", 2: "2nd", 3: "3rd"}


@dataclass
class PhysicalParameters:
    """Lemma 4: physical parameters from the 1st-order model with the perspectivity (docs/methods/twoplane.md §6).

    Attributes
    ----------
    K
        (3, 3) intrinsics (pixels), ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]``.
    cam_from_world
        Camera pose, ``X_cam = R X_world + t`` (mm; world = frame of ``world_from_board``).
    P
        (3, 4) camera matrix ``K [R | t]`` in world coordinates.
    P_plane1
        (3, 4) the same in ``O1`` coordinates (the matrix of Lemma 4).
    """

    K: np.ndarray
    cam_from_world: Pose
    P: np.ndarray
    P_plane1: np.ndarray

    def posed_camera(self, image_size: tuple[int, int]) -> PosedCamera:
        """The pinhole :class:`~planecal.models.PosedCamera` with these parameters."""
        K = self.K
        cam = Camera("pinhole", np.array([K[0, 0], K[1, 1], K[0, 2], K[1, 2], K[0, 1]]), image_size)
        return PosedCamera(cam, self.cam_from_world)


@dataclass
class TwoPlaneResult:
    """Result of :func:`calibrate_twoplane`.

    Attributes
    ----------
    camera
        The calibrated :class:`TwoPlaneCamera`.
    planes
        Names of the calibration views (plane 1 = frame ``O1``, plane 2).
    backprojection_rms_mm, backprojection_max_mm
        Per plane, RMS and maximum of ``|A(u) - (X1, Y1)|`` / ``|B(u) - (X2, Y2)|`` (mm).
    projection_rms_px, projection_max_px
        Per plane, RMS and maximum image residual of the projection mappings (pixels): plane 1
        by ``Abar`` (or ``Bbar`` of ``C x``, eq. 38, with the perspectivity), plane 2 by ``Bbar``.
    constraints
        Perspectivity diagnostics of ``C`` (with the perspectivity: of the fitted C, 0 up to
        rounding; without: of the homography best relating the two back-projections).
    centre
        (3,) perspective centre, world frame (mm).
    centre_method
        ``"lemma3"`` (eq. 37) or ``"rays"`` (least-squares intersection of lines of sight).
    physical
        Lemma 4 parameters when ``order == 1`` and the perspectivity is used, else None.
    iterations
        LM linearisations per estimated block (``"A,C"``, ``"A"``, ``"B"``, ``"Abar"``, ``"Bbar"``).
    converged
        True if every LM run met a convergence test.
    warnings
        Findings about the data (:func:`redundancy_warnings`: too few points for the mappings' unknowns;
        :func:`centre_lever_warnings`: planes too close together for the working distance).
    """

    camera: TwoPlaneCamera
    planes: tuple[str, str]
    backprojection_rms_mm: tuple[float, float]
    backprojection_max_mm: tuple[float, float]
    projection_rms_px: tuple[float, float]
    projection_max_px: tuple[float, float]
    constraints: PerspectivityCheck
    centre: np.ndarray
    centre_method: str
    physical: PhysicalParameters | None = None
    iterations: dict[str, int] = field(default_factory=dict)
    converged: bool = True
    warnings: list[str] = field(default_factory=list)

    def __repr__(self) -> str:
        """A one-line summary (the generated repr printed both mappings, the regions and the observations)."""
        c = self.camera
        bp = "/".join(f"{x:.3g}" for x in self.backprojection_rms_mm)
        pr = "/".join(f"{x:.3g}" for x in self.projection_rms_px)
        state = "converged" if self.converged else "not converged"
        extra = f", {len(self.warnings)} warning{'s' if len(self.warnings) != 1 else ''}" if self.warnings else ""
        return (f"TwoPlaneResult(order {c.order}{', perspectivity' if c.perspectivity else ''}, planes "
                f"{self.planes[0]}/{self.planes[1]}, back-projection RMS {bp} mm, projection RMS {pr} px, "
                f"{state}{extra})")


#: A warning when the perspective centre's expected error (:func:`centre_lever_warnings`) exceeds this
#: fraction of the working distance (docs/methods/twoplane.md §4, "Planes close together").
CENTRE_REL_ERROR = 0.01


def centre_lever_warnings(centre1: np.ndarray, p1_from_p2: Pose, X1: np.ndarray, X2: np.ndarray,
                          backprojection_rms: tuple[float, float], order: int, names: tuple[str, str],
                          unit: str | None = None) -> list[str]:
    """A warning when the calibration planes are too close together for the working distance (lengths
    in the plane coordinates' ``unit``, "world units" when unknown).

    The lines of sight join the two back-projections; the perspective centre lies ``D`` (its distance from
    plane 1) beyond them, ``D/d`` times their separation ``d`` (the mean distance of plane 2's points from
    plane 1). A fitted mapping of ``p = 3 m - 1`` parameters from ``n`` points with a back-projection RMS of
    ``r`` (mm, both coordinates) is itself off by about ``r sqrt(p/(2n))`` per coordinate, so the centre
    moves by about ``e_lat = (D/d) sqrt(sum_i r_i^2 p/(2 n_i))`` across the lines of sight and
    ``e_lat D/w`` along them (``w`` the extent of the plane-1 points: the bundle of lines converges with a
    half-angle of about ``w/(2D)``). Warns when ``sqrt(2 e_lat^2 + (e_lat D/w)^2)`` exceeds
    :data:`CENTRE_REL_ERROR` of ``D``. Against 8 draws each (one camera 740 mm away, 0.1 px, 240 x 200 mm
    grid), the estimate was within a factor 2.5 of the actual error from 0.5 to 150 mm apart.
    """
    D = float(abs(centre1[2]))
    P2 = p1_from_p2.apply(np.column_stack([X2, np.zeros(len(X2))]))
    d = float(np.mean(np.abs(P2[:, 2])))
    w = float(np.max(np.ptp(X1, axis=0)))
    if not (np.isfinite(D) and D > 0 and d > 0 and w > 0):
        return []
    p = 3 * n_monomials(order) - 1
    r1, r2 = backprojection_rms
    e_lat = (D / d) * np.sqrt((r1 * r1 / len(X1) + r2 * r2 / len(X2)) * p / 2.0)
    e_depth = e_lat * D / w
    err = float(np.sqrt(2.0 * e_lat * e_lat + e_depth * e_depth))
    if not err > CENTRE_REL_ERROR * D:
        return []
    u = unit or "world units"
    return [f"the calibration planes {names[0]!r} and {names[1]!r} are {d:.3g} {u} apart at a working distance of "
            f"{D:.4g} {u}: the lines of sight are extrapolated {D / d:.3g} times their separation, so the "
            f"back-projection error ({r1:.3g}, {r2:.3g} {u} RMS) moves the perspective centre by about {err:.3g} "
            f"{u} ({err / D:.1%} of the distance), and the rays and measurements away from the planes as much; use "
            "calibration planes farther apart (the paper's best pair is 35 cm apart), or a lower order"]


#: A warning when a mapping fit leaves fewer than this share of its unknowns as redundancy (coordinates
#: beyond the unknowns; :func:`redundancy_warnings`, docs/methods/twoplane.md, "Few points").
MIN_REDUNDANCY_SHARE = 0.5


def redundancy_warnings(n1: int, n2: int, order: int, perspectivity: bool, names: tuple[str, str],
                        backprojection_rms: tuple[float, float], unit: str | None = None) -> list[str]:
    """A warning for each mapping fit whose redundancy ``R`` (its point coordinates beyond its ``u``
    unknowns) is below :data:`MIN_REDUNDANCY_SHARE` of ``u``: with the perspectivity one joint fit of
    ``2 (n1 + n2)`` coordinates and ``3 m - 1 + 3`` unknowns, without it one per plane of ``2 n_i`` and
    ``3 m - 1`` (m monomials of the order).

    A least-squares fit of ``u`` unknowns to ``N`` coordinates of noise sigma leaves residuals of RMS
    ``r = sigma sqrt(R/N)`` and is itself off by about ``sigma sqrt(u/N) = r sqrt(u/R)`` at its points: at
    ``R = 0`` the fit is exact and its residuals say nothing. Measured (TP2pers, the Wei & Ma replica,
    0.05 px; the back-projection error over all points of the calibration plane, median of 6 draws,
    against ``r sqrt(u/R)``): 0.026 / 0.024 mm at 16 points (R = 12), 0.039 / 0.027 at 14 (R = 8), 0.063 /
    0.028 at 12 (R = 4), 0.59 / 0.019 at 11 (R = 2), 0.44 mm at 10 (R = 0), where all 349 points give
    0.009: below ``R = u/2`` the error grows faster than the residuals can show, and the 3-D measurements
    of the E3 experiment are 4.3 (12 points) to 50 (10 points) times those with all points.
    """
    p = 3 * n_monomials(order) - 1
    r1, r2 = backprojection_rms
    u_ = unit or "world units"
    if perspectivity:
        rms = float(np.sqrt((r1 * r1 * n1 + r2 * r2 * n2) / max(n1 + n2, 1)))
        fits = [(f"the back-projections to the planes {names[0]!r} and {names[1]!r} (with the perspectivity)",
                 n1 + n2, p + 3, rms, "points on the two planes")]
    else:
        fits = [(f"the back-projection to plane {nm!r}", n, p, r, f"points on plane {nm!r}")
                for nm, n, r in ((names[0], n1, r1), (names[1], n2, r2))]
    out = []
    for what, n, u, rms, where in fits:
        red = 2 * n - u
        if red >= MIN_REDUNDANCY_SHARE * u:
            continue
        need = int(np.ceil((1.0 + MIN_REDUNDANCY_SHARE) * u / 2.0))
        if red <= 0:
            state = (f"{n} points give {2 * n} coordinates for its {u} unknowns: the fit is exact, so its residuals "
                     f"({rms:.3g} {u_} RMS) say nothing about its error")
        else:
            state = (f"{n} points give {2 * n} coordinates for its {u} unknowns, {red} beyond them: its residuals "
                     f"({rms:.3g} {u_} RMS) understate its error, which is about {rms * np.sqrt(u / red):.3g} {u_} "
                     "at the points themselves")
        out.append(f"{what}: {state}; between and away from the points the error grows faster than any residual "
                   "shows (on the Wei & Ma replica the 3-D errors of TP2pers, 20 unknowns, were 1.8, 4.3 and 50 times "
                   "those with all points at 8, 4 and 0 coordinates beyond them); use at least "
                   f"{need} {where} (1.5 coordinates per unknown){', or a lower order' if order > 1 else ''}")
    return out


# ----------------------------------------------------------------------------- input checks
def _plane_separation(a: View, b: View) -> float:
    na, nb = a.world_from_board.R[:, 2], b.world_from_board.R[:, 2]
    n = na + (nb if na @ nb >= 0 else -nb)
    n /= np.linalg.norm(n)
    return abs(n @ (b.world_points.mean(0) - a.world_points.mean(0)))


def select_planes(observations: Observations, planes: Sequence[str] | None = None) -> tuple[View, View]:
    """The two calibration views: by name, or the pair farthest apart along the common normal.

    Raises
    ------
    InputError
        Unknown names, fewer than two views, or views without ``world_from_board``.
    """
    if not isinstance(observations, Observations):
        raise InputError(
            f"calibrate_twoplane needs the Observations of one camera, got {type(observations).__name__}",
            hint="calibrate each camera of a rig separately",
        )
    views = {v.name: v for v in observations.views}
    if planes is not None:
        if isinstance(planes, str):  # (list("Dis36") named five one-letter views)
            raise InputError(f"planes must be two view names, got the string {planes!r}",
                             hint=f"e.g. planes=({planes!r}, 'Dis71'): plane 1 first")
        planes = list(planes)
        if len(planes) != 2 or planes[0] == planes[1]:
            raise InputError(f"planes must name two different views, got {planes!r}")
        missing = [p for p in planes if p not in views]
        if missing:
            raise InputError(
                f"no view named {', '.join(map(repr, missing))}; the views are {', '.join(views)}",
            )
        chosen = [views[p] for p in planes]
    else:
        if len(observations.views) < 2:
            raise InputError(
                f"the two-plane model needs two views of planes at known positions, got {len(observations.views)}"
            )
        chosen = list(observations.views)
    unknown = [v.name for v in chosen if v.world_from_board is None]
    if unknown:
        raise InputError(
            f"views without known plane transforms (world_from_board): {', '.join(unknown)}",
            hint="the two-plane model needs planes at known relative positions (e.g. a z-raiser): "
            "give world_from_board for the calibration views, or pick two that have it with planes=(a, b)",
        )
    if planes is not None:
        return chosen[0], chosen[1]
    if len(chosen) == 2:
        return chosen[0], chosen[1]
    best = max(combinations(range(len(chosen)), 2), key=lambda ij: _plane_separation(chosen[ij[0]], chosen[ij[1]]))
    return chosen[best[0]], chosen[best[1]]


def _check_spread(points: np.ndarray, what: str) -> bool:
    """True if the 2-D points span two directions."""
    c = points - points.mean(0)
    sv = np.linalg.svd(c, compute_uv=False)
    return bool(sv[0] > 0 and sv[1] > 1e-8 * sv[0])


def _plane_data(view: View, order: int, perspectivity: bool) -> tuple[np.ndarray, np.ndarray]:
    obj, img = view.object_points, view.image_points
    ext = max(float(np.max(np.abs(obj[:, :2]), initial=0.0)), 1.0)
    if np.max(np.abs(obj[:, 2]), initial=0.0) > 1e-9 * ext:
        raise InputError(
            f"view {view.name!r}: the board points must lie on the board plane Z = 0 "
            f"(max |Z| = {np.max(np.abs(obj[:, 2])):.3g})",
            hint="the two-plane model calibrates from planar targets; express each plane in its own frame",
        )
    need = 4 if perspectivity else min_points(order)
    if len(img) < need:
        raise InputError(
            f"view {view.name!r}: {len(img)} points are too few for an order-{order} mapping "
            f"(needs at least {need} per plane{'' if not perspectivity else ' with the perspectivity'})",
            hint="use more calibration points or a lower order",
        )
    xy = obj[:, :2]
    if not _check_spread(xy, view.name):
        raise DegenerateGeometryError(
            f"view {view.name!r}: the calibration points are collinear",
            hint="use points that span two directions on each plane",
        )
    if not _check_spread(img, view.name):
        raise DegenerateGeometryError(
            f"view {view.name!r}: the image points are collinear although the plane points are not: "
            "the camera centre lies on (or very near) this calibration plane, or the points cover one "
            "image line only",
            hint="use calibration planes that do not pass through the camera",
        )
    return img, xy


# ----------------------------------------------------------------------------- constrained fit
def constrained_residuals(A, g, N, M1, d1, M2, d2, jac: bool):
    """Residuals of E (docs/methods/twoplane.md §3) in normalised coordinates and their Jacobians.

    Parameters
    ----------
    A
        (3, m) back-projection to normalised plane-1 coordinates.
    g
        (4,) ``gamma``; ``vec(C_n) = N gamma`` (row-major), ``C_n`` maps normalised plane-1 to
        normalised plane-2 coordinates.
    N
        (9, 4) null-space basis of the perspectivity constraints.
    M1, M2
        (N1, m), (N2, m) image monomials of the plane-1 and plane-2 points.
    d1, d2
        (N1, 2), (N2, 2) normalised plane coordinates.

    Returns
    -------
    r
        (2 N1 + 2 N2,) ``[pi(A M1) - d1, pi(C_n A M2) - d2]`` (interleaved x, y per point).
    [J_A, J_gamma]
        (R, 3m) and (R, 4) Jacobians (None unless ``jac``).
    """
    Cn = (N @ g).reshape(3, 3)
    r1, J1 = map_residuals(A, M1, d1, jac)
    zz = M2 @ A.T  # (N2, 3) homogeneous normalised pi1 points
    p, Jd = _dehom_jac(zz @ Cn.T)
    r = np.concatenate([r1, (p - d2).ravel()])
    if not jac:
        return r, None
    JdC = Jd @ Cn  # (N2, 2, 3): d p / d (A M)
    J2a = (JdC[:, :, :, None] * M2[:, None, None, :]).reshape(2 * len(M2), -1)
    dy_dg = np.einsum("kij,nj->nik", N.T.reshape(4, 3, 3), zz)  # (N2, 3, 4)
    J2g = np.matmul(Jd, dy_dg).reshape(2 * len(M2), 4)
    return r, [np.vstack([J1, J2a]), np.vstack([np.zeros((len(r1), 4)), J2g])]


@dataclass
class _Constrained:
    A: RationalMap
    B: RationalMap
    C: np.ndarray
    iterations: int
    converged: bool
    T1: np.ndarray
    T2: np.ndarray


def _plane_normalisers(X1: np.ndarray, X2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The similarities of the plane-1 and plane-2 points with one common scale (docs/methods/twoplane.md §3)."""
    c1, c2 = X1.mean(0), X2.mean(0)
    md = np.mean(np.concatenate([np.hypot(*(X1 - c1).T), np.hypot(*(X2 - c2).T)]))
    sc = np.sqrt(2.0) / md
    return similarity_normaliser(X1, scale=sc), similarity_normaliser(X2, scale=sc)


def _fit_constrained(u1, X1, u2, X2, p1_from_p2: Pose, order: int, parallel: bool, max_iterations: int):
    """LM on E over (A, gamma) (docs/methods/twoplane.md §3) in normalised coordinates."""
    Ts = similarity_normaliser(np.vstack([u1, u2]))
    c1 = X1.mean(0)
    T1, T2 = _plane_normalisers(X1, X2)
    Phi = constraint_matrix(
        p1_from_p2, parallel=parallel, centre_xy=c1, radius=float(np.max(np.hypot(*(X1 - c1).T)))
    )
    N = perspectivity_basis(Phi, T1, T2)  # vec(C_n) = N gamma
    s1, s2 = apply_similarity(Ts, u1), apply_similarity(Ts, u2)
    d1, d2 = apply_similarity(T1, X1), apply_similarity(T2, X2)
    # initialisation (docs/methods/twoplane.md §3): 1st-order A from pi1, C0 from the pi1 images of the pi2 points
    A1 = _first_order_normalised(s1, d1)
    z = np.column_stack([s2, np.ones(len(s2))]) @ A1.T
    z = z[:, :2] / z[:, 2:]
    C0 = _first_order_normalised(z, d2)
    g0 = N.T @ (C0.ravel() / np.linalg.norm(C0))
    An0 = embed_first_order(A1, order)
    M1, M2 = monomials(s1, order), monomials(s2, order)
    m = M1.shape[1]

    def fun(blocks, jac):
        return constrained_residuals(blocks[0].reshape(3, m), blocks[1], N, M1, d1, M2, d2, jac)

    def denominators(blocks):  # of A and of B = C A, over the region the pole test checks
        a = blocks[0].reshape(3, m)
        return [a[2], (N @ blocks[1]).reshape(3, 3)[2] @ a]

    Mg = monomials(apply_similarity(Ts, ValidRegion.hull(np.vstack([u1, u2])).grid(POLE_GRID)), order)
    (a, g), res = run_sphere_lm(fun, [An0.ravel(), g0], 2 * (len(u1) + len(u2)), max_iterations,
                                pole_barrier(Mg, denominators, [An0.ravel(), g0], order))
    An = a.reshape(3, m)
    Cn = (N @ g).reshape(3, 3)
    allu = np.vstack([u1, u2])
    A = finish_map(order, Ts, np.linalg.inv(T1) @ An, allu)
    B = finish_map(order, Ts, np.linalg.inv(T2) @ Cn @ An, allu)
    C = np.linalg.inv(T2) @ Cn @ T1
    C /= np.linalg.norm(C)
    if np.sum(np.column_stack([X1, np.ones(len(X1))]) @ C[2] > 0) * 2 < len(X1):
        C = -C
    return _Constrained(A, B, C, res.iterations, res.converged, T1, T2)


def _homography(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Metric 3x3 normalised-DLT homography ``dst ~ H src``."""
    Ts, Td = similarity_normaliser(src), similarity_normaliser(dst)
    Hn = _first_order_normalised(apply_similarity(Ts, src), apply_similarity(Td, dst))
    H = np.linalg.inv(Td) @ Hn @ Ts
    return H / np.linalg.norm(H)


def _stats(res: np.ndarray) -> tuple[float, float]:
    e = np.hypot(res[:, 0], res[:, 1])
    return float(np.sqrt(np.mean(e * e))), float(np.max(e))


# ----------------------------------------------------------------------------- entry point
@single_threaded_blas
def calibrate_twoplane(
    observations: Observations,
    *,
    planes: Sequence[str] | None = None,
    order: int = 2,
    perspectivity: bool = True,
    parallel: bool | None = None,
    margin: float = 0.0,
    max_iterations: int = 100,
    accept_unconverged: bool = False,
) -> TwoPlaneResult:
    """Calibrate the implicit two-plane camera model (Wei & Ma 1994; docs/methods/twoplane.md).

    Parameters
    ----------
    observations
        One camera's views; the two calibration views need ``world_from_board`` (board points
        on ``Z = 0``, mm). ``O1`` is the board frame of the first calibration plane, ``O2`` of the
        second; ``Rbar, tbar`` (eq. 16) is ``world_from_board1^-1 @ world_from_board2``.
    planes
        Names of the two calibration views (plane 1 first). Default: the two views whose
        planes are farthest apart along their common normal (in view order), or the only two.
    order
        Mapping order n: 1, 2 or 3 (the paper's TP1, TP2; 3 is exact for the distortion model
        of docs/conventions.md §5.2).
    perspectivity
        Impose the pinhole constraint (TP1pers / TP2pers, §3).
    parallel
        Whether the planes are parallel (C1p-C5p) or in ordinary position (C1-C5); default:
        decided from the transforms (``|rbar_13|, |rbar_23| < 1e-6``). A value that contradicts
        the transforms is an error.
    margin
        Pixels by which the calibrated image region is grown when the camera tests validity
        (:attr:`TwoPlaneCamera.margin`; 0 = no extrapolation).
    max_iterations
        LM iteration limit per estimation.
    accept_unconverged
        Return a result whose estimations did not all converge (``TwoPlaneResult.converged``
        False) instead of raising :class:`ConvergenceError`.

    Returns
    -------
    TwoPlaneResult
        The :class:`TwoPlaneCamera` (rays and projections in the world frame of
        ``world_from_board``) and residuals, constraint diagnostics, the centre, Lemma 4.

    Raises
    ------
    InputError
        Views without known plane transforms, too few points, non-planar board points,
        ``parallel`` contradicting the transforms.
    DegenerateGeometryError
        Collinear points, coincident planes, the centre on a calibration plane, or a mapping
        with a pole inside the calibrated region.
    ConvergenceError
        A Levenberg-Marquardt estimation did not converge (unless ``accept_unconverged``).
    """
    perspectivity, accept_unconverged = _check_arguments(order, perspectivity, parallel, max_iterations,
                                                         accept_unconverged)
    v1, v2 = select_planes(observations, planes)
    u1, X1 = _plane_data(v1, order, perspectivity)
    u2, X2 = _plane_data(v2, order, perspectivity)
    p1_from_p2 = v1.world_from_board.inverse() @ v2.world_from_board
    is_par = _check_plane_pair(v1, v2, p1_from_p2, u1, X1, u2, X2, parallel, order, perspectivity)
    if perspectivity:
        m = _fit_with_perspectivity(v1, v2, u1, X1, u2, X2, p1_from_p2, order, is_par, max_iterations)
    else:
        m = _fit_free(v1, v2, u1, X1, u2, X2, p1_from_p2, order, is_par, max_iterations)
    _check_centre_off_planes(m.centre1, p1_from_p2, X1, v1, v2)
    if m.unconverged and not accept_unconverged:
        raise ConvergenceError(
            f"the two-plane calibration did not converge: the Levenberg-Marquardt estimation of "
            f"{', '.join(m.unconverged)} stopped without converging (iterations: "
            + ", ".join(f"{k} {v}" for k, v in m.iters.items()) + f"; max_iterations={max_iterations})",
            hint="raise max_iterations, or check the plane transforms and the point correspondences",
        )
    camera = TwoPlaneCamera(
        image_size=observations.image_size,
        order=order,
        perspectivity=perspectivity,
        parallel=is_par,
        world_from_plane1=v1.world_from_board,
        plane1_from_plane2=p1_from_p2,
        A=m.A,
        B=m.B,
        Bbar=m.Bbar,
        centre_plane1=m.centre1,
        region=m.region,
        projection_region=m.proj_region,
        Abar=m.Abar,
        C=m.C,
        planes=(v1.name, v2.name),
        margin=margin,
        observations=own_copy(replace(observations, views=[v1, v2])),  # (skipped images kept; not the caller's)
        max_iterations=max_iterations,
        iterations=dict(m.iters),
        converged=not m.unconverged,
    )
    return _result(camera, u1, X1, u2, X2, m.proj_res, m.cons, m.method, observations.units)


def _result(camera: TwoPlaneCamera, u1, X1, u2, X2, proj_res, cons: PerspectivityCheck, method: str,
            units: str | None) -> TwoPlaneResult:
    """The :class:`TwoPlaneResult` of ``camera``: its residuals, Lemma 4 and the warnings."""
    order, p1_from_p2, names = camera.order, camera.plane1_from_plane2, camera.planes
    physical = (_physical_parameters(camera.A, camera.centre_plane1, camera.world_from_plane1)
                if order == 1 and camera.perspectivity else None)
    bp = (_stats(camera.A(u1) - X1), _stats(camera.B(u2) - X2))
    warnings = redundancy_warnings(len(X1), len(X2), order, camera.perspectivity, names, (bp[0][0], bp[1][0]), units)
    warnings += centre_lever_warnings(camera.centre_plane1, p1_from_p2, X1, X2, (bp[0][0], bp[1][0]), order, names,
                                      units)
    pr = (_stats(proj_res[0]), _stats(proj_res[1]))
    return TwoPlaneResult(
        camera=camera,
        planes=names,
        backprojection_rms_mm=(bp[0][0], bp[1][0]),
        backprojection_max_mm=(bp[0][1], bp[1][1]),
        projection_rms_px=(pr[0][0], pr[1][0]),
        projection_max_px=(pr[0][1], pr[1][1]),
        constraints=cons,
        centre=camera.centre,
        centre_method=method,
        physical=physical,
        iterations=dict(camera.iterations or {}),
        converged=camera.converged is not False,
        warnings=warnings,
    )


def saved_result(camera: TwoPlaneCamera) -> TwoPlaneResult:
    """The :class:`TwoPlaneResult` of a saved model: its residuals, constraints and centre computed from the
    mappings, ``C`` and centre the file holds, on the calibration views it holds (no fit; ``planecal show``).

    ``iterations`` are those the file records (empty for a file written before they were); ``converged`` is
    False only if the file records that an estimation did not converge.

    Raises
    ------
    InputError
        The model holds no observations of its two calibration planes.
    """
    obs = camera.observations
    if obs is None or len(obs.views) != 2:
        raise InputError("the two-plane model holds no observations of its calibration planes: no residuals",
                         hint="calibrate again with this planecal (the file saves the two calibration views)")
    (u1, X1), (u2, X2) = ((v.image_points, v.object_points[:, :2]) for v in obs.views)
    p1_from_p2, is_par = camera.plane1_from_plane2, camera.parallel
    if camera.perspectivity:
        T1, T2 = _plane_normalisers(X1, X2)
        cons = constraint_residuals(camera.C, p1_from_p2, parallel=is_par, scale=float(np.max(np.abs(X1))),
                                    T1=T1, T2=T2)
        own, method = perspective_centre(camera.C, p1_from_p2, region_xy=X1)
    else:
        grid = camera.region.grid(30)
        P1 = np.column_stack([camera.A(grid), np.zeros(len(grid))])
        P2 = p1_from_p2.apply(np.column_stack([camera.B(grid), np.zeros(len(grid))]))
        cons = constraint_residuals(_homography(P1[:, :2], camera.B(grid)), p1_from_p2, parallel=is_par,
                                    scale=float(np.max(np.abs(X1))))
        own, method = ls_centre(P1, P2 - P1), "rays"
    proj_res = (camera.project_plane(X1, 1) - u1, camera.project_plane(X2, 2) - u2)
    res = _result(camera, u1, X1, u2, X2, proj_res, cons, method, obs.units)
    off = float(np.linalg.norm(own - camera.centre_plane1))
    if not off <= 1e-6 * max(float(np.linalg.norm(camera.centre_plane1 - np.append(X1.mean(0), 0.0))), 1e-300):
        u = obs.units or "world units"
        res.warnings.insert(0, f"the perspective centre the file holds is {off:.4g} {u} from the one its mappings "
                            f"give ({', '.join(f'{x:.6g}' for x in camera.world_from_plane1.apply(own))} {u}, world): "
                            "the file was edited or damaged, and projections of 3-D points through its centre "
                            "(project_world, planecal report) are off; calibrate again")
    return res


def _check_arguments(order, perspectivity, parallel, max_iterations, accept_unconverged) -> tuple[bool, bool]:
    """The scalar arguments of :func:`calibrate_twoplane` checked; ``perspectivity``, ``accept_unconverged``."""
    if order not in ORDERS:
        raise InputError(f"order must be 1, 2 or 3, got {order!r}", hint="the paper uses 1 (TP1) and 2 (TP2)")
    perspectivity = check_bool(perspectivity, "perspectivity")
    if parallel is not None and not isinstance(parallel, bool | np.bool_):
        raise InputError(f"parallel must be True, False or None, got {parallel!r}")
    check_int(max_iterations, "max_iterations", minimum=1)
    return perspectivity, check_bool(accept_unconverged, "accept_unconverged")


def _check_plane_pair(v1: View, v2: View, p1_from_p2: Pose, u1, X1, u2, X2, parallel: bool | None, order: int,
                      perspectivity: bool) -> bool:
    """Whether the two planes are parallel, checked against ``parallel``; distinct planes; enough points."""
    Rb, tb = p1_from_p2.R, p1_from_p2.t
    is_par = planes_parallel(p1_from_p2)
    angle = np.degrees(np.arccos(np.clip(abs(Rb[2, 2]), -1.0, 1.0)))
    names = f"{v1.name!r} and {v2.name!r}"
    if parallel is False and is_par:
        raise InputError(
            f"the calibration planes {names} are parallel (angle {angle:.2g} deg) but parallel=False was given",
            hint="pass parallel=True (constraints C1p-C5p) or leave it to be decided from the transforms",
        )
    if parallel is True and not is_par:
        raise InputError(
            f"the calibration planes {names} are not parallel (angle {angle:.3g} deg, |rbar_13|, |rbar_23| "
            f">= {PARALLEL_TOL:g}) but parallel=True was given",
            hint="pass parallel=False (constraints C1-C5) or leave it to be decided from the transforms",
        )
    extent = max(np.ptp(X1, axis=0).max(), np.ptp(X2, axis=0).max())
    if is_par and abs(Rb[:, 2] @ tb) <= 1e-9 * max(extent, np.linalg.norm(tb)):
        raise DegenerateGeometryError(
            f"the calibration planes {names} coincide (separation {abs(Rb[:, 2] @ tb):.3g} plane units)",
            hint="use two calibration planes at different positions (the paper's best pair is 35 cm apart)",
        )
    if perspectivity:
        m = n_monomials(order)
        need = (3 * m + 3) // 2
        if len(u1) + len(u2) < need:
            raise InputError(
                f"{len(u1) + len(u2)} points on the planes {names} are too few for the order-{order} model "
                f"with the perspectivity ({3 * m - 1} + 3 unknowns: needs at least {need})",
                hint="use more calibration points or a lower order",
            )
    return is_par


@dataclass
class _Mappings:
    """The fitted mappings of :func:`calibrate_twoplane`, their regions, centre and diagnostics."""

    A: RationalMap
    B: RationalMap
    Abar: RationalMap | None
    Bbar: RationalMap
    C: np.ndarray | None
    region: ValidRegion
    proj_region: ValidRegion
    centre1: np.ndarray
    method: str
    cons: PerspectivityCheck
    proj_res: tuple[np.ndarray, np.ndarray]
    iters: dict[str, int]
    unconverged: list[str]


def _fit_with_perspectivity(v1, v2, u1, X1, u2, X2, p1_from_p2, order, is_par, max_iterations) -> _Mappings:
    """A and C = B A^-1 under the perspectivity constraints, the centre by Lemma 3, one projection Bbar."""
    iters: dict[str, int] = {}
    unconverged: list[str] = []
    ordname = _ORD[order]
    fit = _fit_constrained(u1, X1, u2, X2, p1_from_p2, order, is_par, max_iterations)
    iters["A,C"] = fit.iterations
    if not fit.converged:
        unconverged.append("A,C")
    A, B, C = fit.A, fit.B, fit.C
    region = ValidRegion.hull(np.vstack([u1, u2]))
    check_no_pole(A, region, f"the {ordname}-order back-projection to plane {v1.name!r}")
    check_no_pole(B, region, f"the {ordname}-order back-projection to plane {v2.name!r}")
    centre1, method = perspective_centre(C, p1_from_p2, region_xy=X1)
    cons = constraint_residuals(
        C, p1_from_p2, parallel=is_par, scale=float(np.max(np.abs(X1))), T1=fit.T1, T2=fit.T2
    )
    xc = np.column_stack([X1, np.ones(len(X1))]) @ C.T
    X1in2 = xc[:, :2] / xc[:, 2:]
    bsrc = np.vstack([X2, X1in2])
    bfit = fit_rational_map(bsrc, np.vstack([u2, u1]), order, max_iterations=max_iterations,
                            what=f"the projection from plane {v2.name!r}")
    Bbar = bfit.mapping
    iters["Bbar"] = bfit.iterations
    if not bfit.converged:
        unconverged.append("Bbar")
    proj_region = ValidRegion.hull(bsrc)
    check_no_pole(Bbar, proj_region, f"the {ordname}-order projection from plane {v2.name!r}")
    proj_res = (Bbar(X1in2) - u1, Bbar(X2) - u2)
    return _Mappings(A, B, None, Bbar, C, region, proj_region, centre1, method, cons, proj_res, iters, unconverged)


def _fit_free(v1, v2, u1, X1, u2, X2, p1_from_p2, order, is_par, max_iterations) -> _Mappings:
    """The four mappings A, B, Abar, Bbar fitted independently, the centre from the rays."""
    iters: dict[str, int] = {}
    unconverged: list[str] = []
    ordname = _ORD[order]
    fits = {}
    for key, src, dst, pl in (("A", u1, X1, v1), ("B", u2, X2, v2), ("Abar", X1, u1, v1), ("Bbar", X2, u2, v2)):
        kind = "back-projection to" if key in ("A", "B") else "projection from"
        what = f"the {ordname}-order {kind} plane {pl.name!r}"
        f = fit_rational_map(src, dst, order, max_iterations=max_iterations, what=what)
        check_no_pole(f.mapping, ValidRegion.hull(src), what)
        fits[key] = f
        iters[key] = f.iterations
        if not f.converged:
            unconverged.append(key)
    A, B, Abar, Bbar = fits["A"].mapping, fits["B"].mapping, fits["Abar"].mapping, fits["Bbar"].mapping
    region = ValidRegion.hull(u1, u2)
    proj_region = ValidRegion.hull(X2)
    grid = region.grid(30)
    P1 = np.column_stack([A(grid), np.zeros(len(grid))])
    P2 = p1_from_p2.apply(np.column_stack([B(grid), np.zeros(len(grid))]))
    centre1, method = ls_centre(P1, P2 - P1), "rays"
    Cest = _homography(A(grid), B(grid))
    cons = constraint_residuals(Cest, p1_from_p2, parallel=is_par, scale=float(np.max(np.abs(X1))))
    proj_res = (fits["Abar"].residuals, fits["Bbar"].residuals)
    return _Mappings(A, B, Abar, Bbar, None, region, proj_region, centre1, method, cons, proj_res, iters, unconverged)


def _check_centre_off_planes(centre1: np.ndarray, p1_from_p2: Pose, X1: np.ndarray, v1: View, v2: View) -> None:
    """The perspective centre must lie on neither calibration plane."""
    Rb, tb = p1_from_p2.R, p1_from_p2.t
    d1 = abs(centre1[2])
    d2 = abs(Rb[:, 2] @ (centre1 - tb))
    depth = np.linalg.norm(centre1 - np.append(X1.mean(0), 0.0))
    if min(d1, d2) <= 1e-6 * depth:
        raise DegenerateGeometryError(
            f"the perspective centre lies on calibration plane {v1.name if d1 <= d2 else v2.name!r}",
            hint="use calibration planes that do not pass through the camera",
        )


def _physical_parameters(A: RationalMap, centre1: np.ndarray, world_from_plane1: Pose) -> PhysicalParameters:
    """K, R, t and the camera matrix of a first-order model with the perspectivity (Lemma 4)."""
    cm: CameraMatrix = camera_matrix_lemma4(A.expanded(), centre1)
    p1_from_world = world_from_plane1.inverse()
    cam_from_world = cm.cam_from_plane1 @ p1_from_world
    return PhysicalParameters(cm.K, cam_from_world, cm.P @ p1_from_world.matrix(), cm.P)
