"""Sub-pixel X-corner localisation and the X-corner test shared by every corner target.

An X-corner (where two dark and two light squares meet: chessboards, ChArUco boards, the
corner squares of an AprilGrid) is refined by fitting a model of the blurred junction to the
grey values around it (:func:`fit_xcorners`, the "edge-model fit" of ``docs/targets.md``
§ Corner refinement). The two edges through the corner are straight lines at angles
``theta1``, ``theta2`` through the corner ``c``; with ``d_i = n_i . (x - c)`` the signed
distance to line ``i`` (``n_i = (-sin theta_i, cos theta_i)``) the model is

    I(x) = m + A erf(d_1 / (sqrt(2) sigma)) erf(d_2 / (sqrt(2) sigma)),

which is the exact image of an ideal junction of perpendicular edges blurred by a Gaussian of
width ``sigma`` (the blurred step of each edge is an ``erf``, and the junction is their product
in the frame of the edges); under perspective the edges are not perpendicular, and the model is
then exact along the edges and near the corner, where the information is. The 7 parameters
``(cu, cv, theta1, theta2, m, A, log sigma)`` of all corners are fitted together by damped
Gauss-Newton (batched 7x7 normal equations, analytic Jacobian; the pixels in float32, see
:func:`_gauss_newton`) on the pixels of a window of
half size ``w`` — a fraction of the local square size, so the window holds only the four
squares meeting at the corner — with Gaussian weights. Unlike ``cv2.cornerSubPix``, which finds
the point where the gradients are orthogonal to the lines to it and is biased when blur
spreads the gradients of neighbouring edges into the window, the fit models the blur.

Pixel convention: grey value ``gray[v, u]`` is the sample at ``(u, v)``, ``(0, 0)`` the centre of
the top-left pixel (docs/conventions.md §1).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

__all__ = ["sample", "x_corner_harmonics", "x_corner_ok", "fit_xcorners", "subpix", "local_window"]

_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 40, 1e-3)
_SQRT2 = math.sqrt(2.0)
_TWO_OVER_SQRTPI = 2.0 / math.sqrt(math.pi)
#: erf(z) = 1 - t (a1 + a2 t + ... + a5 t^4) exp(-z^2), t = 1 / (1 + p z), z >= 0: Hastings'
#: approximation (Abramowitz & Stegun 7.1.26), absolute error below 1.5e-7 (max 1.39e-7)
_ERF_P = 0.3275911
_ERF_A = (0.254829592, -0.284496736, 1.421413741, -1.453152027, 1.061405429)


def _erf(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``erf(z)`` by the approximation above (absolute error < 1.5e-7) and ``exp(-z^2)``, in the
    dtype of ``z`` (float32 or float64).

    The edge model needs both (``d erf / dz = 2 / sqrt(pi) exp(-z^2)``); numpy has no ``erf``,
    and ``scipy.special`` costs a third of a second to import on the detection path. An error
    of 1.5e-7 of the contrast is 1e-5 of a grey level on an 8-bit image, four orders of
    magnitude below its quantisation: it moves a fitted corner by about 1e-7 px. The fit's
    Jacobian uses the exact derivative of ``erf``, which differs from the derivative of the
    approximation by less than 1e-5: a Gauss-Newton fixed point then moves by about 1e-5 of
    the corner's standard deviation (the gradient is off by that fraction of its noise).
    """
    f = z.dtype.type
    g = np.square(z)
    np.negative(g, out=g)
    np.exp(g, out=g)
    t = np.abs(z)
    t *= f(_ERF_P)
    t += f(1.0)
    np.reciprocal(t, out=t)
    a1, a2, a3, a4, a5 = (f(c) for c in _ERF_A)
    e = t * a5
    for c in (a4, a3, a2, a1):
        e += c
        e *= t
    e *= g  # erfc(|z|)
    np.subtract(f(1.0), e, out=e)
    np.copysign(e, z, out=e)
    return e, g


def sample(gray: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear grey values at pixels ``uv (..., 2)``; NaN outside the image."""
    h, w = gray.shape
    u, v = uv[..., 0], uv[..., 1]
    inside = (u >= 0) & (v >= 0) & (u <= w - 1) & (v <= h - 1)
    uc = np.clip(np.nan_to_num(u, nan=-1.0), 0, w - 1.000001)
    vc = np.clip(np.nan_to_num(v, nan=-1.0), 0, h - 1.000001)
    u0 = np.floor(uc).astype(np.intp)
    v0 = np.floor(vc).astype(np.intp)
    fu, fv = uc - u0, vc - v0
    val = (
        gray[v0, u0] * (1 - fu) * (1 - fv)
        + gray[v0, u0 + 1] * fu * (1 - fv)
        + gray[v0 + 1, u0] * (1 - fu) * fv
        + gray[v0 + 1, u0 + 1] * fu * fv
    )
    return np.where(inside, val, np.nan)


def x_corner_harmonics(gray: np.ndarray, uv: np.ndarray, ex: np.ndarray, ey: np.ndarray,
                       radii=(0.2, 0.3, 0.4)) -> np.ndarray:
    """First and second angular harmonic of the grey values around image points.

    Samples 16 directions on board-plane circles of ``radii`` squares (``ex``, ``ey`` (M, 2):
    image vectors of one square along board X and Y). An X-corner is point-symmetric (also
    under perspective, locally affine), so its first harmonic vanishes and the second is
    large; where the squares end at a board's edge the first harmonic is as large as the
    second. Returns (M, 2) ``[|h1|, |h2|]`` (NaN where a sample is outside the image).
    """
    th = np.arange(16) * (2 * np.pi / 16)
    rad = np.asarray(radii, dtype=np.float64)
    d = np.cos(th)[:, None, None] * ex[:, None, None, :] + np.sin(th)[:, None, None] * ey[:, None, None, :]
    pts = uv[:, None, None, :] + rad[None, None, :, None] * d  # (M, 16, R, 2)
    f = sample(gray, pts).mean(axis=2)  # (M, 16)
    h1 = np.abs((f * np.exp(-1j * th)).sum(axis=1))
    h2 = np.abs((f * np.exp(-2j * th)).sum(axis=1))
    return np.stack([h1, h2], axis=1)


def x_corner_ok(hh: np.ndarray, ref) -> np.ndarray:
    """Which ``[|h1|, |h2|]`` rows are X-corners: strong (``h2 > 0.4 ref``; ``ref`` a scalar or one
    per row) and point-symmetric (``h1 < 0.4 h2``). On the 26 OpenCV images every detected corner
    has ``h1 / h2 < 0.14`` and ``h2 > 0.69`` times the median."""
    return (hh[:, 1] > 0.4 * ref) & (hh[:, 0] < 0.4 * hh[:, 1])


def local_window(ex: np.ndarray, ey: np.ndarray, *, fraction: float = 0.25, lo: int = 2, hi: int = 15) -> np.ndarray:
    """Half window per corner: ``fraction`` of the shorter image side of its local square, in [lo, hi]."""
    side = np.minimum(np.linalg.norm(ex, axis=-1), np.linalg.norm(ey, axis=-1))
    side = np.where(np.isfinite(side), side, 4 * lo)
    return np.clip(np.round(fraction * side), lo, hi).astype(np.int64)


def subpix(gray: np.ndarray, uv: np.ndarray, window: int) -> np.ndarray:
    """``cv2.cornerSubPix`` with half window ``window``; a corner that leaves its window keeps its start."""
    start = np.ascontiguousarray(uv.reshape(-1, 1, 2), dtype=np.float32)
    ref = cv2.cornerSubPix(gray, start.copy(), (int(window), int(window)), (-1, -1), _SUBPIX_CRITERIA)
    ref = ref.reshape(-1, 2).astype(np.float64)
    moved = ~(np.linalg.norm(ref - uv, axis=1) <= window)
    ref[moved] = uv[moved]
    return ref


def _model(p: np.ndarray, x: np.ndarray, y: np.ndarray, jac: bool, dtype=np.float64, sw: np.ndarray | None = None):
    """Model values ``(N, P)`` and, with ``jac``, the Jacobian ``(N, 7, P)`` (one row per parameter).

    ``p (N, 7)`` the parameters (float64; the corner relative to the pixel offsets' origin),
    ``x, y (N, P)`` or ``(1, P)`` the pixel offsets; the per-pixel work is done in ``dtype``;
    ``sw (N, P)``, if given: every row of the Jacobian is multiplied by it (the square roots of
    the fit's weights; the model values are not).
    With ``z_i = d_i / (sqrt(2) sigma)``: ``df/dz_1 = A erf'(z_1) erf(z_2)``, and ``z_i`` depends on
    the corner through ``d_i``, on ``theta_i`` through ``n_i``, on ``log sigma`` as ``-z_i``.
    """
    f = dtype
    cu, cv, t1, t2, m, A, ls = (p[:, k : k + 1] for k in range(7))
    k = 1.0 / (_SQRT2 * np.exp(ls))
    S1, C1 = (np.sin(t1) * k).astype(f), (np.cos(t1) * k).astype(f)
    S2, C2 = (np.sin(t2) * k).astype(f), (np.cos(t2) * k).astype(f)
    dx = x - cu.astype(f)
    dy = y - cv.astype(f)
    tmp = np.empty(np.broadcast_shapes(dx.shape, dy.shape), f)
    z1 = C1 * dy
    z1 -= np.multiply(S1, dx, out=tmp)
    z2 = C2 * dy
    z2 -= np.multiply(S2, dx, out=tmp)
    E1, g1 = _erf(z1)
    E2, g2 = _erf(z2)
    J = np.empty(z1.shape[:1] + (7,) + z1.shape[1:], f) if jac else None
    E12 = np.multiply(E1, E2, out=J[:, 5] if jac else None)
    val = A.astype(f) * E12
    val += m.astype(f)
    if not jac:
        return val, None
    Ac = (A * _TWO_OVER_SQRTPI).astype(f)
    b1, b2 = g1, g2  # df/dz_1, df/dz_2 (in place), then times the weights' roots
    b1 *= E2
    b1 *= Ac
    b2 *= E1
    b2 *= Ac
    if sw is not None:
        b1 *= sw
        b2 *= sw
        J[:, 5] *= sw
        J[:, 4] = sw
    else:
        J[:, 4] = 1.0
    # dz_i/dcu = -n_iu = S_i, dz_i/dcv = -n_iv = -C_i (with the 1 / (sqrt(2) sigma) in S, C)
    np.multiply(b1, S1, out=J[:, 0])
    J[:, 0] += np.multiply(b2, S2, out=tmp)
    np.multiply(b1, -C1, out=J[:, 1])
    J[:, 1] -= np.multiply(b2, C2, out=tmp)
    for row, b, C, S in ((2, b1, C1, S1), (3, b2, C2, S2)):  # dz/dtheta = -(C dx + S dy)
        t = J[:, row]
        np.multiply(dx, -C, out=t)
        t -= np.multiply(S, dy, out=tmp)
        t *= b
    np.multiply(b1, z1, out=J[:, 6])
    J[:, 6] += np.multiply(b2, z2, out=tmp)
    np.negative(J[:, 6], out=J[:, 6])
    return val, J


def _normal_equations(p: np.ndarray, x: np.ndarray, y: np.ndarray, I: np.ndarray, sw: np.ndarray, dtype):
    """Weighted cost ``(N,)``, normal matrix ``H (N, 7, 7)`` and gradient ``g (N, 7)`` (float64) of
    the model at ``p``; ``sw (N, P)`` the square roots of the pixels' weights. The per-pixel
    products in ``dtype``, the cost summed in float64 (its changes near convergence are below
    float32's resolution of a sum of squares)."""
    val, J = _model(p, x, y, True, dtype, sw)
    r = np.subtract(I, val, out=val)
    r *= sw
    cost = np.einsum("np,np->n", r, r, dtype=np.float64)
    g = np.matmul(J, r[:, :, None])[..., 0].astype(np.float64)
    H = np.matmul(J, J.transpose(0, 2, 1)).astype(np.float64)  # BLAS on the transposed view
    return cost, H, g


#: the fit's stop: no corner coordinate moves by more than this (pixels) in a step; that step is
#: taken, and the corner is then within a fraction of it of the fixed point (the iteration
#: contracts by 0.1-0.2 per step on real images: on the 13 OpenCV left images at most 1.7e-4 px,
#: median 1.6e-5 px from the fit run to 1e-9 px, with 17 % fewer evaluations than stopping at
#: 1e-4 px without the last step, which left the corners up to 1.3e-4 px off)
_FINE_TOL = 1e-3
#: ... and the blur by less than this fraction (the change of log sigma)
_SIGMA_RTOL = 1e-3


def _gauss_newton(p: np.ndarray, x: np.ndarray, y: np.ndarray, I: np.ndarray, sw: np.ndarray,
                  log_sigma_max: np.ndarray, iterations: int, tol: float, dtype=np.float32) -> np.ndarray:
    """Damped Gauss-Newton on the weighted model residuals of every corner at once.

    ``p (N, 7)`` the start (the corner relative to the offsets' origin), ``x, y`` the pixel
    offsets ``(N, P)`` or ``(1, P)``, ``I, sw (N, P)`` the grey values and the square roots of
    the pixels' weights (all in ``dtype``), ``log_sigma_max (N,)`` the upper bound of each
    corner's ``log sigma`` (its own window's). A corner whose next step would move its position
    by less than ``tol`` px and its blur by less than ``_SIGMA_RTOL`` (relative) takes that step
    without evaluating the model there and leaves the batch, so every model evaluation but the first serves a step that
    matters; ``iterations`` bounds the steps.
    Returns the parameters (N, 7).

    The pixels are evaluated in float32 by default: the offsets are at most a few tens of
    pixels, the grey values 8-bit, so the model is computed to ~1e-5 grey levels, two orders
    below the noise of any image; sums (normal equations, cost) of at most ~1000 pixels keep
    a relative accuracy of ~1e-5, which affects the steps, not the fixed point, beyond ~1e-6 px.
    """
    p = p.copy()
    N = len(p)
    lam = np.full(N, 1e-3)
    cost, H, g = _normal_equations(p, x, y, I, sw, dtype)
    per_corner = x.shape[0] == N and N > 1
    active = np.arange(N)  # corners still moving: the others are left out of further iterations
    eye = np.eye(7)
    for _ in range(iterations):
        a = active
        full = len(a) == N
        Ha, ga, la = (H, g, lam) if full else (H[a], g[a], lam[a])
        diag = np.einsum("nii->ni", Ha)
        Am = Ha + (la[:, None] * (diag + 1e-9))[:, :, None] * eye
        try:
            step = np.linalg.solve(Am, ga[..., None])[..., 0]
        except np.linalg.LinAlgError:
            step = np.zeros_like(ga)
            for i in range(len(a)):
                step[i] = np.linalg.lstsq(Am[i], ga[i], rcond=None)[0]
        step = np.where(np.isfinite(step), step, 0.0)
        pn = p[a] + step
        pn[:, 6] = np.clip(pn[:, 6], math.log(0.15), log_sigma_max[a])
        moving = ~((np.abs(step[:, :2]).max(1) < tol) & (np.abs(pn[:, 6] - p[a, 6]) < _SIGMA_RTOL))
        if not moving.all():
            p[a[~moving]] = pn[~moving]  # the last step, below the stop: taken without evaluating it
            a, pn, la, full = a[moving], pn[moving], la[moving], False
            if not len(a):
                break
        if full:
            cn, Hn, gn = _normal_equations(pn, x, y, I, sw, dtype)
        else:
            xa, ya = (x[a], y[a]) if per_corner else (x, y)
            cn, Hn, gn = _normal_equations(pn, xa, ya, I[a], sw[a], dtype)
        better = cn < cost[a]
        b = a[better]
        p[b], H[b], g[b], cost[b] = pn[better], Hn[better], gn[better], cn[better]
        lam[a] = np.where(better, la * 0.3, la * 10.0)
        active = a
    return p


def _window_groups(w: np.ndarray, waste: float = 1.5) -> list[np.ndarray]:
    """Corners (indices) batched by half window ``w (N,)``: largest windows first, a smaller
    size joins the batch while the batch's pixels (every corner on the largest window of the
    batch, the others masked) stay within ``waste`` times the pixels of the corners' own windows.
    Fewer batches mean fewer passes of numpy calls; the result does not depend on the batching
    (every corner has its own window mask and weights)."""
    sizes, counts = np.unique(w, return_counts=True)
    groups, start = [], len(sizes) - 1
    while start >= 0:
        big, own, n, stop = (2 * sizes[start] + 1) ** 2, 0, 0, start
        while stop >= 0:
            own_next = own + counts[stop] * (2 * sizes[stop] + 1) ** 2
            if (n + counts[stop]) * big > waste * own_next:
                break
            own, n, stop = own_next, n + counts[stop], stop - 1
        groups.append(np.flatnonzero(np.isin(w, sizes[stop + 1 : start + 1])))
        start = stop
    return groups


def fit_xcorners(gray: np.ndarray, uv: np.ndarray, ex: np.ndarray, ey: np.ndarray, *,
                 window: np.ndarray | int | None = None, extent: float | None = None, iterations: int = 12):
    """Refine X-corners by fitting the blurred-junction model (module docstring).

    Parameters
    ----------
    gray
        (H, W) grey image (any real dtype).
    uv
        (N, 2) starting corners (pixels, within about a quarter square of the corner).
    ex, ey
        (N, 2) image vectors of one square along the board's X and Y at each corner (their
        directions start the edge angles, their lengths set the window).
    window
        Half window (pixels), scalar or (N,); default :func:`local_window` with a fraction of
        0.4 of the local square, at most 12 px. Ignored with ``extent``.
    extent
        If given, the pixels used are those of the parallelogram ``|a|, |b| <= extent`` around
        the start, ``(a, b)`` the pixel offset in units of ``ex``, ``ey`` (board-aligned: the
        clean junction of a ChArUco corner or an AprilGrid tag corner is such a region), its
        bounding box at most 12 px from the start.
    iterations
        Gauss-Newton iterations, at most.

    Returns
    -------
    uv_refined : (N, 2) float64
    ok : (N,) bool
        The fit converged to a junction within the window (others keep their start).
    sigma : (N,) float64
        The fitted blur (pixels), NaN where not ok.
    """
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    N = len(uv)
    if N == 0:
        return uv.copy(), np.zeros(0, bool), np.zeros(0)
    ex = np.asarray(ex, dtype=np.float64).reshape(-1, 2)
    ey = np.asarray(ey, dtype=np.float64).reshape(-1, 2)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):  # (judged just below)
        cross = np.abs(ex[:, 0] * ey[:, 1] - ex[:, 1] * ey[:, 0])
        sin = cross / (np.linalg.norm(ex, axis=1) * np.linalg.norm(ey, axis=1))
    usable = np.isfinite(uv).all(1) & np.isfinite(ex).all(1) & np.isfinite(ey).all(1) & (sin > 0.05)
    if not usable.all():
        # no start, or board axes that are not finite or (nearly) parallel (a local homography of
        # collinear points): no junction to fit there; the others are fitted as if alone
        out, ok, sig = uv.copy(), np.zeros(N, bool), np.full(N, np.nan)
        j = np.flatnonzero(usable)
        if len(j):
            wj = None if window is None else np.broadcast_to(np.asarray(window), (N,))[j]
            out[j], ok[j], sig[j] = fit_xcorners(gray, uv[j], ex[j], ey[j], window=wj, extent=extent,
                                                 iterations=iterations)
        return out, ok, sig
    M = np.stack([ex, ey], axis=2)  # (N, 2, 2): columns ex, ey
    if extent is not None and window is None:
        half = extent * (np.abs(ex) + np.abs(ey))  # bounding box of the parallelogram
        window = np.clip(np.ceil(half.max(1)), 2, 12).astype(np.int64)
    if window is None:
        window = local_window(ex, ey, fraction=0.4, lo=2, hi=12)
    w = np.broadcast_to(np.asarray(window, dtype=np.int64), (N,))
    groups = _window_groups(w)
    if len(groups) > 1:  # batches of similar windows: little work on the pixels of a larger window
        out, ok, sig = uv.copy(), np.zeros(N, bool), np.full(N, np.nan)
        for i in groups:
            out[i], ok[i], sig[i] = fit_xcorners(gray, uv[i], ex[i], ey[i], window=w[i], extent=extent,
                                                 iterations=iterations)
        return out, ok, sig
    W = int(w.max())
    off = np.arange(-W, W + 1, dtype=np.float32)
    oy, ox = (a.ravel() for a in np.meshgrid(off, off, indexing="ij"))  # (P,) pixel offsets
    h, wd = gray.shape
    base = np.where(np.isfinite(uv), np.round(uv), -1e6)  # a NaN start: no pixel, not ok
    bu, bv = base[:, 0:1], base[:, 1:2]
    # grey values by flat index; windows that reach beyond the image (or have no start) are clipped
    # to it, their pixels outside it get no weight
    border = np.flatnonzero(((bu - W < 0) | (bv - W < 0) | (bu + W > wd - 1) | (bv + W > h - 1))[:, 0])
    idx = (np.clip(bv, 0, h - 1) * wd + np.clip(bu, 0, wd - 1)).astype(np.intp) + (
        oy.astype(np.intp) * wd + ox.astype(np.intp))[None]
    inside = np.ones(idx.shape, bool)
    if len(border):
        Xb, Yb = bu[border] + ox[None], bv[border] + oy[None]
        inside[border] = (Xb >= 0) & (Yb >= 0) & (Xb <= wd - 1) & (Yb <= h - 1)
        idx[border] = (np.clip(Yb, 0, h - 1) * wd + np.clip(Xb, 0, wd - 1)).astype(np.intp)
    I = (gray.reshape(-1)[idx] if gray.flags.c_contiguous else gray[idx // wd, idx % wd]).astype(np.float32)
    inwin = np.maximum(np.abs(ox), np.abs(oy))[None] <= w[:, None]  # the square of half size w
    if extent is not None:
        with np.errstate(invalid="ignore", divide="ignore"):
            Minv = np.linalg.inv(M).astype(np.float32)
        rx = ox[None] + (base[:, 0:1] - uv[:, 0:1]).astype(np.float32)  # pixel offsets from the start
        ry = oy[None] + (base[:, 1:2] - uv[:, 1:2]).astype(np.float32)
        a_ = Minv[:, 0, 0:1] * rx + Minv[:, 0, 1:2] * ry  # (a, b): in units of ex, ey
        b_ = Minv[:, 1, 0:1] * rx + Minv[:, 1, 1:2] * ry
        inwin &= (np.abs(a_) <= extent) & (np.abs(b_) <= extent)
        wt = np.exp((np.square(a_) + np.square(b_)) * np.float32(-1.0 / (2.0 * (0.6 * extent) ** 2)))
    else:
        wt = np.exp((ox * ox + oy * oy)[None] * (-1.0 / (2.0 * (0.6 * w) ** 2)).astype(np.float32)[:, None])
    used = inside & inwin
    wt *= used

    # start: edge angles from the board axes (the edges run along X and Y); contrast from the quadrants
    t1 = np.arctan2(ex[:, 1], ex[:, 0])
    t2 = np.arctan2(ey[:, 1], ey[:, 0])
    p = np.zeros((N, 7))
    p[:, 0], p[:, 1], p[:, 2], p[:, 3] = uv[:, 0] - base[:, 0], uv[:, 1] - base[:, 1], t1, t2
    x_rel = ox[None] - p[:, 0:1].astype(np.float32)
    y_rel = oy[None] - p[:, 1:2].astype(np.float32)
    s1, c1, s2, c2 = (v.astype(np.float32)[:, None] for v in (np.sin(t1), np.cos(t1), np.sin(t2), np.cos(t2)))
    sgn = np.sign((c1 * y_rel - s1 * x_rel) * (c2 * y_rel - s2 * x_rel))
    wsum = np.maximum(wt.sum(1, dtype=np.float64), 1e-12)
    p[:, 4] = np.einsum("np,np->n", wt, I, dtype=np.float64) / wsum
    ws = wt * sgn
    p[:, 5] = (np.einsum("np,np->n", ws, I, dtype=np.float64) - p[:, 4] * ws.sum(1, dtype=np.float64)) / np.maximum(
        np.abs(ws).sum(1, dtype=np.float64), 1e-12)
    p[:, 6] = 0.0
    # the fit works on offsets from each corner's pixel ``base`` (small numbers: float32 holds them
    # to 1e-6 px); pixels of zero weight (outside a parallelogram or the image) are left out
    xs, ys = ox[None], oy[None]
    n_used = used.sum(1)
    K = int(n_used.max())
    if K < 0.85 * used.shape[1]:
        keep = np.argsort(~used, axis=1, kind="stable")[:, :K]  # each corner's pixels, in order
        xs, ys = ox[keep], oy[keep]
        I, wt = np.take_along_axis(I, keep, 1), np.take_along_axis(wt, keep, 1)
    p = _gauss_newton(p, xs, ys, I, np.sqrt(wt), np.log(0.5 * w + 1.0), iterations, _FINE_TOL)
    out = p[:, :2] + base
    moved = np.abs(out - uv).max(1)
    ang = np.abs(np.sin(p[:, 2] - p[:, 3]))
    sigma = np.exp(p[:, 6])
    ok = np.isfinite(out).all(1) & (moved <= 0.5 * w + 1.0) & (ang > 0.2) & (np.abs(p[:, 5]) > 1e-6)
    n_win = inwin.sum(1)
    ok &= (n_used >= 0.75 * n_win) & (n_win >= 12)
    out[~ok] = uv[~ok]
    return out, ok, np.where(ok, sigma, np.nan)
