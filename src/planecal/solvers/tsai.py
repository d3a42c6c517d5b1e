"""Tsai's radial-alignment-constraint (RAC) calibration with the Lenz-Tsai image centre.

docs/methods/baselines.md §B3 (Tsai 1986/87, Lenz & Tsai 1988; Wei & Ma 1994 "Tsai", Table I and II). Model
(docs/conventions.md §5.5, v-pixel units ``d_x' = d_y = 1``): ``X_c = R X_w + T``,
``X_u = f x_c/z_c = X_d (1 + kappa1 r_d^2)``, ``Y_u = f y_c/z_c = Y_d (1 + kappa1 r_d^2)``,
``u = s_x X_d + C_x``, ``v = Y_d + C_y``; this is the ``radial_correction`` camera model with
``(fx, fy, cx, cy, skew, k1p) = (s_x f, f, C_x, C_y, 0, kappa1)``.

**Radial alignment constraint.** ``(X_d, Y_d) || (x_c, y_c)``: independent of ``f``,
``kappa1`` and ``T_z``. With ``X' = u - C_x`` (= ``s_x X_d``) and ``Y = v - C_y`` it reads
``X' q - Y p = 0`` with ``p, q`` linear in the unknowns ``a``:

* 3-D RAC (non-coplanar points, ``s_x`` unknown, 7 unknowns):
  ``p = a1 x + a2 y + a3 z + a4``, ``q = a5 x + a6 y + a7 z + 1``,
  ``a = (s_x r1, s_x r2, s_x r3, s_x T_x, r4, r5, r6)/T_y``; then ``|T_y| = 1/|a5..7|``,
  ``s_x = |T_y| |a1..3|``;
* 2-D RAC (coplanar points in their plane ``z = 0``, ``s_x`` known, 5 unknowns):
  ``p = s_x (a1 x + a2 y + a3)``, ``q = a4 x + a5 y + 1``, ``a = (r1, r2, T_x, r4, r5)/T_y``;
  ``T_y^2 = (S_r - sqrt(S_r^2 - 4 D^2))/(2 D^2)``, ``S_r = a1^2 + a2^2 + a4^2 + a5^2``,
  ``D = a1 a5 - a4 a2``; ``r3, r6`` from orthonormality, the sign of ``r3, r6, r7, r8``
  flipped if ``f < 0``.

The sign of ``T_y`` is fixed with the point farthest from the centre; the third row is
``r1..3 x r4..6`` and ``R`` the nearest rotation. Then ``(f, T_z)`` by linear least squares
from ``[y_i, -Y_i] (f, T_z)^T = w_i Y_i`` (``kappa1`` ignored), and LM on the exact model's
image residual over ``(f, T_z, kappa1)`` from ``(f, T_z, 0)``; optionally the full nonlinear
optimisation of every parameter (the classic bundle, :mod:`planecal.solvers.classic`).

**Image centre (Lenz-Tsai).** ``(C_x, C_y)`` minimises the geometric RAC residual of the
linear fit at that centre, ``e_i = (X'_i q_i - Y_i p_i)/sqrt(p_i^2 + q_i^2)``: the pixel
distance of the measured point from the radial line through the centre and the predicted
direction ``(s_x x_c, y_c)``. (The spec writes the same distance in sensor units,
``(X_d y_c - Y_d x_c)/|(x_c, y_c)|``; we measure it in the frame buffer, where the measurement
noise is isotropic. Both vanish at the truth.) 2-D LM from the frame centre; the Jacobian
differentiates through the linear least-squares solution.

Preconditions: planes at known relative positions (``world_from_board``); at least 9 points
(the paper); the world origin is moved internally to the point imaged farthest from the
centre row, so that ``T_y`` is not close to 0 (the RAC divides by it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._errors import DegenerateGeometryError, InputError
from .._perf import single_threaded_blas
from .._util import check_bool, check_int
from ..geometry.normalise import similarity_normaliser
from ..geometry.pose import Pose
from ..geometry.rotation import nearest_rotation
from ..models.camera import Camera
from ..models.radial_correction import RADIAL_CORRECTION
from ..observations import Observations
from ..optim.dense import dense_lm
from .classic import bundle_result, known_plane_bundle
from .mmatrix import COPLANAR_TOL, coplanarity, known_plane_points, linear_result
from .results import CalibrationResult, quality_warnings

__all__ = ["RACSolution", "rac_residuals", "rac_solve", "lenz_tsai_centre", "kappa_stage_residuals", "tsai",
           "MIN_POINTS", "centre_std_at_model", "stage_jacobian", "centre_warnings", "STAGE_RMS_FACTOR"]

MIN_POINTS = 9


def _world_scale(Xw: np.ndarray) -> float:
    """RMS norm of the world points: scaling them by it is an exact reparametrisation of the RAC
    least squares (it only improves the conditioning). A pure scale about the world origin, not a
    centring: the RAC unknowns ``T_x, T_y`` are tied to that origin."""
    return float(1.0 / similarity_normaliser(Xw, spread="rms", centre=False)[0, 0])


def _design(Xw: np.ndarray, mode: str, sx: float | None):
    """Rows of P and Q (p = P a, q = Q a + 1) for the RAC unknowns."""
    N = len(Xw)
    if mode == "3d":
        P = np.zeros((N, 7))
        Q = np.zeros((N, 7))
        P[:, :3] = Xw
        P[:, 3] = 1.0
        Q[:, 4:7] = Xw
    else:
        P = np.zeros((N, 5))
        Q = np.zeros((N, 5))
        P[:, 0] = sx * Xw[:, 0]
        P[:, 1] = sx * Xw[:, 1]
        P[:, 2] = sx
        Q[:, 3] = Xw[:, 0]
        Q[:, 4] = Xw[:, 1]
    return P, Q


def _rac_linear(P, Q, uv, centre):
    Xp = uv[:, 0] - centre[0]
    Y = uv[:, 1] - centre[1]
    A = Y[:, None] * P - Xp[:, None] * Q
    a, *_ = np.linalg.lstsq(A, Xp, rcond=None)
    return a, A, Xp, Y


def rac_residuals(centre, Xw, uv, *, mode: str, sx: float | None = None, jacobian: bool = False):
    """Geometric RAC residuals (pixels) of the linear RAC fit at an image centre.

    Parameters
    ----------
    centre
        (2,) candidate ``(C_x, C_y)``.
    Xw
        (N, 3) world points (for ``mode="2d"`` in the plane frame, ``z = 0``).
    uv
        (N, 2) pixels.
    mode
        ``"3d"`` or ``"2d"`` (then ``sx`` is needed).
    jacobian
        Also return the (N, 2) derivative w.r.t. the centre (through the LS solution).
    """
    Xw = np.asarray(Xw, dtype=np.float64)
    uv = np.asarray(uv, dtype=np.float64)
    P, Q = _design(Xw / _world_scale(Xw), mode, sx)
    a, A, Xp, Y = _rac_linear(P, Q, uv, centre)
    p = P @ a
    q = Q @ a + 1.0
    n = np.sqrt(p * p + q * q)
    e = (Xp * q - Y * p) / n
    if not jacobian:
        return e
    r = Xp - A @ a
    AtA = A.T @ A
    J = np.empty((len(e), 2))
    for k in range(2):
        # d A / d C, d b / d C, d X' / d C, d Y / d C
        if k == 0:
            dA, db, dX, dY = Q, -np.ones_like(Xp), -1.0, 0.0
        else:
            dA, db, dX, dY = -P, np.zeros_like(Xp), 0.0, -1.0
        da = np.linalg.solve(AtA, dA.T @ r + A.T @ (db - dA @ a))
        dp = P @ da
        dq = Q @ da
        J[:, k] = (dX * q + Xp * dq - dY * p - Y * dp) / n - e * (p * dp + q * dq) / (n * n)
    return e, J


@dataclass
class RACSolution:
    """Outcome of the linear RAC stage (docs/methods/baselines.md §B3, steps 1-5).

    Attributes
    ----------
    mode
        ``"3d"`` or ``"2d"``.
    centre
        (2,) image centre used.
    R
        (3, 3) rotation (nearest rotation of the RAC rows).
    Tx, Ty
        Translation components (world units), in the frame of the points given.
    sx
        Uncertainty scale factor (estimated in 3-D, given in 2-D).
    f, Tz
        Linear ``(f, T_z)`` (kappa1 ignored; v-pixels and world units).
    rms
        RMS of the geometric RAC residuals (pixels).
    """

    mode: str
    centre: np.ndarray
    R: np.ndarray
    Tx: float
    Ty: float
    sx: float
    f: float
    Tz: float
    rms: float


def rac_solve(Xw, uv, centre, *, mode: str, sx: float | None = None) -> RACSolution:
    """Linear RAC at a known image centre: ``R, T_x, T_y, s_x`` then linear ``(f, T_z)``."""
    Xw = np.asarray(Xw, dtype=np.float64)
    uv = np.asarray(uv, dtype=np.float64)
    centre = np.asarray(centre, dtype=np.float64)
    scale = _world_scale(Xw)
    X_in = Xw
    Xw = Xw / scale  # translations below are in scaled units until the end
    P, Q = _design(Xw, mode, sx)
    a, _, Xp, Y = _rac_linear(P, Q, uv, centre)
    R, Tx, Ty, sx_out, f, Tz = _rac_decompose(a, Xw, Xp, Y, mode=mode, sx=sx)
    e = rac_residuals(centre, X_in, uv, mode=mode, sx=sx)
    return RACSolution(mode, centre.copy(), R, float(Tx * scale), float(Ty * scale), sx_out, float(f),
                       float(Tz * scale), float(np.sqrt(np.mean(e * e))))


def _rac_decompose(a, Xw, Xp, Y, *, mode: str, sx: float | None):
    """``R, T_x, T_y, s_x`` and the linear ``(f, T_z)`` from the RAC unknowns ``a`` (world points ``Xw`` and
    translations in the scaled units of :func:`rac_solve`; ``Xp, Y`` the centred pixels, for the signs)."""
    far = int(np.argmax(Xp * Xp + Y * Y))

    def signs_ok(x, y):
        return np.sign(x) == np.sign(Xp[far]) and np.sign(y) == np.sign(Y[far])

    if mode == "3d":
        n567 = np.linalg.norm(a[4:7])
        if n567 == 0:
            raise DegenerateGeometryError("3-D RAC: the solution has r4..6 = 0 (degenerate point set)")
        Ty = 1.0 / n567
        sx_est = Ty * np.linalg.norm(a[:3])
        for _ in range(2):
            r1 = a[:3] * Ty / sx_est
            Tx = a[3] * Ty / sx_est
            r2 = a[4:7] * Ty
            x = r1 @ Xw[far] + Tx
            y = r2 @ Xw[far] + Ty
            if signs_ok(x, y):
                break
            Ty = -Ty
        sx_out = float(sx_est)
        R_raw = np.array([r1, r2, np.cross(r1, r2)])
        R = nearest_rotation(R_raw)
        f, Tz = _f_Tz(R, Ty, Xw, Y)
    else:
        a1, a2, a3, a4, a5 = a
        Sr = a1 * a1 + a2 * a2 + a4 * a4 + a5 * a5
        D = a1 * a5 - a4 * a2
        if abs(D) > 1e-12 * Sr:
            Ty2 = (Sr - np.sqrt(max(Sr * Sr - 4.0 * D * D, 0.0))) / (2.0 * D * D)
        else:
            pairs = [a1 * a1 + a2 * a2, a4 * a4 + a5 * a5, a1 * a1 + a4 * a4, a2 * a2 + a5 * a5]
            Ty2 = 1.0 / max(pairs)
        Ty = float(np.sqrt(Ty2))
        for _ in range(2):
            r1, r2, Tx, r4, r5 = a1 * Ty, a2 * Ty, a3 * Ty, a4 * Ty, a5 * Ty
            x = r1 * Xw[far, 0] + r2 * Xw[far, 1] + Tx
            y = r4 * Xw[far, 0] + r5 * Xw[far, 1] + Ty
            if signs_ok(x, y):
                break
            Ty = -Ty
        r3 = np.sqrt(max(1.0 - r1 * r1 - r2 * r2, 0.0))
        r6 = -np.sign(r1 * r4 + r2 * r5) * np.sqrt(max(1.0 - r4 * r4 - r5 * r5, 0.0))
        row1 = np.array([r1, r2, r3])
        row2 = np.array([r4, r5, r6])
        R = nearest_rotation(np.array([row1, row2, np.cross(row1, row2)]))
        f, Tz = _f_Tz(R, Ty, Xw, Y)
        if f < 0:
            row1[2] = -row1[2]
            row2[2] = -row2[2]
            R = nearest_rotation(np.array([row1, row2, np.cross(row1, row2)]))
            f, Tz = _f_Tz(R, Ty, Xw, Y)
        sx_out = float(sx)
    return R, Tx, Ty, sx_out, f, Tz


def _f_Tz(R, Ty, Xw, Y):
    y = Xw @ R[1] + Ty
    w = Xw @ R[2]
    A = np.stack([y, -Y], 1)
    (f, Tz), *_ = np.linalg.lstsq(A, w * Y, rcond=None)
    return f, Tz


def lenz_tsai_centre(Xw, uv, centre0, *, mode: str, sx: float | None = None, max_iterations: int = 100):
    """Image centre minimising the geometric RAC residual (Lenz-Tsai), LM from ``centre0``.

    Returns
    -------
    DenseFit
        ``x`` the centre (pixels), ``std`` its standard deviation, ``rms`` the RAC residual.
    """

    def fun(c, jac):
        return rac_residuals(c, Xw, uv, mode=mode, sx=sx, jacobian=jac)

    return dense_lm(fun, np.asarray(centre0, dtype=np.float64), max_iterations=max_iterations)


def centre_std_at_model(centre, Xw, uv_model, sigma: float, *, mode: str, sx: float | None = None) -> np.ndarray:
    """First-order standard deviation (pixels, (2,)) of the Lenz-Tsai centre, linearised at the
    noise-free image points ``uv_model`` of the fitted camera (docs/methods/baselines.md §B3,
    "How well the centre is determined").

    ``sigma`` is the image noise per coordinate (pixels). The RAC holds at *every* centre for a
    distortion-free camera, so the derivative of the RAC residual with respect to the centre is
    proportional to the radial distortion: this std grows without bound as the distortion
    vanishes (``inf`` where the derivative is zero). Linearised at the measured points instead
    (the LM's own covariance), the derivative is made of the noise itself, and the std stays a
    few pixels whatever the distortion (on a distortion-free camera with 0.1 px noise: 2 px
    reported, 25 px actual scatter).
    """
    _, J = rac_residuals(centre, Xw, uv_model, mode=mode, sx=sx, jacobian=True)
    N = J.T @ J
    scale = float(np.trace(N))
    if not (np.isfinite(scale) and scale > 0) or np.linalg.cond(N) > 1e12:
        return np.full(2, np.inf)
    return sigma * np.sqrt(np.diag(np.linalg.inv(N)))


def stage_jacobian(centre, Xw, uv_model, x, *, mode: str, sx: float | None = None,
                   centre_searched: bool = True) -> np.ndarray:
    """Derivative (5, N, 2) of Tsai's estimate ``(fx, fy, cx, cy, k1p)`` with respect to the N image points,
    through all three stages (docs/methods/baselines.md §B3, "Standard deviations"), linearised at the
    noise-free image points ``uv_model`` of the fitted camera.

    The stages are chained by the implicit-function theorem: the centre ``C`` (minimiser of the RAC
    residual ``e``), the RAC unknowns ``a`` (least squares at ``C``; ``R, T_x, T_y, s_x`` follow from them)
    and ``x = (f, T_z, kappa1)`` (the LM at ``C`` and ``a``). At the model points every residual vanishes,
    so only first derivatives enter::

        dC = -(J_C^T J_C)^-1 J_C^T de/duv du,    da = (A^T A)^-1 A^T (G du + r_C dC),
        dx = (J^T J)^-1 J^T (du - M_a da - M_C dC)

    with ``r = X' q - Y p`` the RAC equation residual (``e = r/sqrt(p^2 + q^2)``), ``G`` its derivative with
    respect to the points at fixed ``a`` (``(q_i, -p_i)`` for point i), ``r_C = -G`` summed over the
    points, ``J`` the Jacobian of the LM and ``M_a, M_C`` the derivatives of its model points with respect
    to ``a`` (central differences through the decomposition of ``a``, 7 or 5 directions) and to ``C``.
    ``sigma^2 D D^T`` (``D`` reshaped to (5, 2N)) is the covariance of the estimate for image noise of
    ``sigma`` px per coordinate. With ``centre_searched=False`` (a centre given, not estimated) ``dC = 0``.
    The conditional covariance of the LM alone, ``(J^T J)^-1``, left out the
    centre's and the RAC stage's errors: its k1p std was 6-9 times too small.
    """
    Xw = np.asarray(Xw, dtype=np.float64)
    uv_model = np.asarray(uv_model, dtype=np.float64)
    C = np.asarray(centre, dtype=np.float64)
    scale = _world_scale(Xw)
    Xs = Xw / scale
    P, Q = _design(Xs, mode, sx)
    a, A, Xp, Y = _rac_linear(P, Q, uv_model, C)
    p = P @ a
    q = Q @ a + 1.0
    n = np.sqrt(p * p + q * q)
    G = np.stack([q, -p], -1)                                   # (N, 2): dr_i/d(u_i, v_i) at fixed a
    rC = -G                                                      # (N, 2): dr_i/dC at fixed a
    AtA_inv = np.linalg.inv(A.T @ A)
    H_apply = A @ AtA_inv                                        # (N, k)

    def project_out(w):                                         # (I - A (A^T A)^-1 A^T) w
        return w - H_apply @ (A.T @ w)

    Jc = project_out(rC) / n[:, None]                            # (N, 2): de/dC
    W = project_out(Jc / n[:, None])                             # (N, 2): D^-1 (I - H) applied to Jc
    if centre_searched:
        dC = -np.linalg.solve(Jc.T @ Jc, (W.T[:, :, None] * G[None]).reshape(2, -1))   # (2, 2N)
    else:
        dC = np.zeros((2, 2 * len(uv_model)))
    da_u = AtA_inv @ (A.T[:, :, None] * G[None]).reshape(len(a), -1)              # (k, 2N) at fixed C
    da = da_u + AtA_inv @ (A.T @ rC) @ dC                                        # (k, 2N)

    Xp_, Y_ = Xp, Y

    def rac_at(av):
        R, Tx, Ty, sxv, _, _ = _rac_decompose(av, Xs, Xp_, Y_, mode=mode, sx=sx)
        return RACSolution(mode, C, R, float(Tx * scale), float(Ty * scale), sxv, 0.0, 0.0, 0.0)

    rac0 = rac_at(a)
    m0, J = kappa_stage_residuals(x, Xw, np.zeros_like(uv_model), rac0, jacobian=True)
    M_a = np.empty((len(m0), len(a)))
    dsx = np.empty(len(a))
    for k in range(len(a)):  # (a 5- or 7-vector: central differences through the decomposition)
        h = 1e-6 * max(abs(a[k]), float(np.linalg.norm(a)) * 1e-3)
        ap, am = a.copy(), a.copy()
        ap[k] += h
        am[k] -= h
        rp, rm = rac_at(ap), rac_at(am)
        M_a[:, k] = (kappa_stage_residuals(x, Xw, np.zeros_like(uv_model), rp)
                     - kappa_stage_residuals(x, Xw, np.zeros_like(uv_model), rm)) / (2 * h)
        dsx[k] = (rp.sx - rm.sx) / (2 * h)
    f, _, kap = x
    p_cam = np.array([rac0.sx * f, f, C[0], C[1], 0.0, kap])
    Xc = Xw @ rac0.R.T + np.array([rac0.Tx, rac0.Ty, x[1]])
    _, Jp, _ = RADIAL_CORRECTION.project(p_cam, Xc, jacobians=True)
    M_C = Jp[..., 2:4].reshape(-1, 2)                            # (2N, 2)
    L = np.linalg.solve(J.T @ J, J.T)                            # (3, 2N)
    dx = L - (L @ M_a) @ da - (L @ M_C) @ dC                     # (3, 2N): d(f, T_z, kappa1)/du
    dsx_u = dsx @ da                                             # (2N,)
    D = np.stack([rac0.sx * dx[0] + f * dsx_u, dx[0], dC[0], dC[1], dx[2]])
    return D.reshape(5, -1, 2)


#: The Tsai stages agree when the image RMS of the fitted model is at most this factor times the
#: RMS expected from the RAC residual of the centre search (``sqrt(2)`` times it: the RAC residual
#: is one coordinate of the image noise). On correct models the ratio is 1 within a few percent
#: (about 500 points); at a centre the search settles on wrongly it was 1.5-2.5 and more
#: (docs/methods/baselines.md §B3).
STAGE_RMS_FACTOR = 1.25
#: Pixels below which an RMS is round-off, not a disagreement of the stages.
STAGE_RMS_FLOOR_PX = 1e-6


def centre_warnings(camera: Camera, centre_std, rac_rms: float, rms: float, uv: np.ndarray) -> list[str]:
    """Warnings of a Tsai result whose Lenz-Tsai centre the data do not determine (docs/methods/baselines.md
    §B3): its standard deviation (:func:`centre_std_at_model`) above
    :data:`~planecal.solvers.observability.PP_REL_STD` of the image size, or an image RMS ``rms`` of the
    fitted model above :data:`STAGE_RMS_FACTOR` ``sqrt(2)`` times the RAC residual ``rac_rms`` (the
    centre fits the radial alignment but not the images). ``uv``: all image points (N, 2)."""
    from .observability import PP_REL_STD

    W, H = camera.image_size
    fx, fy, cx, cy = camera.params[:4]
    k1p = float(camera.params[5])
    d = uv - np.array([cx, cy])
    r = np.sqrt((d[:, 0] * fy / fx) ** 2 + d[:, 1] ** 2)
    shift = float(np.max(np.abs(k1p) * r**3)) if len(r) else 0.0
    std = np.asarray(centre_std, dtype=np.float64)
    loose = [f"{n} = {v:.1f} ± {s:.3g} px" for n, v, s, side in (("cx", cx, std[0], W), ("cy", cy, std[1], H))
             if not s <= PP_REL_STD * side]
    expected = np.sqrt(2.0) * rac_rms
    disagree = rms > STAGE_RMS_FACTOR * expected + STAGE_RMS_FLOOR_PX
    if not loose and not disagree:
        return []
    why = (f"its standard deviation is {', '.join(loose)}" if loose else
           f"the fitted model's RMS is {rms:.3g} px, but the radial alignment residual at that centre is "
           f"{rac_rms:.3g} px (a consistent fit has an RMS of at most {STAGE_RMS_FACTOR} sqrt(2) times it): the centre "
           "fits the alignment but not the images")
    return [f"the image centre ({cx:.1f}, {cy:.1f}) of Tsai's method is not determined: {why}. The radial "
            "alignment holds at every centre for a lens without distortion, and the search finds the centre "
            f"only from the radial distortion, which moves the points by at most {shift:.3g} px here (k1p = "
            f"{k1p:.3g}): refine every parameter jointly (full=True; planecal calibrate --full), give the centre "
            "(the API's centre=(cx, cy)), or calibrate a lens with more distortion"]


def kappa_stage_residuals(x, Xw, uv, rac: RACSolution, *, jacobian: bool = False):
    """Image residuals ``project - m`` (2N,) of the ``(f, T_z, kappa1)`` stage (B3 step 7).

    ``x = (f, T_z, kappa1)``; ``R, T_x, T_y, s_x`` and the centre are those of ``rac``. With
    ``jacobian`` also the (2N, 3) analytic Jacobian (``d/df = s_x d/dfx + d/dfy``).
    """
    f, Tz, kap = x
    C = rac.centre
    p = np.array([rac.sx * f, f, C[0], C[1], 0.0, kap])
    Xc = Xw @ rac.R.T + np.array([rac.Tx, rac.Ty, Tz])
    if not jacobian:
        return (RADIAL_CORRECTION.project(p, Xc) - uv).ravel()
    m, Jp, JX = RADIAL_CORRECTION.project(p, Xc, jacobians=True)
    J = np.stack([rac.sx * Jp[..., 0] + Jp[..., 1], JX[..., 2], Jp[..., 5]], -1)
    return (m - uv).ravel(), J.reshape(-1, 3)


def _plane_frame(X: np.ndarray) -> Pose:
    """``world_from_plane`` of coplanar points (plane z = 0, right-handed, origin at the centroid)."""
    c = X.mean(0)
    _, _, Vt = np.linalg.svd(X - c)
    e1, e2 = Vt[0], Vt[1]
    n = np.cross(e1, e2)
    return Pose(np.stack([e1, e2, n], 1), c)


@single_threaded_blas
def tsai(
    observations: Observations,
    *,
    sx: float | None = None,
    centre="lenz-tsai",
    full: bool = False,
    max_iterations: int = 100,
) -> CalibrationResult:
    """Tsai's calibration (3-D RAC for non-coplanar points, 2-D RAC for coplanar points).

    Parameters
    ----------
    observations
        Views with known plane transforms (``world_from_board``); at least 9 points.
    sx
        Uncertainty scale factor ``s_x = f_x/f_y``: required for coplanar points (2-D RAC),
        must be None for non-coplanar points (estimated by the 3-D RAC).
    centre
        ``"lenz-tsai"`` (default: search from the frame centre), ``"frame"`` (keep the frame
        centre ``((W-1)/2, (H-1)/2)``), or a given ``(C_x, C_y)``.
    full
        After the ``(f, T_z, kappa1)`` stage, optimise all parameters (the classic bundle).

    Returns
    -------
    CalibrationResult
        ``method="tsai"``, model ``radial_correction``. ``init["rac"]`` holds the linear stage
        (R, T_x, T_y, s_x, linear f and T_z, centre and its RAC residual). Without ``full``,
        ``std`` gives ``fy`` (= f), ``fx`` (= s_x f, s_x fixed) and ``k1p`` from the LM
        covariance, ``cx, cy`` from the Lenz-Tsai search (0 if the centre was given); the pose
        standard deviations are not available (NaN).

    Raises
    ------
    InputError
        Unknown plane transforms, too few points, ``sx`` missing for coplanar points.
    """
    full = check_bool(full, "full")
    check_int(max_iterations, "max_iterations", minimum=1)
    world = known_plane_points(observations, "Tsai's method")
    obs = observations
    Xw = np.concatenate(world)
    uv = np.concatenate([v.image_points for v in obs.views])
    if len(Xw) < MIN_POINTS:
        raise InputError(f"Tsai's method needs at least {MIN_POINTS} points, got {len(Xw)}")
    coplanar = coplanarity(Xw) < COPLANAR_TOL
    mode = "2d" if coplanar else "3d"
    if mode == "2d" and sx is None:
        raise InputError(
            "the points are coplanar: Tsai's 2-D RAC needs the scale factor s_x = f_x/f_y (pixel aspect)",
            hint="pass sx=1.0 for square pixels, or use planes at two or more positions (3-D RAC)",
        )
    if mode == "3d" and sx is not None:
        raise InputError(
            "the points are not coplanar: the 3-D RAC estimates s_x; do not pass sx",
            hint="omit sx, or use a single plane for the 2-D RAC",
        )
    if sx is not None and not (sx > 0):
        raise InputError(f"sx must be positive, got {sx}")
    W, H = obs.image_size
    frame_centre = np.array([(W - 1) / 2.0, (H - 1) / 2.0])
    # working frame: plane frame for 2-D; origin moved to the point imaged farthest from the centre row
    work_from_world = Pose.identity()
    if mode == "2d":
        work_from_world = _plane_frame(Xw).inverse()
    c_guess = frame_centre if isinstance(centre, str) else np.asarray(centre, dtype=np.float64).reshape(2)
    X0 = work_from_world.apply(Xw)
    j = int(np.argmax(np.abs(uv[:, 1] - c_guess[1]) + 1e-3 * np.abs(uv[:, 0] - c_guess[0])))
    shift = X0[j].copy()
    if mode == "2d":
        shift[2] = 0.0
    work_from_world = Pose(work_from_world.R, work_from_world.t - shift)
    Xk = work_from_world.apply(Xw)
    if mode == "2d":
        Xk[:, 2] = 0.0
    centre_std = np.zeros(2)
    centre_rec: dict = {}
    if isinstance(centre, str):
        if centre == "lenz-tsai":
            cf = lenz_tsai_centre(Xk, uv, frame_centre, mode=mode, sx=sx, max_iterations=max_iterations)
            C = cf.x
            centre_std = cf.std
            centre_rec = {"search": "lenz-tsai", "start": frame_centre.tolist(), "iterations": cf.iterations,
                          "converged": cf.converged, "condition": cf.condition}
        elif centre == "frame":
            C = frame_centre
            centre_rec = {"search": "none (frame centre)"}
        else:
            raise InputError(f"unknown centre option {centre!r}; use lenz-tsai, frame or (cx, cy)")
    else:
        C = c_guess
        centre_rec = {"search": "none (given)"}
    rac = rac_solve(Xk, uv, C, mode=mode, sx=sx)
    R, sxv = rac.R, rac.sx

    def fun(x, jac):
        return kappa_stage_residuals(x, Xk, uv, rac, jacobian=jac)

    nl = dense_lm(fun, np.array([rac.f, rac.Tz, 0.0]), max_iterations=max_iterations)
    f, Tz, kap = nl.x
    cam_from_work = Pose(R, [rac.Tx, rac.Ty, Tz])
    cam_from_world = cam_from_work @ work_from_world
    params = np.array([sxv * f, f, C[0], C[1], 0.0, kap])
    init = {
        "rac": {
            "mode": mode,
            "centre": C.tolist(),
            "centre_std": centre_std.tolist(),
            **centre_rec,
            "rac_rms": rac.rms,
            "sx": sxv,
            "f_linear": rac.f,
            "Tz_linear": rac.Tz,
            "R": rac.R.tolist(),
            "Tx": rac.Tx,
            "Ty": rac.Ty,
            "work_from_world": work_from_world.to_dict(),
        },
        "nonlinear": {
            "f": float(f),
            "Tz": float(Tz),
            "kappa1": float(kap),
            "std": nl.std.tolist(),
            "covariance": nl.covariance.tolist(),
            "rms": float(np.sqrt(np.mean(np.sum(nl.residuals.reshape(-1, 2) ** 2, -1)))),
            "iterations": nl.iterations,
        },
    }
    options = {"sx": sx, "centre": centre if isinstance(centre, str) else list(map(float, C)), "full": full}
    if full:
        lens = RADIAL_CORRECTION
        free = np.array([True, True, True, True, False, True])
        ties = []
        if mode == "2d":
            free[0] = False
            ties = [(0, 1, sxv)]
        if mode == "2d":  # (fx moves with fy: not "fixed"; its std is the tie's, sx std(fy))
            options["estimated_by"] = {"fx": "tied: fx = sx fy, sx given"}
        sol = known_plane_bundle(obs, lens, params, free, ties, cam_from_world, max_iterations=max_iterations)
        return bundle_result(obs, sol, method="tsai", init=init, options=options)
    cam = Camera("radial_correction", params, obs.image_size)
    res = [cam.project(cam_from_world.apply(X)) - v.image_points for v, X in zip(obs.views, world)]
    n_unknowns = (9 if mode == "3d" else 8) + (2 if centre == "lenz-tsai" else 0)
    searched = isinstance(centre, str) and centre == "lenz-tsai"
    sq = float(np.sum(np.concatenate(res) ** 2))
    sigma = np.sqrt(sq / max(2 * len(uv) - n_unknowns, 1))
    uv_model = cam.project(cam_from_world.apply(Xw))
    # the std of every stage's estimate, propagated through the later stages (the LM's own covariance is
    # conditional on the centre and the RAC stage), linearised at the fitted model's noise-free points (at
    # the measured points the centre's derivative is made of the noise itself)
    centre_ok = True
    if searched:
        centre_std = centre_std_at_model(C, Xk, uv_model, sigma, mode=mode, sx=sx)
        centre_ok = bool(np.all(np.isfinite(centre_std)))  # (inf: the centre's derivative vanishes, no distortion)
    if centre_ok:
        D = stage_jacobian(C, Xk, uv_model, nl.x, mode=mode, sx=sx, centre_searched=searched).reshape(5, -1)
        cov5 = sigma**2 * (D @ D.T)
    else:  # the later stages rest on a centre the data do not determine: their std is unbounded too
        cov5 = np.full((5, 5), np.inf)
    s5 = np.sqrt(np.diag(cov5))
    if searched:
        if centre_ok:
            centre_std = s5[2:4]
        init["rac"]["centre_std_lm"] = init["rac"]["centre_std"]
        init["rac"]["centre_std"] = [float(v) if np.isfinite(v) else None for v in centre_std]
        warn = centre_warnings(cam, centre_std, rac.rms, float(np.sqrt(np.mean(np.sum(np.concatenate(res) ** 2, -1)))),
                               uv)
    else:
        warn = []
    std = {"fx": float(s5[0]), "fy": float(s5[1]), "cx": float(centre_std[0]), "cy": float(centre_std[1]),
           "skew": 0.0, "k1p": float(s5[4])}
    cov = cov5[np.ix_([1, 4], [1, 4])]
    init["nonlinear"]["std_conditional"] = init["nonlinear"].pop("std")
    options["std"] = ("fx, fy, cx, cy, k1p propagated through the three stages (centre search, RAC, the (f, Tz, "
                      "kappa1) LM), linearised at the fitted model's image points; pose std not available (NaN)")
    options["estimated_by"] = {"fx": "RAC s_x times f" if mode == "3d" else "tied: fx = sx fy, sx given"}
    if searched:
        options["estimated_by"] |= {"cx": "centre search", "cy": "centre search"}
    result = linear_result(
        obs,
        cam,
        cam_from_world,
        res,
        method="tsai",
        n_unknowns=n_unknowns,
        init=init,
        options=options,
        std=std,
        free_names=["fy", "k1p"],
        covariance=cov,
        iterations=nl.iterations,
        converged=nl.converged,
        stop_reason=nl.stop_reason,
    )
    if warn:  # (the general principal-point advice, views tilted about an axis, is not Tsai's remedy)
        result.warnings = quality_warnings(cam, std | {"cx": 0.0, "cy": 0.0}, result.rms, points=uv,
                                           method="tsai") + warn
    return result
