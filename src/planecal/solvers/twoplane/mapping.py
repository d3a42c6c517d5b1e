"""n-th order projective mappings between the image and a plane (Wei & Ma 1994, eqs. 5-8, 10-14).

docs/methods/twoplane.md §1. A mapping of order ``n`` (1, 2 or 3) sends a 2-D source point
``s`` to the destination point::

    rho (x, y, 1)^T = A shat(s),     shat = (s_u^3, s_u^2 s_v, s_u s_v^2, s_v^3, s_u^2, s_u s_v, s_v^2, s_u, s_v, 1)

(eq. 7 for n = 3; the n = 2 and n = 1 monomial vectors are the suffixes of length 6 and 3).
``A`` is 3 x m with ``m = (n+1)(n+2)/2``; the denominator is a full n-th order polynomial
(``0 <= i+j <= n``: the OCR'd eq. 11 drops the constant term, docs/methods/twoplane.md §1). The back-projection maps the
image to a calibration plane (``A``, ``B``), the projection maps a plane to the image
(``Abar``, ``Bbar``, eq. 12).

Representation: :class:`RationalMap` keeps the source similarity ``T_src`` (docs/methods/twoplane.md §1.1, Hartley
normalisation) and the coefficients acting on the monomials of the *normalised* source point,
with the output in destination units (mm or pixels). :meth:`RationalMap.expanded` gives the
coefficients on the raw monomials, as printed in the paper.

Estimation (:func:`fit_rational_map`, docs/methods/twoplane.md §1.1): normalised linear DLT of the 1st-order mapping,
embedded into the n-th order matrix (zero coefficients for the monomials of order > 1), then
Levenberg-Marquardt on the destination-space residual with analytic Jacobians and the scale
gauge ``||A||_F = 1`` (LM on the unit sphere). The n-th order linear system itself
(:func:`linear_rational_fit`) is not used as a start: for n >= 2 it is (nearly) singular by the
common-factor gauge (docs/methods/twoplane.md §1.1, step 4) and may put a pole inside the image. After fitting, the
denominator is evaluated on a dense grid over the working region and the fit is rejected if it
changes sign (:func:`check_no_pole`).
"""

from __future__ import annotations

from dataclasses import dataclass
from math import comb

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from ..._errors import DegenerateGeometryError, FileFormatError, InputError
from ...geometry.normalise import apply_similarity, similarity_normaliser
from ...optim.dense import dense_system
from ...optim.lm import LMOptions, SchurSystem, levenberg_marquardt

__all__ = [
    "ORDERS",
    "n_monomials",
    "monomial_exponents",
    "monomial_names",
    "monomials",
    "similarity_normaliser",
    "RationalMap",
    "MapFit",
    "ValidRegion",
    "linear_rational_fit",
    "fit_rational_map",
    "check_no_pole",
    "min_points",
]

ORDERS = (1, 2, 3)


def _check_order(order) -> int:
    if order not in ORDERS:
        raise InputError(f"mapping order must be 1, 2 or 3, got {order!r}")
    return int(order)


def n_monomials(order: int) -> int:
    """``m = (n+1)(n+2)/2``: 3, 6 or 10 monomials."""
    n = _check_order(order)
    return (n + 1) * (n + 2) // 2


def min_points(order: int) -> int:
    """Minimum number of points of one mapping: ``ceil((3m - 1)/2)`` = 4, 9, 15 (docs/methods/twoplane.md §1)."""
    return (3 * n_monomials(order)) // 2


def monomial_exponents(order: int) -> np.ndarray:
    """(m, 2) exponents ``(i, j)`` of ``u^i v^j`` in the order of eq. 7 (highest degree first)."""
    n = _check_order(order)
    return np.array([(i, d - i) for d in range(n, -1, -1) for i in range(d, -1, -1)], dtype=np.int64)


def monomial_names(order: int, x: str = "u", y: str = "v") -> list[str]:
    """Readable names of the monomials (``u^3``, ``u^2 v``, ..., ``1``)."""
    out = []
    for i, j in monomial_exponents(order):
        parts = [p for p, e in ((x, i), (y, j)) if e]
        names = [f"{p}^{e}" if e > 1 else p for p, e in zip(parts, [e for e in (i, j) if e])]
        out.append(" ".join(names) if names else "1")
    return out


def monomials(points: np.ndarray, order: int) -> np.ndarray:
    """Monomial vectors ``uhat`` of points ``(..., 2)``: ``(..., m)`` (eq. 7 ordering)."""
    exps = monomial_exponents(order)
    p = np.asarray(points, dtype=np.float64)
    u, v = p[..., 0], p[..., 1]
    pu = [np.ones_like(u), u]
    pv = [np.ones_like(v), v]
    for _ in range(2, order + 1):
        pu.append(pu[-1] * u)
        pv.append(pv[-1] * v)
    return np.stack([pu[i] * pv[j] for i, j in exps], -1)


def _monomial_transform(T: np.ndarray, order: int) -> np.ndarray:
    """L (m, m) with ``uhat(T x) = L uhat(x)`` for a similarity ``T`` without rotation."""
    s, a, b = T[0, 0], T[0, 2], T[1, 2]
    exps = monomial_exponents(order)
    index = {(int(i), int(j)): k for k, (i, j) in enumerate(exps)}
    L = np.zeros((len(exps), len(exps)))
    for k, (i, j) in enumerate(exps):
        for p in range(i + 1):
            cu = comb(int(i), p) * s**p * a ** (i - p)
            for q in range(j + 1):
                L[k, index[(p, q)]] += cu * comb(int(j), q) * s**q * b ** (j - q)
    return L


@dataclass
class RationalMap:
    """An n-th order projective mapping ``rho (x, y, 1)^T = coef shat(T_src s)`` (eqs. 5-8, 12).

    Attributes
    ----------
    order
        1, 2 or 3.
    src_transform
        (3, 3) source similarity (Hartley normaliser); the monomials are built from
        ``T_src (s, 1)``.
    coef
        (3, m) coefficients; the output ``(x, y)`` is in destination units (mm on a plane,
        pixels in the image). Unit Frobenius norm; the sign makes the denominator positive
        over the working region.
    """

    order: int
    src_transform: np.ndarray
    coef: np.ndarray

    def __post_init__(self) -> None:
        self.order = _check_order(self.order)
        self.src_transform = np.asarray(self.src_transform, dtype=np.float64).reshape(3, 3)
        self.coef = np.asarray(self.coef, dtype=np.float64).reshape(3, n_monomials(self.order))

    @property
    def n_monomials(self) -> int:
        return n_monomials(self.order)

    def source_monomials(self, points) -> np.ndarray:
        """``shat(T_src s)`` of source points ``(..., 2)``: ``(..., m)``."""
        return monomials(apply_similarity(self.src_transform, np.asarray(points, dtype=np.float64)), self.order)

    def homogeneous(self, points) -> np.ndarray:
        """Homogeneous destination points ``coef shat`` ``(..., 3)`` of source points ``(..., 2)``."""
        return self.source_monomials(points) @ self.coef.T

    def denominator(self, points) -> np.ndarray:
        """The denominator ``a3 . shat`` ``(...)`` (positive over the working region)."""
        return self.source_monomials(points) @ self.coef[2]

    def __call__(self, points) -> np.ndarray:
        """Destination points ``(..., 2)``; NaN where the denominator is 0."""
        y = self.homogeneous(points)
        w = y[..., 2:3]
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(w != 0, y[..., :2] / np.where(w != 0, w, 1.0), np.nan)

    def expanded(self) -> np.ndarray:
        """(3, m) coefficients on the raw monomials ``uhat(s)`` (the paper's ``a_ij^(k)``, eq. 8).

        Badly conditioned for n >= 2 in pixel units; for display and comparison only.
        """
        return self.coef @ _monomial_transform(self.src_transform, self.order)

    def then(self, H: np.ndarray) -> RationalMap:
        """The mapping followed by a homography ``H`` (3x3) of the destination: ``H coef``."""
        c = np.asarray(H, dtype=np.float64) @ self.coef
        return RationalMap(self.order, self.src_transform, c / np.linalg.norm(c))

    def to_dict(self) -> dict:
        return {
            "order": self.order,
            "monomials": monomial_names(self.order, "s_u", "s_v"),
            "src_transform": self.src_transform.tolist(),
            "coefficients": self.coef.tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict, where: str = "mapping") -> RationalMap:
        if not isinstance(d, dict):
            raise FileFormatError(f"{where}: a mapping must be an object")
        for key in ("order", "src_transform", "coefficients"):
            if key not in d:
                raise FileFormatError(f"{where}: missing field {key!r}")
        try:
            order = int(d["order"])
            m = n_monomials(order)
            T = np.asarray(d["src_transform"], dtype=np.float64)
            c = np.asarray(d["coefficients"], dtype=np.float64)
        except (TypeError, ValueError, InputError) as exc:
            raise FileFormatError(f"{where}: invalid mapping ({exc})") from None
        if T.shape != (3, 3) or c.shape != (3, m):
            raise FileFormatError(
                f"{where}: expected src_transform 3x3 and coefficients 3x{m} for order {order}, "
                f"got {T.shape} and {c.shape}"
            )
        if not (np.all(np.isfinite(T)) and np.all(np.isfinite(c))):
            raise FileFormatError(f"{where}: non-finite mapping coefficients")
        return cls(order, T, c)


# ----------------------------------------------------------------------------- region
@dataclass
class ValidRegion:
    """A region of a 2-D domain: the intersection of convex polygons.

    Attributes
    ----------
    polygons
        List of (K, 2) vertex arrays of convex polygons in counter-clockwise order (for the
        image: pixels; for a plane: mm). A point is inside when it is inside every polygon.
    """

    polygons: list[np.ndarray]

    def __post_init__(self) -> None:
        self.polygons = [np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in self.polygons]
        if not self.polygons or any(len(p) < 3 for p in self.polygons):
            raise InputError("a valid region needs at least one polygon with 3 or more vertices")

    @classmethod
    def hull(cls, *point_sets: np.ndarray) -> ValidRegion:
        """Region = the convex hull of each point set, intersected (one polygon per set)."""
        polys = []
        for pts in point_sets:
            pts = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
            try:
                h = ConvexHull(pts)
            except (QhullError, ValueError):
                raise DegenerateGeometryError(
                    "the calibration points are collinear: they do not cover a 2-D region",
                    hint="use points that span two directions",
                ) from None
            polys.append(pts[h.vertices])  # counter-clockwise for 2-D input
        return cls(polys)

    @property
    def scale(self) -> float:
        allp = np.concatenate(self.polygons)
        return float(np.max(np.ptp(allp, axis=0)))

    def contains(self, points, margin: float = 0.0) -> np.ndarray:
        """Boolean mask ``(...)`` of points ``(..., 2)`` inside the region (grown by ``margin``).

        Points on the boundary are inside (relative tolerance 1e-9 of the region size); NaN
        points are outside.
        """
        p = np.asarray(points, dtype=np.float64)
        inside = np.all(np.isfinite(p), axis=-1)
        tol = margin + 1e-9 * self.scale
        for poly in self.polygons:
            a = poly
            e = np.roll(poly, -1, axis=0) - poly  # (K, 2) edges
            ln = np.hypot(e[:, 0], e[:, 1])
            rel = p[..., None, :] - a  # (..., K, 2)
            cross = (e[:, 0] * rel[..., 1] - e[:, 1] * rel[..., 0]) / ln
            with np.errstate(invalid="ignore"):
                inside &= np.all(cross >= -tol, axis=-1)
        return inside

    def grid(self, n: int = 40) -> np.ndarray:
        """Points of an ``n x n`` grid over the bounding box that lie inside, plus the vertices."""
        allp = np.concatenate(self.polygons)
        lo, hi = allp.min(0), allp.max(0)
        gu, gv = np.meshgrid(np.linspace(lo[0], hi[0], n), np.linspace(lo[1], hi[1], n))
        g = np.stack([gu.ravel(), gv.ravel()], -1)
        verts = allp[self.contains(allp)]
        return np.concatenate([g[self.contains(g)], verts])

    def to_dict(self) -> list:
        return [p.tolist() for p in self.polygons]

    @classmethod
    def from_dict(cls, d, where: str = "region") -> ValidRegion:
        try:
            return cls([np.asarray(p, dtype=np.float64) for p in d])
        except (TypeError, ValueError, InputError) as exc:
            raise FileFormatError(f"{where}: invalid region ({exc})") from None


#: Grid size of the pole test (:func:`check_no_pole`) and of the LM's pole barrier (:func:`pole_barrier`).
POLE_GRID = 60


def check_no_pole(mapping: RationalMap, region: ValidRegion, what: str, *, n: int = POLE_GRID) -> None:
    """Reject a mapping whose denominator changes sign (or vanishes) over ``region`` (docs/methods/twoplane.md §1.1).

    Raises
    ------
    DegenerateGeometryError
        Naming ``what`` (e.g. "the 2nd-order back-projection to plane 'Dis36'").
    """
    den = mapping.denominator(region.grid(n))
    scale = np.max(np.abs(den))
    if not np.all(np.isfinite(den)) or scale == 0 or np.min(den) <= 1e-12 * scale:
        raise DegenerateGeometryError(
            f"{what} has a pole inside the region covered by the calibration points "
            f"(its denominator changes sign: min {np.min(den):.3g}, max {np.max(den):.3g})",
            hint="the fit cannot bring a pole into the region (pole_barrier), so its 1st-order start, a "
            "homography, had it: the points straddle its vanishing line; check that each image point is matched "
            "with its own board point, and that the plane is not seen nearly edge-on",
        )


#: The LM of a mapping keeps its denominator above this fraction of its largest value over the grid of
#: :func:`check_no_pole` (docs/methods/twoplane.md §1.1, step 3), or above a tenth of the start's ratio to the
#: power of the order if that is smaller (a cubic projection of a steeply inclined plane: the denominator
#: of the exact map is the cube of the homography's).
POLE_BARRIER = 1e-3


def _den_ratio(den: np.ndarray) -> float:
    """``min/max`` of a denominator over a grid, its sign taken from the grid's majority."""
    if np.sum(den > 0) * 2 < len(den):
        den = -den
    top = np.max(den)
    return float(np.min(den) / top) if top > 0 else -np.inf


def pole_barrier(grid_monomials: np.ndarray, denominators, start: list[np.ndarray], order: int):
    """``feasible(blocks)`` for :func:`run_sphere_lm`: True while no denominator of the mappings comes near
    a sign change over a grid (docs/methods/twoplane.md §1.1, step 3); None if the start has a pole there.

    ``grid_monomials`` (G, m): the normalised source monomials of the grid of :func:`check_no_pole`;
    ``denominators(blocks) -> [(m,) rows]``: the denominator row of each mapping; ``start``: the LM's start
    blocks. Each denominator's ``min/max`` over the grid stays above ``min(POLE_BARRIER, 0.1 r0^order)``,
    ``r0`` its start's. Without it, order 3 on noisy data put a pole between the outermost calibration
    points in 40 % of the draws of the Wei-Ma replica (77 points, 0.05 px): a pole-zero pair that fits
    the noise, off by up to 100 mm beside it, which the pole test then refused. (Held only at 1e-6, the
    fits stopped with the pole just outside the points, and an edge point 0.13 mm off; at 1e-3, as
    close as the draws without a pole, 0.06 mm at most.)
    """
    r0 = [_den_ratio(grid_monomials @ row) for row in denominators(start)]
    if min(r0) <= 1e-12:
        return None  # (a start with a pole: the pole test after the fit has the last word)
    floor = [min(POLE_BARRIER, 0.1 * r**order) for r in r0]

    def feasible(blocks) -> bool:
        return all(_den_ratio(grid_monomials @ row) > f for row, f in zip(denominators(blocks), floor))

    return feasible


# ----------------------------------------------------------------------------- linear fit
def _dlt_system(s: np.ndarray, d: np.ndarray, order: int) -> np.ndarray:
    """(2N, 3m) rows ``[M, 0, -d_x M]`` and ``[0, M, -d_y M]`` (docs/methods/twoplane.md §1.1, step 2)."""
    M = monomials(s, order)
    Z = np.zeros_like(M)
    r1 = np.concatenate([M, Z, -d[:, :1] * M], 1)
    r2 = np.concatenate([Z, M, -d[:, 1:2] * M], 1)
    return np.concatenate([r1, r2], 0)


def linear_rational_fit(src, dst, order: int) -> tuple[RationalMap, np.ndarray]:
    """Normalised linear (DLT-like) estimate of an n-th order mapping (docs/methods/twoplane.md §1.1, steps 1-2).

    Parameters
    ----------
    src, dst
        (N, 2) source and destination points.
    order
        1, 2 or 3.

    Returns
    -------
    mapping
        The smallest right singular vector, denormalised.
    singular_values
        The ``3m`` singular values of the normalised system, descending, relative to the largest
        (zeros for the unknowns that fewer than ``3m`` rows leave free; for n >= 2 on
        distortion-free data the last 3 vanish: the common-factor gauge).
    """
    order = _check_order(order)
    src = np.asarray(src, dtype=np.float64)
    dst = np.asarray(dst, dtype=np.float64)
    Ts, Td = similarity_normaliser(src), similarity_normaliser(dst)
    D = _dlt_system(apply_similarity(Ts, src), apply_similarity(Td, dst), order)
    sv, v = _null_vector(D)
    coef = np.linalg.inv(Td) @ v.reshape(3, n_monomials(order))
    return RationalMap(order, Ts, coef / np.linalg.norm(coef)), sv / sv[0]


def _null_vector(D: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """All ``n`` singular values of the (R, n) system ``D`` (descending, zeros for the ``n - R`` that a
    system of fewer rows than unknowns lacks) and the right singular vector of the smallest.

    The full SVD: with fewer rows than unknowns (4 points for the 9 unknowns of a 1st-order map) the
    reduced SVD has no null vector, and its last row is the smallest *non-zero* singular vector.
    """
    _, sv, Vt = np.linalg.svd(D, full_matrices=True)
    return np.concatenate([sv, np.zeros(D.shape[1] - len(sv))]), Vt[-1]


def _first_order_normalised(s: np.ndarray, d: np.ndarray) -> np.ndarray:
    """3x3 normalised DLT of normalised points; raises on collinear points."""
    sv, v = _null_vector(_dlt_system(s, d, 1))
    if sv[-2] <= 1e-10 * sv[0]:
        raise DegenerateGeometryError(
            "the points are collinear or coincident: the 1st-order mapping is undetermined",
            hint="use calibration points that span two directions",
        )
    return v.reshape(3, 3)


def embed_first_order(A1: np.ndarray, order: int) -> np.ndarray:
    """(3, m) n-th order matrix with the 3x3 ``A1`` on ``(s_u, s_v, 1)`` and zeros elsewhere."""
    m = n_monomials(order)
    A = np.zeros((3, m))
    A[:, m - 3 :] = A1
    return A


# ----------------------------------------------------------------------------- LM on spheres
def _tangent_basis(x: np.ndarray) -> np.ndarray:
    """(p, p-1) orthonormal basis of the tangent space of the unit sphere at unit ``x``."""
    w = x.copy()
    sg = 1.0 if x[0] >= 0 else -1.0
    w[0] += sg
    w /= np.linalg.norm(w)
    H = np.eye(len(x)) - 2.0 * np.outer(w, w)
    return H[:, 1:]


class SphereProblem:
    """Least squares over parameter blocks each on a unit sphere (homogeneous scale gauge).

    ``fun(blocks, jac) -> (r (R,), [J_k (R, p_k)])`` gives residuals and their Jacobians with
    respect to each block. The LM step lives in the tangent spaces (orthonormal Householder
    bases), and :meth:`retract` renormalises each block: ``||block||_2 = 1`` after every step
    (docs/methods/twoplane.md §1.1, step 3). ``feasible(blocks) -> bool`` (optional) bounds the
    search: a state it refuses costs infinity, so no step enters it (the pole barrier of
    :func:`pole_barrier`). Implements :class:`planecal.optim.LeastSquaresProblem` with no
    eliminated blocks.
    """

    def __init__(self, fun, sizes, feasible=None) -> None:
        self.fun = fun
        self.sizes = list(sizes)
        self.feasible = feasible

    def _refused(self, blocks) -> bool:
        return self.feasible is not None and not self.feasible(blocks)

    def _split(self, x: np.ndarray) -> list[np.ndarray]:
        return np.split(x, np.cumsum(self.sizes)[:-1])

    def cost(self, state: np.ndarray) -> float:
        blocks = self._split(state)
        if self._refused(blocks):
            return np.inf
        r, _ = self.fun(blocks, False)
        c = 0.5 * float(r @ r)
        return c if np.isfinite(c) else np.inf

    def linearize(self, state: np.ndarray) -> SchurSystem:
        blocks = self._split(state)
        r, Js = self.fun(blocks, True)
        Jt = np.concatenate([J @ _tangent_basis(b) for J, b in zip(Js, blocks)], 1)
        sys = dense_system(r, Jt)
        if self._refused(blocks):
            sys.cost = np.inf
        return sys

    def retract(self, state: np.ndarray, d_r: np.ndarray, d_e: np.ndarray) -> np.ndarray:
        out = []
        ds = np.split(d_r, np.cumsum([p - 1 for p in self.sizes])[:-1])
        for b, d in zip(self._split(state), ds):
            nb = b + _tangent_basis(b) @ d
            out.append(nb / np.linalg.norm(nb))
        return np.concatenate(out)


def run_sphere_lm(fun, blocks: list[np.ndarray], n_residuals: int, max_iterations: int, feasible=None):
    """Levenberg-Marquardt (:func:`planecal.optim.levenberg_marquardt`) over unit-sphere blocks.

    ``feasible``: see :class:`SphereProblem` (the start must be feasible).
    Returns ``(blocks, LMResult)``.
    """
    sizes = [len(b) for b in blocks]
    prob = SphereProblem(fun, sizes, feasible)
    x0 = np.concatenate([b / np.linalg.norm(b) for b in blocks])
    n_par = sum(sizes) - len(sizes)
    opt = LMOptions(max_iterations=max_iterations, redundancy=max(n_residuals - n_par, 1), step_sigma_tol=1e-9)
    res = levenberg_marquardt(prob, x0, opt)
    return prob._split(res.state), res


def _dehom_jac(y: np.ndarray):
    """Points ``p = y[:2]/y[2]`` (N, 2) and ``dp/dy`` (N, 2, 3)."""
    w = y[:, 2]
    p = y[:, :2] / w[:, None]
    J = np.zeros((len(y), 2, 3))
    J[:, 0, 0] = 1.0 / w
    J[:, 1, 1] = 1.0 / w
    J[:, :, 2] = -p / w[:, None]
    return p, J


def map_residuals(A: np.ndarray, M: np.ndarray, d: np.ndarray, jac: bool):
    """Residuals ``pi(A M_k) - d_k`` (2N,) and the Jacobian (2N, 3m) w.r.t. row-major ``vec(A)``."""
    y = M @ A.T
    p, Jd = _dehom_jac(y)
    r = (p - d).ravel()
    if not jac:
        return r, None
    # d y_i / d A_kj = delta_ik M_j  ->  J[n, a, k*m + j] = Jd[n, a, k] M[n, j]
    J = (Jd[:, :, :, None] * M[:, None, None, :]).reshape(2 * len(M), -1)
    return r, J


@dataclass
class MapFit:
    """Result of :func:`fit_rational_map`.

    Attributes
    ----------
    mapping
        The fitted :class:`RationalMap`.
    residuals
        (N, 2) ``mapping(src) - dst`` in destination units.
    rms
        ``sqrt(mean |residual|^2)`` in destination units.
    max
        Largest residual norm.
    iterations
        LM linearisations (0 for order 1 with ``refine=False``).
    converged
        LM convergence flag.
    """

    mapping: RationalMap
    residuals: np.ndarray
    rms: float
    max: float
    iterations: int
    converged: bool


def finish_map(order: int, Ts: np.ndarray, coef: np.ndarray, src: np.ndarray) -> RationalMap:
    """Normalise ``coef`` to unit norm with a positive denominator at the source points."""
    mp = RationalMap(order, Ts, coef / np.linalg.norm(coef))
    if np.sum(mp.denominator(src) > 0) * 2 < len(src):
        mp.coef = -mp.coef
    return mp


def fit_rational_map(
    src,
    dst,
    order: int,
    *,
    refine: bool = True,
    max_iterations: int = 100,
    what: str = "mapping",
    region: ValidRegion | None = None,
) -> MapFit:
    """Estimate an n-th order mapping ``dst ~ pi(A shat(src))`` (docs/methods/twoplane.md §1.1).

    Parameters
    ----------
    src
        (N, 2) source points (pixels for a back-projection, plane mm for a projection).
    dst
        (N, 2) destination points.
    order
        1, 2 or 3; at least :func:`min_points` (4, 9, 15) non-collinear points.
    refine
        Run LM on the destination residual (always for order > 1).
    max_iterations
        LM limit.
    what
        Name used in error messages.
    region
        The source region the mapping must have no pole in (default: the convex hull of ``src``):
        the LM keeps its denominator from changing sign on the grid of :func:`check_no_pole`.

    Returns
    -------
    MapFit
        The mapping and its destination-space residuals (mm or pixels).
    """
    order = _check_order(order)
    src = np.asarray(src, dtype=np.float64)
    dst = np.asarray(dst, dtype=np.float64)
    if len(src) < min_points(order):
        raise InputError(
            f"{what}: {len(src)} points are too few for an order-{order} mapping (needs {min_points(order)})",
            hint="use more calibration points or a lower order",
        )
    Ts, Td = similarity_normaliser(src), similarity_normaliser(dst)
    s, d = apply_similarity(Ts, src), apply_similarity(Td, dst)
    try:
        A1 = _first_order_normalised(s, d)
    except DegenerateGeometryError as exc:
        raise DegenerateGeometryError(f"{what}: {exc.message}", exc.hint) from None
    An = embed_first_order(A1, order)
    it, conv = 0, True
    if refine or order > 1:
        M = monomials(s, order)
        region = ValidRegion.hull(src) if region is None else region
        Mg = monomials(apply_similarity(Ts, region.grid(POLE_GRID)), order)

        def fun(blocks, jac):
            r, J = map_residuals(blocks[0].reshape(3, -1), M, d, jac)
            return r, [J]

        feasible = pole_barrier(Mg, lambda blocks: [blocks[0].reshape(3, -1)[2]], [An.ravel()], order)
        (An,), res = run_sphere_lm(fun, [An.ravel()], 2 * len(s), max_iterations, feasible)
        An = An.reshape(3, -1)
        it, conv = res.iterations, res.converged
    mp = finish_map(order, Ts, np.linalg.inv(Td) @ An, src)
    resid = mp(src) - dst
    e = np.hypot(resid[:, 0], resid[:, 1])
    return MapFit(mp, resid, float(np.sqrt(np.mean(e * e))), float(e.max()), it, conv)
