"""Do the views scatter as much as the reported standard deviations allow? (docs/weak_data.md,
"Standard deviations on real data").

The reported standard deviations are the formal ones, ``sigma0^2 (J^T J)^-1``: right when the
corner errors are independent. Real corner errors are not (detector bias, lens or board errors
the model does not describe): they are correlated between the points of a view, and the
estimates then move from view to view many times more than the formal standard deviations say
(2-7x on the real data sets of docs/weak_data.md). This module measures that scatter from the
views themselves, without a second solve: over the views of one camera (:func:`view_scatter`), or
over the frames of a rig, each frame's views of all cameras together (:func:`frame_scatter`; the
single camera's views are its frames, the same computation).

The measure is the cluster-robust ("sandwich") variance with the views as clusters, the
linearised delete-one-view jackknife (Liang & Zeger 1986; the infinitesimal jackknife): with
``A = (J^T J)^-1`` of the reduced parameters (the view poses eliminated), ``g_v`` the gradient
``J_v^T r_v`` of view v with its pose profiled out and ``S_v`` its part of the reduced normal
matrix, the change of the estimate when view v is left out is about ``A g_v``, and

    robust variance of parameter j   = sum_v (A g_v)_j^2
    its expectation for independent  = sigma0^2 sum_v w_vj,
    errors of equal variance           w_vj = (A S_v A - A S_v A S_v A)_jj

(the second term is the view's leverage: its own residuals are smaller than its errors). The
ratio ``R_j`` of the two is about 1 for independent errors. It is a weighted sum of ``chi^2_1``
terms divided by its mean, whose tail is set by the views of largest weight: it is
approximated by ``a chi^2(h) + b`` with the first three cumulants matched (Pearson's
three-moment approximation; ``h = c2^3 / c3^2``, ``a = c3 / c2``, ``b = c1 - a h`` with
``c_k = sum_v w_vj^k``; the two-moment Satterthwaite one gave 1.5 % false alarms at a nominal
0.1 % on 20 synthetic views). Independence is rejected when
one parameter's ``R_j`` is beyond its ``1 - ALPHA / p`` quantile (Bonferroni over the ``p``
camera parameters); ``sqrt(R_j)`` is then the factor by which its reported standard deviation is
too small. The per-view gradients and Gram blocks are those of the bundle's last linearisation
(:meth:`~planecal.solvers.bundle.BundleProblem.linearize`), so the check costs a few small
matrix products per view, not a Jacobian.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["ALPHA", "FACTOR_WARNING", "ViewScatter", "frame_scatter", "view_scatter", "view_scatter_warning"]

ALPHA = 1e-3
"""False-alarm probability of the test over all camera parameters (for independent errors)."""
FACTOR_WARNING = 1.5
"""Smallest factor (robust / reported standard deviation) that gets a warning when the test
rejects independence: below it the reported standard deviations are about right."""


@dataclass
class ViewScatter:
    """Outcome of :func:`view_scatter` for the free camera parameters.

    Attributes
    ----------
    names
        Parameter names (``fx``, ``k1``, ...), the order of the arrays.
    factor
        ``sqrt(R_j)``: the scatter over views (robust standard deviation) divided by the
        reported standard deviation; about 1 for independent corner errors.
    dof
        Effective number of views behind each ``R_j`` (the degrees of freedom of the
        three-moment chi-square approximation of its distribution).
    p_value
        Probability of an ``R_j`` at least this large for independent errors.
    rejected
        True where ``p_value < ALPHA / len(names)``.
    threshold
        The factor beyond which independence is rejected, per parameter.
    """

    names: list[str]
    factor: np.ndarray
    dof: np.ndarray
    p_value: np.ndarray
    rejected: np.ndarray
    threshold: np.ndarray


def view_scatter(sol, names: list[str]) -> ViewScatter | None:
    """The scatter over views of a one-camera :class:`~planecal.solvers.bundle.BundleSolution`.

    ``names``: the names of the camera's free parameters (the first reduced columns). None
    where the check does not apply: a refined board (its points are shared by the views), a
    fixed camera, fewer than 3 views, no sigma0 or a singular system.
    """
    problem = sol.problem
    if len(problem.cameras) != 1 or not len(names):
        return None
    return frame_scatter(sol, list(names), problem.cam_cols[0][: len(names)])


def frame_scatter(sol, names: list[str], cols: np.ndarray) -> ViewScatter | None:
    """The scatter over frames of a :class:`~planecal.solvers.bundle.BundleSolution` of any
    number of cameras, for its reduced parameters ``cols`` (named ``names``).

    The clusters are the frames (one board pose each): leaving a frame out removes the views of
    every camera that saw it, whose residuals share that pose (and, for a rig, the board's
    position errors). A single camera's frames are its views. ``cols`` index the reduced
    parameters (cameras' intrinsics and extrinsics; not board points). None where the check
    does not apply (see :func:`view_scatter`; with fewer than 3 frames too).
    """
    problem = sol.problem
    terms = getattr(sol.lm.system, "view_terms", None)
    s0 = float(sol.sigma0)
    cols = np.asarray(cols, dtype=np.int64)
    if (terms is None or problem.board_free or len(cols) == 0 or not sol.rank_ok or not np.isfinite(s0)
            or s0 <= 0 or len(np.unique(problem.vf)) < 3):
        return None
    n_r = problem.n_r
    A = sol.cov_r[:n_r, :n_r] / s0**2
    if not np.all(np.isfinite(A)):
        return None
    # every view: its frame, camera and terms (Gram block G over [camera columns cc, frame pose], gradient)
    rows: list[tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []  # (c, fv, cc, G, gv)
    for c, sl, ncc, G, gv in terms:
        cc = np.concatenate([problem.cam_cols[c]] + ([problem.ext_cols[c]] if problem.ext_cols[c] is not None
                                                     else []))[:ncc]
        rows.append((c, problem._cam[c]["fv"][sl], cc, G, gv))
    n_f = int(problem.n_frames)
    seen = np.zeros((len(problem.cameras), n_f), dtype=bool)
    for c, fv, *_ in rows:
        seen[c, fv] = True
    if len(seen) <= 62:  # (each frame's set of cameras as the bits of one integer: a 1-D unique)
        _, first, group = np.unique(seen.T.astype(np.int64) @ (1 << np.arange(len(seen), dtype=np.int64)),
                                    return_index=True, return_inverse=True)
        patterns = seen.T[first]
    else:
        patterns, group = np.unique(seen.T, axis=0, return_inverse=True)
    group = np.asarray(group).reshape(-1)
    ds, ws = [], []
    for k, pattern in enumerate(patterns):  # frames seen by the same cameras share their columns
        cams = np.flatnonzero(pattern)
        parts = [r for r in rows if r[0] in cams]
        if not parts:
            continue
        sup = np.unique(np.concatenate([r[2] for r in parts]))
        if not len(sup):  # (cameras with nothing estimated, e.g. the reference of known intrinsics: no influence)
            continue
        frames = np.flatnonzero(group == k)
        for at in range(0, len(frames), _FRAMES_PER_BLOCK):  # (bounded memory: Fg m^2 per array)
            out = _pattern_terms(A, cols, sup, frames[at: at + _FRAMES_PER_BLOCK], parts, n_f, n_r,
                                 problem.frames_free)
            if out is None:
                return None
            ds.append(out[0])
            ws.append(out[1])
    if not ds:
        return None
    d, w = np.concatenate(ds), np.maximum(np.concatenate(ws), 0.0)
    c1, c2, c3 = w.sum(0), np.sum(w**2, 0), np.sum(w**3, 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.sum(d**2, 0) / (s0**2 * c1)
        scale, dof = c3 / c2, c2**3 / c3**2
        shift = c1 - scale * dof
    ok = np.isfinite(ratio) & np.isfinite(dof) & (dof > 0) & (c1 > 0)
    if not ok.any():
        return None
    names = [n for n, k in zip(names, ok) if k]
    ratio, dof, scale, shift, c1 = ratio[ok], dof[ok], scale[ok], shift[ok], c1[ok]
    p = chi2_sf(np.maximum(ratio * c1 - shift, 0.0) / scale, dof)
    threshold = np.sqrt((scale * chi2_isf(ALPHA / len(names), dof) + shift) / c1)
    factor = np.sqrt(ratio)
    return ViewScatter(names, factor, dof, p, factor > threshold, threshold)


#: Frames of one visibility pattern handled at once by :func:`frame_scatter` (its arrays hold
#: ``m^2`` numbers per frame, m the columns of the cameras that see it: 8 cameras of 15 columns,
#: 64 frames, 7 MB each).
_FRAMES_PER_BLOCK = 64


def _pattern_terms(A, cols, sup, frames, parts, n_f: int, n_r: int, frames_free: bool):
    """For :func:`frame_scatter`: of frames ``frames`` (seen by the same cameras, whose reduced
    columns are ``sup``), the linearised change ``d (F, p)`` of the parameters ``cols`` when each is
    left out and the weights ``w (F, p)`` of its expectation (module docstring). None: a frame
    pose the frame's views do not determine."""
    m, Fg = len(sup), len(frames)
    where = -np.ones(n_f, dtype=np.int64)
    where[frames] = np.arange(Fg)
    pos = np.searchsorted(sup, np.arange(n_r))
    ne = 6 if frames_free else 0
    Srr, gr = np.zeros((Fg, m, m)), np.zeros((Fg, m))
    Hre, Hee, ge = np.zeros((Fg, m, ne)), np.zeros((Fg, ne, ne)), np.zeros((Fg, ne))
    for _c, fv, cc, G, gv in parts:
        i = where[fv]
        keep = i >= 0
        if not keep.any():
            continue
        i, Gk, gk = i[keep], G[keep], gv[keep]
        ncc = len(cc)
        pc = pos[cc]
        if len(parts) == 1 and ncc == m and len(i) == Fg and np.array_equal(i, np.arange(Fg)):
            Srr, gr = Gk[:, :m, :m].copy(), gk[:, :m].copy()  # (a single camera: its views in order)
            if ne:
                Hre, Hee, ge = Gk[:, :m, m:], Gk[:, m:, m:], gk[:, m:]
            continue
        # (a camera sees a frame once: its rows of one chunk go to distinct frames)
        Srr[np.ix_(i, pc, pc)] += Gk[:, :ncc, :ncc]
        gr[i[:, None], pc[None, :]] += gk[:, :ncc]
        if ne:
            Hre[i[:, None], pc[None, :], :] += Gk[:, :ncc, ncc:]
            Hee[i] += Gk[:, ncc:, ncc:]
            ge[i] += gk[:, ncc:]
    if ne:  # the frame's pose eliminated (its gradient is ~0 at the optimum)
        try:
            X = np.linalg.solve(Hee, np.concatenate([np.swapaxes(Hre, 1, 2), ge[:, :, None]], 2))
        except np.linalg.LinAlgError:
            return None
        Srr = Srr - Hre @ X[..., :m]  # (inner dimension 6: a stacked matmul is cheap here)
        gr = gr - (Hre @ X[..., m:])[..., 0]
    As = A[np.ix_(cols, sup)]  # (p, m)
    Ass = A[np.ix_(sup, sup)]
    d = gr @ As.T  # (Fg, p)
    # U_f = A_s S_f (p, m): (A S A)_jj = U_f[j] . A_s[j], (A S A S A)_jj = U_f[j] . (U_f A_ss)[j], each
    # over all frames as one plain matrix product (a stacked matmul is not BLAS)
    U = (Srr.reshape(Fg * m, m) @ As.T).reshape(Fg, m, -1).transpose(0, 2, 1).copy()
    W = (U.reshape(-1, m) @ Ass).reshape(U.shape)
    return d, np.sum(U * (As[None] - W), -1)


# The chi-square tail by the Wilson-Hilferty cube-root transformation (Wilson & Hilferty 1931):
# (X / k)^(1/3) is nearly normal, mean 1 - 2 / (9k), variance 2 / (9k). In numpy, not scipy.special:
# importing scipy.special costs 0.2-0.3 s of every calibration's start (tests/cli/test_main.py). Its
# quantile at the tails used here (2e-5 .. 1e-3) is within 5 % of the exact one at 3 degrees of
# freedom and within 0.5 % from 30 on (tests/solvers/test_view_scatter.py), above it at small k
# (a test slightly more conservative than its nominal level there).


def chi2_sf(x, k):
    """``P(X > x)`` for ``X ~ chi^2(k)`` (arrays; Wilson-Hilferty)."""
    x, k = np.asarray(x, dtype=np.float64), np.asarray(k, dtype=np.float64)
    v = 2.0 / (9.0 * k)
    z = (np.cbrt(np.maximum(x, 0.0) / k) - (1.0 - v)) / np.sqrt(v)
    return 0.5 * np.array([math.erfc(t / math.sqrt(2.0)) for t in np.ravel(z)]).reshape(np.shape(z))


def chi2_isf(q: float, k):
    """The ``x`` with ``P(X > x) = q`` for ``X ~ chi^2(k)`` (``0 < q < 1``; Wilson-Hilferty)."""
    k = np.asarray(k, dtype=np.float64)
    v = 2.0 / (9.0 * k)
    return k * np.maximum(1.0 - v + _normal_isf(q) * np.sqrt(v), 0.0) ** 3


def _normal_isf(q: float) -> float:
    """The ``z`` with ``P(Z > z) = q`` for a standard normal ``Z`` (Newton's method on ``erfc``)."""
    z = math.sqrt(-2.0 * math.log(q)) if q < 0.5 else 0.0
    for _ in range(50):
        f = 0.5 * math.erfc(z / math.sqrt(2.0)) - q
        step = f / (math.exp(-0.5 * z * z) / math.sqrt(2.0 * math.pi))  # (d/dz of P(Z > z) is -phi(z))
        z += step
        if abs(step) < 1e-14 * max(1.0, abs(z)):
            break
    return z


def view_scatter_warning(vs: ViewScatter | None, *, where: str = "", more_terms: bool = True,
                         held: tuple[str, ...] | list[str] = (), clusters: str = "views") -> str | None:
    """The warning for a :class:`ViewScatter` that rejects independence with a factor of at
    least :data:`FACTOR_WARNING`, or None.

    ``more_terms``: the model has distortion terms that were not estimated (the advice names
    "more distortion terms" only then); ``held``: camera parameters held at given values (a
    held value that is not the camera's, e.g. a principal point off by 20 px, leaves residuals
    that move with each view's pose: correlated within views, the cause the advice then names);
    ``clusters``: what the estimates scatter over (``"frames"`` for a rig)."""
    if vs is None:
        return None
    big = vs.rejected & (vs.factor >= FACTOR_WARNING)
    if not big.any():
        return None
    order = np.argsort(-np.where(big, vs.factor, 0.0))[: min(int(big.sum()), 4)]
    worst = ", ".join(f"{vs.names[i]} {vs.factor[i]:.1f}x" for i in order)
    causes = []
    if held:
        causes.append(f"the held {', '.join(held)} (estimate them, or check where their values came from)")
    causes.append("a model that fits" + (" (more distortion terms)" if more_terms else " (a richer lens model)"))
    causes += ["a flatter or better-printed target", "a better corner detector"]
    return (f"{where}the standard deviations are likely too small: the estimates scatter over the {clusters} more than "
            f"independent corner errors allow (by {worst}, estimated from the views, p < {ALPHA:g}): the corner "
            "errors are correlated within views (detector bias, lens or board errors the model does not describe"
            + (", or held values that are not the camera's" if held else "") + "); "
            f"take the standard deviations as that many times larger, or reduce the cause: {', '.join(causes)}; "
            f"the parameters of calibrations from two halves of the {clusters} (`planecal show` of each) show the "
            "real scatter, which `planecal diff`'s projections hide where it is in the principal point (a common "
            "rotation is removed) (docs/weak_data.md, 'Standard deviations on real data')")
