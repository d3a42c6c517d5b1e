"""Closed-form initialisation of a wide-angle camera from views of a planar target.

docs/methods/wide_angle.md, "Initialisation from planar targets". Homographies of the raw image
points do not hold for a fisheye lens (the projection of a plane is no longer a projective map),
so the start of the bundle adjustment comes from a *generic radial* camera: every pixel at
radius ``rho`` from the distortion centre sees the ray ``(u, v, f(rho))`` (Scaramuzza, Martinelli
& Siegwart 2006, eqs. 1-12), which holds for any radially symmetric central lens, rays beyond 90
degrees included (``f(rho) < 0`` there). Entry point: :func:`initialize_wide` (the single-camera
pipeline calls :func:`initialize_wide_camera`). Steps:

1. **Distortion centre**: the common left null vector of the views' radial fundamental matrices
   ``F = [e]_x H`` (``p^T F P = 0``; Hartley & Kang 2007, §4), then a pattern search minimising the
   radial-alignment residual of step 2 (exact only at the true centre), unless it is given.
2. **Radial alignment** (Tsai 1987's RAC): the image direction of a point from the centre is the
   direction of its camera ``(x, y)``, whatever the distortion:
   ``u (r21 X + r22 Y + t2) - v (r11 X + r12 Y + t1) = 0``. Per view the six unknowns are the
   null vector of a ``P x 6`` system; the orthonormality of the rotation's columns gives
   ``r31, r32`` up to a common sign and the scale; the sign of the first rows makes the image
   directions agree with the camera's ``(x, y)``. Views whose boards are all within
   :data:`MIN_TILT_DEG` of the image plane are refused.
3. **Radial profile**: with ``(x_c, y_c)`` known, the two remaining equations of
   ``(u, v, f(rho)) x (x_c, y_c, z_c) = 0`` are linear in the coefficients of
   ``f(rho) = a0 + a2 rho^2 + a3 rho^3 + a4 rho^4`` (shared by all views) and in every view's
   ``t3``; the ``t3`` are eliminated in closed form (one Schur complement per view). The common
   sign of ``(r31, r32)`` is the reflection ``z -> -z`` of the camera frame: it negates
   ``(f, t3)``, so each view takes the sign that agrees with the shared profile (``a0 > 0``),
   alternating with the joint solve until no view changes.
4. **The model and the poses**: ``theta(rho) = atan2(rho, f(rho))``, sampled over the observed
   radii, is fitted by the Kannala-Brandt polynomial (:data:`~planecal.models.wide.GENERIC`, in
   closed form), and each view's pose follows from its rays by the planar DLT on bearing vectors
   (:func:`poses_from_rays`: no ``z > 0`` assumption) or from steps 2-3, whichever reprojects
   better. For kb4 that is the start. For the other models a kb4 bundle runs first; their
   profile is fitted to the kb4 camera's (every minimum from a few neutral starts,
   :meth:`~planecal.models.wide.WideModel.profile_minima`), and a short bundle from each minimum
   within reach decides on the image data (the double sphere often has two).

Nothing needs a user guess: the centre, the focal length, ``xi`` / ``alpha`` / ``beta`` and
``k1..k4`` all come from the data. Preconditions: tilted boards in some views, at least 6 points
per view, the points of a view not all on a line through the centre.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._errors import DegenerateGeometryError, InputError, PlanecalError
from ..geometry.normalise import similarity_normaliser
from ..geometry.rotation import nearest_rotation
from ..models.base import CameraModel
from ..models.convert import refit_camera
from ..models.wide import GENERIC
from ..optim.lm import LMOptions
from .bundle import BundleProblem, BundleState, CameraBlock, solve_bundle

__all__ = ["WideInit", "initialize_wide", "initialize_wide_camera", "poses_from_rays", "radial_alignment_residual"]

#: Degree terms of the generic profile f(rho) (rho normalised by the half image diagonal).
_POWERS = (0, 2, 3, 4)
#: Views whose boards all lie within this angle (deg) of the image plane leave the profile's scale
#: undetermined (its equations are homogeneous without a tilt): refused. An aspect ratio
#: ``fy/fx = 1 + e`` (taken as 1 here) shows as a tilt of about ``sqrt(2 e)``: 8 deg for e = 1 %.
MIN_TILT_DEG = 10.0


@dataclass
class WideInit:
    """Initial values of a wide-angle camera (:func:`initialize_wide`).

    Attributes
    ----------
    params
        Parameter vector of the model (``fx = fy``, principal point = the distortion centre).
    R, t
        (V, 3, 3), (V, 3) ``cam_from_board`` of every view.
    record
        Diagnostics: centre, profile coefficients, profile-fit RMS, views whose sign was
        flipped, pose source per view, initial reprojection RMS.
    """

    params: np.ndarray
    R: np.ndarray
    t: np.ndarray
    record: dict = field(default_factory=dict)


# ------------------------------------------------------------------------------ step 1
def _board_normaliser(obj, mask):
    """Per view a similarity ``T`` (V, 3, 3) with ``T (X, Y, 1)`` centred and of unit RMS radius."""
    return similarity_normaliser(obj[..., :2], mask, spread="rms")


def _rac_system(obj, img, mask, centre, scale, T):
    """Gram matrices (V, 6, 6) of the radial-alignment rows in normalised coordinates."""
    return _RadialMoments(obj, img, mask, scale, T).gram(np.asarray(centre, dtype=np.float64)[None] / scale)[0]


class _RadialMoments:
    """Point moments of the radial-alignment rows, so that their Gram matrix is a quadratic in
    the centre: with ``u' = u0 - cx``, ``v' = v0 - cy`` (normalised) the row is
    ``(-v' P, u' P)`` and ``G = [[S(v'^2), -S(u'v')], [-S(u'v'), S(u'^2)]]`` with
    ``S(w) = sum_p w_p P_p P_p^T``, each a quadratic in (cx, cy) of the moments
    ``S(1), S(u0), S(v0), S(u0^2), S(v0^2), S(u0 v0)``."""

    def __init__(self, obj, img, mask, scale, T):
        Pn = np.einsum("vij,vpj->vpi", T, np.concatenate([obj[..., :2], np.ones(obj.shape[:2] + (1,))], -1))
        w = mask.astype(np.float64)
        u = img[..., 0] / scale
        v = img[..., 1] / scale
        PP = np.einsum("vpi,vpj->vpij", Pn, Pn) * w[..., None, None]
        self.S = np.stack([np.einsum("vp,vpij->vij", f, PP) for f in (np.ones_like(u), u, v, u * u, v * v, u * v)])

    def gram(self, centres):
        """(C, V, 6, 6) Gram matrices for normalised centres (C, 2)."""
        S1, Su, Sv, Suu, Svv, Suv = self.S
        cx = centres[:, 0][:, None, None, None]
        cy = centres[:, 1][:, None, None, None]
        Su2 = Suu - 2.0 * cx * Su + cx * cx * S1
        Sv2 = Svv - 2.0 * cy * Sv + cy * cy * S1
        Sw = Suv - cx * Sv - cy * Su + cx * cy * S1
        top = np.concatenate([Sv2, -Sw], -1)
        bottom = np.concatenate([-Sw, Su2], -1)
        return np.concatenate([top, bottom], -2)


def radial_alignment_residual(obj, img, mask, centres, scale: float) -> np.ndarray:
    """Sum over views of the smallest eigenvalue of each radial-alignment system, per centre.

    Parameters
    ----------
    obj, img, mask
        (V, P, 3) board points, (V, P, 2) pixels, (V, P) validity.
    centres
        (C, 2) candidate distortion centres (pixels).
    scale
        Pixel normalisation (the half image diagonal).

    Returns
    -------
    (C,) residuals: zero for noise-free data at the true centre of a radially symmetric lens.
    """
    mom = _RadialMoments(obj, img, mask, scale, _board_normaliser(obj, mask))
    return _residual_at(mom, np.asarray(centres, dtype=np.float64) / scale)


def _residual_at(mom, centres_n):
    return np.linalg.eigvalsh(mom.gram(centres_n))[..., 0].sum(-1)


def _centre_closed_form(obj, img, mask, scale, T):
    """The distortion centre ``e`` (normalised pixels) as the common left null vector of the
    views' radial fundamental matrices (Hartley & Kang 2007): the pixel ``p``, the centre and
    the board point's image direction are collinear, ``p^T [e]_x H P = 0``, so per view the
    3 x 3 matrix ``F = [e]_x H`` solves ``p^T F P = 0`` (a null vector of a P x 9 system) and
    ``e^T F = 0``; ``e`` is the smallest left singular vector of ``[F_1 ... F_V]``."""
    Pn = np.einsum("vij,vpj->vpi", T, np.concatenate([obj[..., :2], np.ones(obj.shape[:2] + (1,))], -1))
    p = np.concatenate([img / scale, np.ones(img.shape[:2] + (1,))], -1)
    A = np.einsum("vpi,vpj->vpij", p, Pn).reshape(len(obj), -1, 9) * mask[..., None]
    _, vec = np.linalg.eigh(np.einsum("vri,vrj->vij", A, A))
    F = vec[:, :, 0].reshape(-1, 3, 3)
    U = np.linalg.svd(np.concatenate(list(F), 1))[0]
    e = U[:, -1]
    return e[:2] / e[2] if abs(e[2]) > 1e-12 else None


def _find_centre(obj, img, mask, image_size, scale):
    """Distortion centre: the closed form of :func:`_centre_closed_form` (the image centre if it
    fails or lands outside the middle half of the image), then a pattern search minimising
    :func:`radial_alignment_residual` (3 x 3 candidates, the step halved 6 times from 2 % of
    the image size), on at most 40 views spread over the set."""
    W, H = image_size
    sub = np.unique(np.linspace(0, len(obj) - 1, min(len(obj), 40)).round().astype(int))
    obj, img, mask = obj[sub], img[sub], mask[sub]
    T = _board_normaliser(obj, mask)
    mid = np.array([(W - 1) / 2.0, (H - 1) / 2.0]) / scale
    c = _centre_closed_form(obj, img, mask, scale, T)
    if c is None or not np.all(np.abs(c - mid) <= 0.25 * np.array([W, H]) / scale):
        c = mid
    mom = _RadialMoments(obj, img, mask, scale, T)
    span = 0.02 * np.array([W, H], dtype=np.float64) / scale
    g = np.array([-1.0, 0.0, 1.0])
    best = _residual_at(mom, c[None])[0]
    for _ in range(12):
        cand = c + np.stack(np.meshgrid(g * span[0], g * span[1]), -1).reshape(-1, 2)
        res = _residual_at(mom, cand)
        k = int(np.argmin(res))
        if res[k] < best:
            best, c = res[k], cand[k]
            if k != 4:
                continue  # moved: keep the step
        span = span / 2.0
        if np.all(span * scale < 0.05):
            break
    return c * scale


def _radial_alignment(obj, img, mask, centre, scale):
    """Step 1: per view the first two rows of ``[r1 r2 t]`` and ``(r31, r32)`` (sign +), metric."""
    T = _board_normaliser(obj, mask)
    G = _rac_system(obj, img, mask, centre, scale, T)
    _, vec = np.linalg.eigh(G)
    h = vec[:, :, 0]  # (V, 6): (b', a') in normalised board coordinates
    b = np.einsum("vi,vij->vj", h[:, :3], T)  # back to board coordinates: b' T
    a = np.einsum("vi,vij->vj", h[:, 3:], T)
    P = np.concatenate([obj[..., :2], np.ones(obj.shape[:2] + (1,))], -1)
    xc = np.einsum("vj,vpj->vp", b, P)
    yc = np.einsum("vj,vpj->vp", a, P)
    u = img[..., 0] - centre[0]
    v = img[..., 1] - centre[1]
    agree = np.sum((u * xc + v * yc) * mask, 1)
    s = np.where(agree < 0, -1.0, 1.0)
    b, a = b * s[:, None], a * s[:, None]
    c1 = np.stack([b[:, 0], a[:, 0]], -1)  # (r11, r21)
    c2 = np.stack([b[:, 1], a[:, 1]], -1)  # (r12, r22)
    B = -np.sum(c1 * c2, 1)  # r31 r32
    D = np.sum(c2 * c2, 1) - np.sum(c1 * c1, 1)  # r31^2 - r32^2
    root = np.sqrt(D * D + 4.0 * B * B)
    r31 = np.sqrt(np.maximum(0.5 * (D + root), 0.0))
    r32 = np.where(B >= 0, 1.0, -1.0) * np.sqrt(np.maximum(0.5 * (root - D), 0.0))
    lam = np.sqrt(np.sum(c1 * c1, 1) + r31 * r31)
    lam = np.where(lam > 0, lam, 1.0)
    return b / lam[:, None], a / lam[:, None], np.stack([r31, r32], -1) / lam[:, None]


# ------------------------------------------------------------------------------ step 2
def _profile_terms(obj, img, mask, centre, scale, b, a, c, powers):
    """Per-view Gram pieces of the profile equations (sign +); see the module docstring."""
    P = np.concatenate([obj[..., :2], np.ones(obj.shape[:2] + (1,))], -1)
    xc = np.einsum("vj,vpj->vp", b, P)
    yc = np.einsum("vj,vpj->vp", a, P)
    wz = c[:, 0:1] * obj[..., 0] + c[:, 1:2] * obj[..., 1]
    u = (img[..., 0] - centre[0]) / scale
    v = (img[..., 1] - centre[1]) / scale
    rho = np.hypot(u, v)
    Bf = np.stack([rho**k for k in powers], -1)  # (V, P, nb)
    m = mask.astype(np.float64)
    E = np.concatenate([yc[..., None] * Bf, xc[..., None] * Bf], 1) * np.concatenate([m, m], 1)[..., None]
    e = -np.concatenate([v, u], 1) * np.concatenate([m, m], 1)
    y = np.concatenate([v * wz, u * wz], 1) * np.concatenate([m, m], 1)
    return {
        "EtE": np.einsum("vri,vrj->vij", E, E),
        "Ete": np.einsum("vri,vr->vi", E, e),
        "ete": np.einsum("vr,vr->v", e, e),
        "Ety": np.einsum("vri,vr->vi", E, y),
        "ety": np.einsum("vr,vr->v", e, y),
        "yty": np.einsum("vr,vr->v", y, y),
    }


def _solve_profile(g, s):
    """Shared profile coefficients and per-view t3 for view signs ``s`` (Schur over t3)."""
    ete = np.maximum(g["ete"], 1e-300)
    N = np.sum(g["EtE"] - g["Ete"][:, :, None] * g["Ete"][:, None, :] / ete[:, None, None], 0)
    r = np.sum(s[:, None] * (g["Ety"] - g["Ete"] * (g["ety"] / ete)[:, None]), 0)
    try:
        alpha = np.linalg.solve(N, r)
    except np.linalg.LinAlgError:
        return None, None
    return alpha, _t3(g, s, alpha)


def _t3(g, s, alpha):
    return (s * g["ety"] - g["Ete"] @ alpha) / np.maximum(g["ete"], 1e-300)


def _view_residual(g, s, alpha):
    t3 = _t3(g, s, alpha)
    EtEa = np.einsum("vij,j->vi", g["EtE"], alpha)
    return (EtEa @ alpha + t3 * t3 * g["ete"] + g["yty"] + 2.0 * t3 * (g["Ete"] @ alpha)
            - 2.0 * s * (g["Ety"] @ alpha) - 2.0 * s * t3 * g["ety"])


def _profile(obj, img, mask, centre, scale, b, a, c, powers):
    """Step 2 with the sign selection; returns (alpha, t3, signs) or None."""
    g = _profile_terms(obj, img, mask, centre, scale, b, a, c, powers)
    V = len(obj)
    # first signs: each view alone with f = a0 + a2 rho^2: the solution of sign -1 is the
    # negation of sign +1's, so the view takes the sign that makes its own a0 positive
    s = np.ones(V)
    if len(powers) >= 2:
        k = [0, 1]
        M = np.zeros((V, 3, 3))
        M[:, :2, :2] = g["EtE"][:, :2, :2]
        M[:, :2, 2] = g["Ete"][:, k]
        M[:, 2, :2] = g["Ete"][:, k]
        M[:, 2, 2] = g["ete"]
        rhs = np.concatenate([g["Ety"][:, k], g["ety"][:, None]], 1)
        sol = np.einsum("vij,vj->vi", np.linalg.pinv(M, rcond=1e-12), rhs)
        s = np.where(sol[:, 0] < 0, -1.0, 1.0)
    alpha = t3 = None
    for _ in range(10):
        alpha, t3 = _solve_profile(g, s)
        if alpha is None:
            return None
        if alpha[0] < 0:  # the reflected solution: flip every view
            s = -s
            alpha, t3 = -alpha, -t3
        rp = _view_residual(g, s, alpha)
        rm = _view_residual(g, -s, alpha)
        flip = rm < rp * (1.0 - 1e-9)
        if not flip.any():
            break
        s = np.where(flip, -s, s)
    return alpha, t3, s


def _monotone_profile(alpha, powers, rho_max, n=64):
    """Samples (theta, rho_normalised) of the profile if theta(rho) increases, else None."""
    r = np.linspace(0.0, rho_max, n + 1)[1:]
    f = sum(al * r**k for al, k in zip(alpha, powers))
    th = np.arctan2(r, f)
    # a0 is the paraxial focal length over the half diagonal: (0, 1e3) or the views did not fix
    # the profile's scale (fronto-parallel boards only: the profile equations are homogeneous)
    if not (1e-3 < alpha[0] < 1e3 and np.all(np.diff(th) > 0) and th[-1] < np.pi):
        return None
    return th, r


# ------------------------------------------------------------------------------ step 4
def poses_from_rays(rays, obj, mask) -> tuple[np.ndarray, np.ndarray]:
    """``cam_from_board`` of planar views from the bearing vectors of their points.

    The planar DLT on rays: ``d x (H (X, Y, 1)) = 0`` (three rows per point, rank two), solved
    per view in normalised board coordinates as the null vector of the 9 x 9 Gram matrix;
    ``H ~ [r1 r2 t]``, whose sign makes the rays agree with ``H (X, Y, 1)`` (no ``z > 0``
    assumption: boards may lie beside or behind the image plane of a fisheye lens); then the
    closest orthonormal ``[r1 r2]`` (SVD), ``t = h3 / mean(singular values)``,
    ``r3 = r1 x r2`` (docs/methods/baselines.md §B2 with ``K = I``).

    Parameters
    ----------
    rays
        (V, P, 3) ray directions in the camera frame (any length; non-finite = unused).
    obj
        (V, P, 3) board points (``Z = 0``).
    mask
        (V, P) points to use (at least 4 per view, not collinear).

    Returns
    -------
    R (V, 3, 3), t (V, 3)
    """
    d = np.asarray(rays, dtype=np.float64)
    ok = np.asarray(mask, dtype=bool) & np.isfinite(d).all(-1)
    d = np.where(ok[..., None], d, 0.0)
    n = np.linalg.norm(d, axis=-1, keepdims=True)
    d = d / np.where(n > 0, n, 1.0)
    T = _board_normaliser(obj, ok)
    P = np.concatenate([obj[..., :2], np.ones(obj.shape[:2] + (1,))], -1)
    Pn = np.einsum("vij,vpj->vpi", T, P)
    # rows k of [d]_x H P: A[k, 3i + j] = [d]_x[k, i] P_j
    zero = np.zeros_like(d[..., 0])
    dx = np.stack([
        np.stack([zero, -d[..., 2], d[..., 1]], -1),
        np.stack([d[..., 2], zero, -d[..., 0]], -1),
        np.stack([-d[..., 1], d[..., 0], zero], -1),
    ], -2)  # (V, P, 3, 3)
    A = np.einsum("vpki,vpj->vpkij", dx, Pn).reshape(len(d), -1, 9)
    G = np.einsum("vri,vrj->vij", A, A)
    _, vec = np.linalg.eigh(G)
    Hn = vec[:, :, 0].reshape(-1, 3, 3)
    H = Hn @ T
    proj = np.einsum("vij,vpj->vpi", H, P)
    sign = np.where(np.sum(np.sum(proj * d, -1) * ok, 1) < 0, -1.0, 1.0)
    H = H * sign[:, None, None]
    U, sv, Vt = np.linalg.svd(H[:, :, :2], full_matrices=False)
    r12 = U @ Vt
    lam = sv.mean(1)
    t = H[:, :, 2] / np.where(lam > 0, lam, 1.0)[:, None]
    r3 = np.cross(r12[:, :, 0], r12[:, :, 1])
    return np.concatenate([r12, r3[:, :, None]], 2), t


def _poses(lens, p0, R_lin, t_lin, obj, img, mask):
    """Per view the better of the DLT-on-rays pose and step 1-2's; their RMS and the DLT count."""
    rays, ok = lens.unproject(p0, img)
    R_dlt, t_dlt = poses_from_rays(rays, obj, mask & ok)
    e_lin = _reprojection(lens, p0, R_lin, t_lin, obj, img, mask)
    e_dlt = _reprojection(lens, p0, R_dlt, t_dlt, obj, img, mask)
    use_dlt = ~(e_lin < e_dlt)
    R = np.where(use_dlt[:, None, None], R_dlt, R_lin)
    t = np.where(use_dlt[:, None], t_dlt, t_lin)
    return R, t, np.where(use_dlt, e_dlt, e_lin), int(use_dlt.sum())


def _polish(lens, p0, R, t, obj, img, mask, keep=(), iterations: int = 30):
    """A short bundle (fx, fy, cx, cy, the default terms and the poses free, ``keep`` fixed): (cost, state)."""
    free = np.zeros(lens.n_params, dtype=bool)
    free[:4] = True
    for n in lens.default_terms:
        free[lens.index(n)] = True
    for n in keep:
        free[lens.index(n)] = False
    V = len(obj)
    problem = BundleProblem([CameraBlock(lens, p0, free)], np.zeros(V, dtype=np.int64), np.arange(V), img, mask, obj)
    state = BundleState([p0.copy()], np.eye(3)[None], np.zeros((1, 3)), R, t, np.zeros((0, 3)))
    try:
        sol = solve_bundle(problem, state, options=LMOptions(max_iterations=iterations), raise_on_singular=False)
    except PlanecalError:
        return problem.cost(state), state
    return sol.lm.cost, sol.state


def _through_generic(lens, pg, R, t, obj, img, mask, fixed, keep, rec):
    """Step 3 for a model whose profile fit may have several minima (module docstring).

    The generic model (:data:`~planecal.models.wide.GENERIC`) is refined by a bundle first;
    ``lens``'s profile is then fitted to the generic camera's profile over the observed angles
    (accurate, where the polynomial of step 2 is only a few pixels good), every minimum of that
    fit within reach of the best is started with the generic camera's poses, and a short
    bundle from each decides on the image data (the double sphere has a ``xi < 0`` and a
    ``xi > 0`` minimum for many lenses, nearly equal at 120 degrees).
    """
    cost_g, st = _polish(GENERIC, pg, R, t, obj, img, mask, keep & {"cx", "cy"}, iterations=100)
    pk, R, t = st.params[0].copy(), st.R_f.copy(), st.t_f.copy()
    rec["generic_model"] = {"model": GENERIC.name, "rms_px": float(np.sqrt(2.0 * cost_g / max(mask.sum(), 1)))}
    X = np.einsum("vij,vpj->vpi", R, obj) + t[:, None, :]
    ang = np.arccos(np.clip(X[..., 2] / np.linalg.norm(X, axis=-1), -1.0, 1.0))
    th = np.linspace(0.0, float(ang[mask].max()), 65)[1:]
    rho = GENERIC.project(pk, np.stack([np.sin(th), np.zeros_like(th), np.cos(th)], 1))[:, 0] - pk[2]
    minima = lens.profile_minima(th, rho, pk[2], pk[3], aspect=pk[1] / pk[0], fixed=fixed)
    best = minima[0][1]
    if not np.isfinite(best):
        raise DegenerateGeometryError(
            f"model {lens.name!r} cannot reproduce the lens' radial profile (up to "
            f"{np.degrees(th[-1]):.0f} degrees from the axis)",
            hint="try another wide-angle model (kb4 covers every field of view)",
        )
    tried = []
    for p, r in minima[:3]:
        if r > 3.0 * best + 0.5:
            continue
        p = p.copy()
        p[4] = 0.0
        e = _reprojection(lens, p, R, t, obj, img, mask)
        if np.all(np.isfinite(e)):
            tried.append((p, e, r))
    if not tried:
        raise DegenerateGeometryError(
            f"model {lens.name!r} fitted to the lens' profile does not project every observed point",
            hint="try another wide-angle model (kb4 covers every field of view)",
        )
    rec["model_profile_fit_rms_px"] = [r for _, _, r in tried]
    if len(tried) == 1:
        return tried[0][0], R, t, tried[0][1]
    polished = [_polish(lens, p, R, t, obj, img, mask, keep) for p, _, _ in tried]
    rec["profile_minima_compared"] = [float(np.sqrt(2.0 * c / max(mask.sum(), 1))) for c, _ in polished]
    st = polished[int(np.argmin([c for c, _ in polished]))][1]
    p0, R, t = st.params[0].copy(), st.R_f.copy(), st.t_f.copy()
    return p0, R, t, _reprojection(lens, p0, R, t, obj, img, mask)


def _reprojection(lens: CameraModel, p, R, t, obj, img, mask):
    """Per-view RMS (px) of the views under (p, R, t); inf where a point is not projected."""
    X = np.einsum("vij,vpj->vpi", R, obj) + t[:, None, :]
    uv = lens.project(p, X)
    e = np.sum((uv - img) ** 2, -1)
    bad = ~np.isfinite(e) & mask
    e = np.where(mask, np.nan_to_num(e, nan=0.0, posinf=0.0), 0.0)
    rms = np.sqrt(e.sum(1) / np.maximum(mask.sum(1), 1))
    return np.where(bad.any(1), np.inf, rms)


# ------------------------------------------------------------------------------ entry point
def initialize_wide(
    lens: CameraModel,
    obj: np.ndarray,
    img: np.ndarray,
    mask: np.ndarray,
    image_size: tuple[int, int],
    *,
    principal_point=None,
    fixed: dict[str, float] | None = None,
) -> WideInit:
    """Initial intrinsics and board poses of a wide-angle camera (module docstring, steps 1-4).

    Parameters
    ----------
    lens
        The wide-angle model to initialise (``lens.family == "wide"``).
    obj, img, mask
        (V, P, 3) board points (``Z = 0``, board units), (V, P, 2) pixels, (V, P) validity.
    image_size
        ``(W, H)`` pixels.
    principal_point
        Use this distortion centre (pixels) instead of searching for it (for
        ``fix_principal_point``).
    fixed
        Parameter name -> value kept in the profile fit (e.g. ``{"xi": 1.0}``, a start the
        user gives); the other radial terms and the focal length are fitted.

    Returns
    -------
    WideInit

    Raises
    ------
    DegenerateGeometryError
        The views do not determine the profile (e.g. every board fronto-parallel) or no model
        start reproduces it.
    """
    if lens.family != "wide":
        raise InputError(f"initialize_wide is for wide-angle models; {lens.name!r} is {lens.family}")
    obj = np.asarray(obj, dtype=np.float64)
    img = np.asarray(img, dtype=np.float64)
    mask = np.asarray(mask, dtype=bool)
    if np.any(mask.sum(1) < 6):
        raise InputError("the wide-angle initialisation needs at least 6 points in every view")
    W, H = image_size
    scale = 0.5 * float(np.hypot(W, H))
    rec: dict = {"method": "wide-angle (radial alignment + generic radial profile)"}
    if principal_point is None:
        centre = _find_centre(obj, img, mask, image_size, scale)
        rec["centre_search"] = True
    else:
        centre = np.asarray(principal_point, dtype=np.float64)
    rec["centre"] = centre.tolist()
    b, a, c = _radial_alignment(obj, img, mask, centre, scale)
    tilt = np.degrees(np.arcsin(np.minimum(np.hypot(c[:, 0], c[:, 1]), 1.0)))  # board vs image plane
    rec["max_tilt_deg"] = float(tilt.max())
    if tilt.max() < MIN_TILT_DEG:
        raise DegenerateGeometryError(
            f"every board is nearly parallel to the image plane (largest tilt {tilt.max():.1f} degrees): "
            "the views do not determine the lens' focal length",
            hint="show the board tilted (20-60 degrees) in several views, also away from the image centre",
        )
    rho = np.hypot(img[..., 0] - centre[0], img[..., 1] - centre[1]) / scale
    rho_max = float(rho[mask].max())
    sol = None
    for k in range(len(_POWERS), 1, -1):  # the full profile, then lower degrees if it folds
        powers = _POWERS[:k]
        out = _profile(obj, img, mask, centre, scale, b, a, c, powers)
        if out is None:
            continue
        samples = _monotone_profile(out[0], powers, rho_max)
        if samples is not None:
            sol = (powers, out, samples)
            break
    if sol is None:
        raise DegenerateGeometryError(
            "the wide-angle initialisation found no radial profile: the views do not determine the lens",
            hint="show the board tilted (20-60 degrees) in several views, also away from the image centre",
        )
    powers, (alpha, t3, signs), (theta, rn) = sol
    rec["profile"] = {"powers": list(powers), "coefficients_px": (np.asarray(alpha) * scale).tolist(),
                      "theta_max_deg": float(np.degrees(theta[-1]))}
    rec["flipped_views"] = int(np.sum(signs < 0))
    # poses of step 1-2 (consistent with the profile), for views where the DLT does worse
    R12 = np.stack([np.stack([b[:, 0], a[:, 0], signs * c[:, 0]], -1),
                    np.stack([b[:, 1], a[:, 1], signs * c[:, 1]], -1)], -1)  # (V, 3, 2)
    r3 = np.cross(R12[:, :, 0], R12[:, :, 1])
    R_lin = nearest_rotation(np.concatenate([R12, r3[:, :, None]], 2))
    t_lin = np.stack([b[:, 2], a[:, 2], t3], -1)
    keep = set(fixed or {}) | ({"cx", "cy"} if principal_point is not None else set())
    direct = lens is GENERIC
    first = lens if direct else GENERIC
    base = dict(fixed or {}) if direct else {}
    free_terms = [n for n in first.radial_terms if n not in base]
    for drop in range(len(free_terms) + 1):  # all terms; if the fit folds inside the data, fewer
        trial = base | {n: 0.0 for n in free_terms[len(free_terms) - drop:]}
        pg, rms_g = first.fit_profile(theta, rn * scale, centre[0], centre[1], fixed=trial)
        if not np.isfinite(rms_g):
            continue
        R, t, e, n_dlt = _poses(first, pg, R_lin, t_lin, obj, img, mask)
        if np.all(np.isfinite(e)):
            break
    if not np.isfinite(rms_g):
        raise DegenerateGeometryError(
            f"model {first.name!r} cannot reproduce the lens' radial profile (up to "
            f"{np.degrees(theta[-1]):.0f} degrees from the axis)",
            hint="check the target description and the detections",
        )
    rec["profile_fit_rms_px"] = rms_g
    rec["poses_from_rays"] = n_dlt
    if not np.all(np.isfinite(e)):
        bad = np.flatnonzero(~np.isfinite(e)).tolist()
        raise DegenerateGeometryError(
            f"the wide-angle initialisation puts views {bad} outside the model's field of view",
            hint="check the target description and the detections of those views",
        )
    p0 = pg
    if not direct:
        p0, R, t, e = _through_generic(lens, pg, R, t, obj, img, mask, fixed, keep, rec)
    rec["initial_rms_px"] = float(np.sqrt(np.mean(e**2)))
    return WideInit(p0, R, t, rec)


def initialize_wide_camera(lens: CameraModel, obj, img, mask, image_size, principal_point=None,
                           initial_camera=None, fixed: dict[str, float] | None = None,
                           record: dict | None = None):
    """The wide-angle start of :func:`planecal.solvers.single.calibrate`: ``(params, R, t)``.

    From ``initial_camera`` (re-fitted to ``lens`` if it is another model; its parameters must
    lie in their ranges) with the poses from its rays (:func:`poses_from_rays`), else
    :func:`initialize_wide` with the ``fixed`` values (user starts, terms not estimated) kept in
    the profile fit. ``record`` (a dict) receives the diagnostics.

    Raises
    ------
    InputError
        ``initial_camera``'s parameters outside their ranges.
    DegenerateGeometryError
        See :func:`initialize_wide`.
    """
    rec = {} if record is None else record
    if initial_camera is None:
        wi = initialize_wide(lens, obj, img, mask, image_size, principal_point=principal_point, fixed=fixed)
        rec.update(wi.record)
        return wi.params.copy(), wi.R, wi.t
    cam = initial_camera
    if cam.model != lens.name:
        free = [n for n in lens.param_names if n != "skew"]
        cam, stats = refit_camera(cam, lens.name, free=free)
        rec["initial_camera_refit_rms_px"] = stats["rms"]
    p0 = lens.check_ranges(cam.params, "initial_camera: ").copy()
    rays, ok = lens.unproject(p0, img)
    R, t = poses_from_rays(rays, obj, mask & ok)
    rec["method"] = "given"
    return p0, R, t
