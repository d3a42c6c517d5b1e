"""Tests of the implicit two-plane model (Wei & Ma 1994; docs/methods/twoplane.md).

Synthetic ground truth: a pinhole camera (Wei & Ma Table II "Classic" left camera, 16 mm lens)
with the full distortion model of docs/conventions.md §5.2 (radial + decentering + thin prism,
correction form in CCD mm). Back-projection data are generated from pixels (exact, no
inversion); projection data in the forward form of §5.3 (eq. 9) with the same coefficients.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from planecal._errors import ConvergenceError, DegenerateGeometryError, FileFormatError, InputError, OutputExistsError
from planecal.geometry import Pose, R_from_rpy, Rx, Ry, Rz
from planecal.observations import Observations, View
from planecal.solvers.twoplane import (
    RationalMap,
    TwoPlaneCamera,
    ValidRegion,
    calibrate_twoplane,
    camera_matrix_lemma4,
    check_no_pole,
    constraint_matrix,
    constraint_residuals,
    fit_rational_map,
    linear_rational_fit,
    monomials,
    perspective_centre,
    perspectivity_basis,
    perspectivity_from_centre,
    viewing_matrix,
)
from planecal.solvers.twoplane.calibrate import constrained_residuals
from planecal.solvers.twoplane.mapping import map_residuals, min_points, n_monomials
from planecal.solvers.twoplane.perspectivity import common_line

from conftest import confirm_equal

F = 16.0  # focal length, mm


class SynthCamera:
    """Pinhole + Wei-Ma distortion (docs/conventions.md §5.2) in CCD mm; X_c = R X_w + t."""

    def __init__(self, fx=929.7, fy=1428.3, u0=261.3, v0=238.8, skew=0.0, dist=(1.0e-3, 2e-4, -1.5e-4, 1e-4, -8e-5),
                 rpy=(-1.13, 9.79, -0.28), t=(-277.2, -100.8, 70.6)):
        self.fx, self.fy, self.u0, self.v0, self.skew = fx, fy, u0, v0, skew
        self.dx, self.dy = F / fx, F / fy
        self.dist = np.asarray(dist, dtype=np.float64)
        self.R = R_from_rpy(*np.deg2rad(rpy))
        self.t = np.asarray(t, dtype=np.float64)

    @property
    def centre(self):
        return -self.R.T @ self.t

    @property
    def K(self):
        return np.array([[self.fx, self.skew, self.u0], [0, self.fy, self.v0], [0, 0, 1.0]])

    def _d(self, x, y):
        k1, p1, p2, s1, s2 = self.dist
        r2 = x * x + y * y
        return (k1 * x * r2 + p1 * (3 * x * x + y * y) + 2 * p2 * x * y + s1 * r2,
                k1 * y * r2 + 2 * p1 * x * y + p2 * (x * x + 3 * y * y) + s2 * r2)

    def _ccd(self, uv):
        y = (uv[:, 1] - self.v0) * self.dy
        x = (uv[:, 0] - self.u0 - self.skew * (uv[:, 1] - self.v0) / self.fy) * self.dx
        return x, y

    def _pix(self, x, y):
        return np.stack([x / self.dx + self.skew * y / self.dy / self.fy + self.u0, y / self.dy + self.v0], -1)

    def ray_world(self, uv):
        """Correction model: pixels -> (centre, world directions)."""
        x, y = self._ccd(uv)
        ddx, ddy = self._d(x, y)
        d_cam = np.stack([(x + ddx) / F, (y + ddy) / F, np.ones(len(uv))], -1)
        return self.centre, d_cam @ self.R

    def plane_points(self, uv, world_from_board):
        """Board (X, Y) where the lines of sight of ``uv`` meet the board plane Z = 0."""
        c, d = self.ray_world(uv)
        Rb, tb = world_from_board.R, world_from_board.t
        cb = Rb.T @ (c - tb)
        db = d @ Rb
        s = -cb[2] / db[:, 2]
        return (cb + s[:, None] * db)[:, :2]

    def project_correction(self, Xw):
        """World -> pixels under the correction model (fixed-point inversion of §5.2)."""
        Xc = Xw @ self.R.T + self.t
        xb, yb = F * Xc[:, 0] / Xc[:, 2], F * Xc[:, 1] / Xc[:, 2]
        x, y = xb.copy(), yb.copy()
        for _ in range(200):
            ddx, ddy = self._d(x, y)
            x, y = xb - ddx, yb - ddy
        return self._pix(x, y)

    def project_forward(self, Xw):
        """World -> pixels under the forward form of eq. 9 (same coefficients)."""
        Xc = Xw @ self.R.T + self.t
        xb, yb = F * Xc[:, 0] / Xc[:, 2], F * Xc[:, 1] / Xc[:, 2]
        ddx, ddy = self._d(xb, yb)
        return self._pix(xb - ddx, yb - ddy)


PINHOLE = dict(dist=(0.0, 0.0, 0.0, 0.0, 0.0))
PAR = {"Dis36": Pose(np.eye(3), [0, 0, 360.0]), "Dis71": Pose(Rz(0.05), [12.0, -7.0, 710.0])}
ORD = {"P1": Pose(np.eye(3), [0, 0, 360.0]), "P2": Pose(Ry(0.3) @ Rx(-0.2), [30.0, 20.0, 650.0])}


def pixel_grid(n=12, lo=5.0, hi=506.0):
    g = np.linspace(lo, hi, n)
    return np.stack(np.meshgrid(g, g + 0.37), -1).reshape(-1, 2)


def obs_from_pixels(cam, planes, n=12):
    """Back-projection data: pixels on a grid, plane points where their rays meet each plane."""
    uv = pixel_grid(n)
    views = []
    for name, wb in planes.items():
        xy = cam.plane_points(uv, wb)
        views.append(View(name, np.column_stack([xy, np.zeros(len(xy))]), uv, world_from_board=wb))
    return Observations((512, 512), views)


def obs_forward(cam, planes, n=15):
    """Projection data: board grid points imaged by the forward model (eq. 9), inside the image."""
    views = []
    for name, wb in planes.items():
        g = np.linspace(-400, 800, 4 * n)
        xy = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
        obj = np.column_stack([xy, np.zeros(len(xy))])
        uv = cam.project_forward(wb.apply(obj))
        ideal = SynthCamera(**PINHOLE, rpy=(0, 0, 0), t=(0, 0, 0))
        ideal.R, ideal.t = cam.R, cam.t
        # inside the image, and not folded back from far outside by the cubic forward model
        unfolded = np.all(np.abs(ideal.project_forward(wb.apply(obj)) - 256) < 300, 1)
        keep = np.all((uv > 0) & (uv < 511), axis=1) & unfolded
        obj, uv = obj[keep], uv[keep]
        sel = np.linspace(0, len(uv) - 1, min(len(uv), n * n)).astype(int)
        views.append(View(name, obj[sel], uv[sel], world_from_board=wb))
    return Observations((512, 512), views)


def true_perspectivity(cam, w1, w2):
    def H(wb):
        R = cam.R @ wb.R
        t = cam.R @ wb.t + cam.t
        return cam.K @ np.column_stack([R[:, 0], R[:, 1], t])

    C = np.linalg.solve(H(w2), H(w1))
    return C / np.linalg.norm(C), H(w1)


# ----------------------------------------------------------------------------- mappings
def test_monomial_ordering_and_counts():
    u, v = 2.0, 3.0
    confirm_equal(monomials(np.array([u, v]), 3),
                  [u**3, u**2 * v, u * v**2, v**3, u**2, u * v, v**2, u, v, 1], rtol=1e-15, what="eq. 7 order")
    confirm_equal(monomials(np.array([u, v]), 2), [u**2, u * v, v**2, u, v, 1], rtol=1e-15, what="n = 2")
    confirm_equal(monomials(np.array([u, v]), 1), [u, v, 1], rtol=1e-15, what="n = 1")
    assert [n_monomials(n) for n in (1, 2, 3)] == [3, 6, 10]
    assert [min_points(n) for n in (1, 2, 3)] == [4, 9, 15]


def test_expanded_coefficients_are_the_raw_monomial_form(rng):
    src = rng.uniform(0, 500, (30, 2))
    T = np.array([[0.004, 0, -1.1], [0, 0.004, -0.9], [0, 0, 1]])
    mp = RationalMap(3, T, rng.standard_normal((3, 10)) + [[0] * 9 + [5]] * 3)
    y_raw = monomials(src, 3) @ mp.expanded().T
    confirm_equal(y_raw, mp.homogeneous(src), rtol=1e-9, atol=1e-9, what="expanded coefficients")


def test_map_jacobian_against_central_differences(rng):
    M = monomials(rng.uniform(-1, 1, (7, 2)), 2)
    d = rng.uniform(-1, 1, (7, 2))
    A = rng.standard_normal((3, 6)) + np.array([0, 0, 0, 0, 0, 3.0])
    _, J = map_residuals(A, M, d, True)
    h = 1e-6
    Jn = np.stack([(map_residuals(A + h * E, M, d, False)[0] - map_residuals(A - h * E, M, d, False)[0]) / (2 * h)
                   for E in np.eye(18).reshape(18, 3, 6)], 1)
    confirm_equal(J, Jn, atol=1e-7, rtol=1e-6, what="d residual / d A")


def test_constrained_jacobian_against_central_differences(rng):
    o12 = ORD["P1"].inverse() @ ORD["P2"]
    T1 = np.array([[0.01, 0, -1], [0, 0.01, -0.5], [0, 0, 1]])
    T2 = np.array([[0.01, 0, -0.8], [0, 0.01, -0.3], [0, 0, 1]])
    N = perspectivity_basis(constraint_matrix(o12, centre_xy=(100, 50), radius=200), T1, T2)
    M1, M2 = monomials(rng.uniform(-1, 1, (6, 2)), 2), monomials(rng.uniform(-1, 1, (5, 2)), 2)
    d1, d2 = rng.uniform(-1, 1, (6, 2)), rng.uniform(-1, 1, (5, 2))
    A = rng.standard_normal((3, 6)) + np.array([0, 0, 0, 0, 0, 3.0])
    g = rng.standard_normal(4)
    g = g * np.sign((N @ g)[8])
    _, (Ja, Jg) = constrained_residuals(A, g, N, M1, d1, M2, d2, True)
    h = 1e-6

    def f(A, g):
        return constrained_residuals(A, g, N, M1, d1, M2, d2, False)[0]

    Jan = np.stack([(f(A + h * E, g) - f(A - h * E, g)) / (2 * h) for E in np.eye(18).reshape(18, 3, 6)], 1)
    Jgn = np.stack([(f(A, g + h * e) - f(A, g - h * e)) / (2 * h) for e in np.eye(4)], 1)
    confirm_equal(Ja, Jan, atol=1e-6, rtol=1e-6, what="dE/dA")
    confirm_equal(Jg, Jgn, atol=1e-6, rtol=1e-6, what="dE/dgamma")


def test_third_order_backprojection_is_exact_on_correction_data():
    obs = obs_from_pixels(SynthCamera(), PAR)
    rms = {}
    for n in (1, 2, 3):
        res = calibrate_twoplane(obs, order=n, perspectivity=False)
        rms[n] = max(res.backprojection_rms_mm)
        assert res.converged
    assert rms[3] < 1e-10, rms
    assert rms[1] > 10 * rms[2] > 100 * rms[3], rms  # TP1 0.9 mm, TP2 ~6e-3 mm (docs/methods/twoplane.md §1)


def test_third_order_projection_is_exact_on_forward_data():
    obs = obs_forward(SynthCamera(), PAR)
    res = calibrate_twoplane(obs, order=3, perspectivity=False)
    assert max(res.projection_max_px) < 1e-9, res.projection_max_px
    res2 = calibrate_twoplane(obs, order=2, perspectivity=False)
    assert min(res2.projection_rms_px) > 1e-4  # the 2nd order is not exact


def test_linear_second_order_system_has_the_common_factor_null_space():
    cam = SynthCamera(**PINHOLE)
    uv = pixel_grid(10)
    xy = cam.plane_points(uv, PAR["Dis36"])
    _, sv = linear_rational_fit(uv, xy, 2)
    assert sv[-4] > 1e-6 and np.all(sv[-3:] < 1e-12), sv[-4:]  # docs/methods/twoplane.md §1.1, step 2: 3-dim null space


def test_first_order_fit_of_exactly_four_points_is_the_exact_homography():
    """fix4 #1: with 4 points the DLT system is 8 x 9 and the reduced SVD's last vector is not its null
    vector: the 4-point homography was 90 px off and a plane with 4 points failed with a false "pole"."""
    src = np.array([[0.0, 0], [100, 0], [0, 80], [100, 80]])
    H = np.array([[2.0, 0.1, 50], [0.05, 1.9, 40], [1e-4, 2e-4, 1]])
    h = np.c_[src, np.ones(4)] @ H.T
    dst = h[:, :2] / h[:, 2:]
    assert fit_rational_map(src, dst, 1, refine=False).max < 1e-10
    m, sv = linear_rational_fit(src, dst, 1)
    assert np.abs(m(src) - dst).max() < 1e-10 and len(sv) == 9 and sv[-1] == 0.0
    # 4 points on plane 1 (the start of every order with the perspectivity), 4 or 8 on plane 2
    cam = SynthCamera(**PINHOLE)
    v = _views(cam, PAR, n=6)
    for order, pers, sel in ((1, False, ([0, 5, 30, 35], [0, 5, 30, 35])), (1, True, ([0, 5, 30, 35], [0, 5, 30, 35])),
                             (2, True, ([0, 5, 30, 35], [0, 2, 5, 17, 18, 30, 33, 35]))):
        views = [View(x.name, x.object_points[k], x.image_points[k], world_from_board=x.world_from_board)
                 for x, k in zip(v, sel)]
        res = calibrate_twoplane(Observations((512, 512), views), order=order, perspectivity=pers)
        assert np.linalg.norm(res.centre - cam.centre) < 1e-6, (order, pers, res.centre, cam.centre)


def test_pole_inside_the_region_is_rejected():
    region = ValidRegion.hull(pixel_grid(5))
    T = np.array([[1 / 256, 0, -1], [0, 1 / 256, -1], [0, 0, 1]])
    A1 = np.array([[1.0, 0.1, 0.2], [0.05, 1.0, -0.1], [0.01, 0.02, 1.0]])
    # common factor l(s) = s_u (the line u = 256 crosses the image): l * (A1 shat1) in 2nd order
    coef = np.zeros((3, 6))
    coef[:, 0] = A1[:, 0]  # s_u^2
    coef[:, 1] = A1[:, 1]  # s_u s_v
    coef[:, 3] = A1[:, 2]  # s_u
    with pytest.raises(DegenerateGeometryError, match="pole inside the region"):
        check_no_pole(RationalMap(2, T, coef), region, "the test mapping")
    good = np.zeros((3, 6))
    good[:, 3:] = A1
    check_no_pole(RationalMap(2, T, good), region, "the test mapping")


def test_order_3_on_noisy_replica_data_fits_without_a_pole():
    """fix4 #2: order 3 on the Wei-Ma replica (77 / 280 points, 0.05 px) was refused in 40 % of the draws:
    the LM fitted the noise with a pole between the outermost points (off by up to 100 mm beside it), and
    the pole test refused the map. The LM now keeps the denominator's sign over the region (POLE_BARRIER);
    the fit is as close to the truth as on the draws that had no pole."""
    from planecal.sim.experiments.weima1994 import TABLE2_CLASSIC, ReplicaConfig, simulate_replica

    rep = simulate_replica(ReplicaConfig(), np.random.default_rng(3))
    obs = rep.observations["left"]
    v = obs.views[obs.names.index("Dis36")]
    u, X = v.image_points, v.object_points[:, :2]
    region = ValidRegion.hull(u)
    fit = fit_rational_map(u, X, 3)
    den = fit.mapping.denominator(region.grid(60))
    assert den.min() > 1e-6 * den.max() and fit.converged
    assert fit.rms < 1.05 * 0.0241, fit.rms  # the free LM's minimum (with its pole): 0.0241 mm
    ev = simulate_replica(ReplicaConfig(sigma_px=0.0), None).view("left", "Dis36")
    err = np.hypot(*(fit.mapping(ev.image_points) - ev.object_points[:, :2]).T)
    assert err.max() < 0.08, err.max()  # 0.056 mm (the draws without a pole: 0.023-0.048; order 2: 0.021)
    true_centre = TABLE2_CLASSIC["left"].cam_from_world.centre
    for pers in (False, True):
        res = calibrate_twoplane(obs, planes=("Dis36", "Dis71"), order=3, perspectivity=pers)
        assert np.linalg.norm(res.centre - true_centre) < 0.1  # 0.024 / 0.017 mm
    # a real pole is still refused: points on both sides of the vanishing line of a homography
    H = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.004, 0.0, 1.0]])  # vanishing line u = -250
    src = np.stack(np.meshgrid(np.linspace(-400, -300, 6), np.linspace(0, 100, 6)), -1).reshape(-1, 2)
    src = np.vstack([src, src + [500.0, 0.0]])
    h = np.c_[src, np.ones(len(src))] @ H.T
    f1 = fit_rational_map(src, h[:, :2] / h[:, 2:], 2)
    with pytest.raises(DegenerateGeometryError, match="pole inside the region"):
        check_no_pole(f1.mapping, ValidRegion.hull(src), "the test mapping")


# ----------------------------------------------------------------------------- perspectivity
@pytest.mark.parametrize("planes", [PAR, ORD], ids=["parallel", "ordinary"])
def test_constraints_hold_for_a_pinhole_and_fail_when_perturbed(planes, rng):
    cam = SynthCamera(**PINHOLE)
    w1, w2 = planes.values()
    o12 = w1.inverse() @ w2
    C, _ = true_perspectivity(cam, w1, w2)
    chk = constraint_residuals(C, o12, scale=300.0)
    assert chk.parallel == (planes is PAR)
    assert len(chk.names) == (5 if planes is PAR else 8)
    assert chk.max_relative < 1e-12 and chk.coordinate_free < 1e-12, (chk.relative, chk.coordinate_free)
    E = rng.standard_normal((3, 3))
    bad = constraint_residuals(C @ (np.eye(3) + 1e-3 * E / np.abs(E).max()), o12, scale=300.0)
    assert bad.max_relative > 1e-5 and bad.coordinate_free > 1e-6, (bad.relative, bad.coordinate_free)


@pytest.mark.parametrize("tilt", [Rx(0.26), Ry(0.26)], ids=["about X1", "about Y1"])
def test_constraints_of_planes_tilted_about_an_axis_hold_to_round_off(tilt, rng):
    """A plane tilted about the X1 (Y1) axis has k1 = 0 (k2 = 0): C1, C3, C6, C8 (C2, C5, ...) reduce to one
    term, which divided by its own magnitude read 'max relative violation 1.00e+00' for a perspectivity that
    holds to round-off; relative to the scale of the map they are ~1e-16, and a 0.1 % perturbation shows."""
    cam = SynthCamera(**PINHOLE)
    w1, w2 = Pose(np.eye(3), [0, 0, 360.0]), Pose(tilt, [5.0, -3.0, 650.0])
    o12 = w1.inverse() @ w2
    C, _ = true_perspectivity(cam, w1, w2)
    chk = constraint_residuals(C, o12, scale=300.0)
    assert not chk.parallel and np.min(np.abs(common_line(o12)[:2])) < 1e-12
    assert chk.max_relative < 1e-12, chk.relative
    # unchanged by the scale of C and by the unit of the plane coordinates (mm -> m)
    assert constraint_residuals(-7.0 * C, o12, scale=300.0).max_relative < 1e-12
    Dm = np.diag([1e-3, 1e-3, 1.0])
    o12_m = Pose(o12.R, o12.t * 1e-3)
    confirm_equal(constraint_residuals(Dm @ C @ np.linalg.inv(Dm), o12_m, scale=0.3).relative,
                  chk.relative, atol=1e-14, what="relative violations in m vs mm")
    E = rng.standard_normal((3, 3))
    bad = constraint_residuals(C @ (np.eye(3) + 1e-3 * E / np.abs(E).max()), o12, scale=300.0)
    assert 1e-5 < bad.max_relative < 1e-1, bad.relative


def test_constraint_diagnostics_of_the_unconstrained_fit():
    # the homography between the two fitted back-projections is a perspectivity iff the camera is a pinhole
    pin = calibrate_twoplane(obs_from_pixels(SynthCamera(**PINHOLE), ORD), order=1, perspectivity=False)
    assert pin.constraints.max_relative < 1e-10 and not pin.constraints.parallel
    dist = calibrate_twoplane(obs_from_pixels(SynthCamera(), ORD), order=1, perspectivity=False)
    assert dist.constraints.max_relative > 1e-4


@pytest.mark.parametrize("planes", [PAR, ORD], ids=["parallel", "ordinary"])
def test_constraint_system_rank_and_parametrisations(planes):
    cam = SynthCamera(**PINHOLE)
    w1, w2 = planes.values()
    o12 = w1.inverse() @ w2
    Phi = constraint_matrix(o12, centre_xy=(150.0, 80.0), radius=250.0)
    sv = np.linalg.svd(Phi, compute_uv=False)
    assert Phi.shape == (18, 9) and sv[4] > 1e-6 * sv[0] and sv[5] < 1e-14 * sv[0]  # rank 5
    C, _ = true_perspectivity(cam, w1, w2)
    N = perspectivity_basis(Phi)
    confirm_equal(N @ (N.T @ C.ravel()), C.ravel(), atol=1e-14, what="C in the null space")
    Cc = perspectivity_from_centre(w1.inverse().apply(cam.centre), o12)
    confirm_equal(Cc * np.sign(Cc[2, 2] * C[2, 2]), C, atol=1e-14, what="C(Cc) = H2^-1 H1")


@pytest.mark.parametrize("planes", [PAR, ORD], ids=["parallel", "ordinary"])
def test_lemma3_centre_of_a_true_perspectivity(planes, rng):
    cam = SynthCamera(**PINHOLE)
    w1, w2 = planes.values()
    o12 = w1.inverse() @ w2
    C, _ = true_perspectivity(cam, w1, w2)
    truth = w1.inverse().apply(cam.centre)
    vm = viewing_matrix(C, o12)
    confirm_equal(vm.centre, truth, atol=1e-8, what="Lemma 3 centre (eq. 37)")
    V = vm.V
    assert V[0, 1] == V[1, 0] == V[2, 0] == V[2, 1] == 0 and V[0, 0] == V[1, 1]
    # eq. 34: the viewing vector is proportional to V x
    x = np.column_stack([rng.uniform(0, 300, (5, 2)), np.ones(5)])
    Cp = np.column_stack([o12.R[:, 0], o12.R[:, 1], o12.t]) @ C
    v = x @ Cp.T - np.column_stack([x[:, :2], np.zeros(5)]) * (x @ C[2])[:, None]
    Vx = x @ V.T
    confirm_equal(np.cross(v, Vx) / (np.linalg.norm(v, axis=1) * np.linalg.norm(Vx, axis=1))[:, None], 0,
                  atol=1e-12, what="v ~ V x")
    c2, method = perspective_centre(C, o12, method="rays", region_xy=x[:, :2])
    assert method == "rays"
    confirm_equal(c2, truth, atol=1e-8, what="ray-intersection centre")


@pytest.mark.parametrize("planes", [PAR, ORD], ids=["parallel", "ordinary"])
def test_calibrated_centre_equals_true_centre(planes):
    cam = SynthCamera()
    res = calibrate_twoplane(obs_from_pixels(cam, planes), order=3, perspectivity=True)
    assert res.converged and res.centre_method == "lemma3"
    assert max(res.backprojection_rms_mm) < 1e-10
    confirm_equal(res.centre, cam.centre, atol=1e-8, what="Lemma 3 centre, 3rd order, distorted")
    assert res.constraints.max_relative < 1e-12
    un = calibrate_twoplane(obs_from_pixels(cam, planes), order=3, perspectivity=False)
    confirm_equal(un.centre, cam.centre, atol=1e-8, what="LS centre (docs/methods/twoplane.md §1.2)")


def test_centre_by_rays_when_k1_is_zero():
    cam = SynthCamera()
    planes = {"P1": Pose(np.eye(3), [0, 0, 360.0]), "P2": Pose(Rx(0.25), [10.0, 20.0, 650.0])}  # rbar_13 = 0
    res = calibrate_twoplane(obs_from_pixels(cam, planes), order=3)
    assert res.centre_method == "rays"
    confirm_equal(res.centre, cam.centre, atol=1e-8, what="centre when k1 = 0")


def test_nearly_parallel_planes():
    cam = SynthCamera()
    for tilt, parallel, tol in ((1e-5, False, 1e-8), (5e-7, True, 1e-3)):
        planes = {"P1": Pose(np.eye(3), [0, 0, 360.0]), "P2": Pose(Ry(tilt) @ Rx(tilt), [5.0, 3.0, 710.0])}
        res = calibrate_twoplane(obs_from_pixels(cam, planes), order=3)
        assert res.camera.parallel == parallel
        # ordinary: eq. 35 divides by k1, k2 ~ 1e-5, so the ray intersection is used; parallel within
        # 1e-6: the constraints treat the planes as exactly parallel (error of the order of the tilt)
        assert res.centre_method == ("lemma3" if parallel else "rays")
        confirm_equal(res.centre, cam.centre, atol=tol, what=f"centre, tilt {tilt}")


@pytest.mark.parametrize("planes", [PAR, ORD], ids=["parallel", "ordinary"])
def test_lemma4_recovers_k_r_t(planes):
    cam = SynthCamera(skew=0.8, **PINHOLE)
    res = calibrate_twoplane(obs_from_pixels(cam, planes), order=1, perspectivity=True)
    ph = res.physical
    assert ph is not None
    confirm_equal(ph.K, cam.K, rtol=1e-8, atol=1e-8, what="Lemma 4 K")
    confirm_equal(ph.cam_from_world.R, cam.R, atol=1e-8, what="Lemma 4 R")
    confirm_equal(ph.cam_from_world.t, cam.t, rtol=1e-8, atol=1e-8 * np.linalg.norm(cam.t), what="Lemma 4 t")
    P = cam.K @ np.column_stack([cam.R, cam.t])
    confirm_equal(ph.P, P, rtol=1e-8, atol=1e-8 * np.abs(P).max(), what="Lemma 4 P")
    pc = ph.posed_camera((512, 512))
    X = np.array([[100.0, 50.0, 500.0], [300.0, 120.0, 600.0]])
    confirm_equal(pc.project_world(X), cam.project_forward(X), atol=1e-6, what="posed camera of Lemma 4")
    # direct use: H1 = A^-1 of the true homography
    C, H1 = true_perspectivity(cam, *planes.values())
    cm = camera_matrix_lemma4(np.linalg.inv(H1), list(planes.values())[0].inverse().apply(cam.centre))
    confirm_equal(cm.K, cam.K, rtol=1e-10, atol=1e-10, what="Lemma 4 from the true homography")
    assert calibrate_twoplane(obs_from_pixels(cam, planes), order=2).physical is None


def test_tp2_with_perspectivity_converges_on_distorted_data():
    cam = SynthCamera()
    obs = obs_from_pixels(cam, PAR)
    r2 = calibrate_twoplane(obs, order=2, perspectivity=True)
    r1 = calibrate_twoplane(obs, order=1, perspectivity=True)
    assert r2.converged and r2.iterations["A,C"] < 50
    assert max(r2.backprojection_rms_mm) < 0.02 and max(r2.backprojection_rms_mm) < 0.05 * max(r1.backprojection_rms_mm)
    assert np.linalg.norm(r2.centre - cam.centre) < 0.05
    assert r2.constraints.max_relative < 1e-12
    # the pinhole: every order with the perspectivity fits exactly
    pin = obs_from_pixels(SynthCamera(**PINHOLE), ORD)
    for n in (1, 2):
        r = calibrate_twoplane(pin, order=n)
        assert max(r.backprojection_rms_mm) < 1e-9 and max(r.projection_rms_px) < 1e-9
        confirm_equal(r.centre, cam.centre, atol=1e-8, what=f"pinhole centre, order {n}")


# ----------------------------------------------------------------------------- the camera model
def test_rays_and_projection_of_points_off_the_calibration_planes(rng):
    cam = SynthCamera()
    res = calibrate_twoplane(obs_from_pixels(cam, PAR), order=3)
    tp = res.camera
    uv = rng.uniform(20, 490, (200, 2))
    o, d, valid = tp.rays(uv)
    assert valid.all()
    confirm_equal(np.linalg.norm(d, axis=1), 1.0, atol=1e-14, what="unit directions")
    c, dt = cam.ray_world(uv)
    dt /= np.linalg.norm(dt, axis=1, keepdims=True)
    confirm_equal(d, dt, atol=1e-12, what="directions (away from the camera)")
    confirm_equal(np.linalg.norm(np.cross(o - c, d), axis=1), 0, atol=1e-9, what="rays through the centre")
    # a world point on a third plane projects to its true (correction-model) pixel
    X = c + dt * rng.uniform(420, 650, (200, 1))
    uvp = tp.project_world(X)
    confirm_equal(uvp, uv, atol=2e-3, what="project_world (Bbar is not exact for correction data)")
    pin = SynthCamera(**PINHOLE)
    tpp = calibrate_twoplane(obs_from_pixels(pin, ORD), order=2).camera
    Xp = pin.centre + pin.ray_world(uv)[1] * rng.uniform(400, 500, (200, 1))
    confirm_equal(tpp.project_world(Xp), uv, atol=1e-8, what="project_world, pinhole")


def test_outside_the_region_is_invalid():
    res = calibrate_twoplane(obs_from_pixels(SynthCamera(), PAR, n=8), order=2)
    tp = res.camera
    uv = np.array([[256.0, 256.0], [-80.0, 256.0], [256.0, 700.0], [np.nan, 3.0]])
    o, d, valid = tp.rays(uv)
    assert valid.tolist() == [True, False, False, False]
    assert np.isnan(o[1:]).all() and np.isnan(d[1:]).all() and np.isfinite(o[0]).all()
    assert tp.in_region(uv).tolist() == [True, False, False, False]
    assert tp.in_region(np.array([-1.0, 256.0]), margin=10.0)
    grown = dataclasses.replace(tp, margin=100.0)
    assert grown.rays(uv)[2].tolist() == [True, True, False, False]
    assert calibrate_twoplane(obs_from_pixels(SynthCamera(), PAR, n=8), order=2, margin=100.0).camera.margin == 100
    with pytest.raises(InputError, match="margin must be a non-negative"):
        dataclasses.replace(tp, margin=-1.0)
    _, _, v2 = tp.rays(uv[:3], extrapolate=True)
    assert v2.all()
    o2, d2, v3 = tp.backproject(uv[:1])
    confirm_equal(o2, o[:1], atol=1e-12, what="backproject alias")
    behind = tp.centre - 100 * (tp.rays(uv[:1])[1][0])
    far_out = np.array([5000.0, 0.0, 700.0])
    px = tp.project_world(np.vstack([behind, far_out]))
    assert np.isnan(px).all()
    assert np.isfinite(tp.project_world(far_out[None], extrapolate=True)).all()


def test_a_model_projects_the_points_it_was_fitted_to():
    """fix4 #7: with margin 0, project_world tested the predicted pixel against the hull of the measured
    pixels, without a tolerance: the border points of the calibration planes, predicted a noise step (0.05 px)
    outside, were NaN (18 of 280 on Dis71 with the perspectivity, 75 without). The test is on the plane-2
    point, in Bbar's domain."""
    from planecal.sim.experiments.weima1994 import ReplicaConfig, simulate_replica

    obs = simulate_replica(ReplicaConfig(), np.random.default_rng(0)).observations["left"]
    for pers in (True, False):
        cam = calibrate_twoplane(obs, planes=("Dis36", "Dis71"), order=2, perspectivity=pers).camera
        views = cam.observations.views if pers else cam.observations.views[1:]  # (without: Bbar's plane only)
        for v in views:
            uv = cam.project_world(v.world_points)
            assert np.all(np.isfinite(uv)), (pers, v.name, int(np.isnan(uv[:, 0]).sum()))
            assert np.max(np.hypot(*(uv - v.image_points).T)) < 0.3  # (0.17 px: the residuals)
        far = cam.world_from_plane2.apply(np.array([[5000.0, 0.0, 0.0]]))  # far outside Bbar's domain
        assert np.isnan(cam.project_world(far)).all() and np.isfinite(cam.project_world(far, extrapolate=True)).all()


@pytest.mark.parametrize("pers", [True, False])
def test_save_load_round_trip(tmp_path, pers, rng):
    res = calibrate_twoplane(obs_from_pixels(SynthCamera(), ORD, n=10), order=2, perspectivity=pers)
    tp = dataclasses.replace(res.camera, margin=2.5)
    path = tp.save(tmp_path / "tp.json")
    back = TwoPlaneCamera.load(path)
    uv = rng.uniform(0, 511, (50, 2))
    for a, b in zip(tp.rays(uv), back.rays(uv)):
        np.testing.assert_array_equal(a, b)
    X = tp.rays(uv)[0] + 300 * tp.rays(uv)[1]
    np.testing.assert_array_equal(tp.project_world(X), back.project_world(X))
    np.testing.assert_array_equal(tp.project_plane(uv, 1), back.project_plane(uv, 1))
    assert back.order == 2 and back.perspectivity == pers and back.planes == ("P1", "P2") and back.margin == 2.5
    confirm_equal(back.centre, tp.centre, atol=0, what="centre")
    with pytest.raises(OutputExistsError):
        tp.save(path)
    tp.save(path, force=True)


def test_file_format_errors(tmp_path):
    tp = calibrate_twoplane(obs_from_pixels(SynthCamera(), PAR, n=6), order=1).camera
    d = tp.to_dict()
    with pytest.raises(FileFormatError, match="expected 'planecal-twoplane'"):
        TwoPlaneCamera.from_dict({**d, "format": "planecal-camera"})
    with pytest.raises(FileFormatError, match="unsupported planecal-twoplane version"):
        TwoPlaneCamera.from_dict({**d, "version": 99})
    with pytest.raises(FileFormatError, match="missing field 'Bbar'"):
        TwoPlaneCamera.from_dict({k: v for k, v in d.items() if k != "Bbar"})
    with pytest.raises(FileFormatError, match="coefficients 3x3"):
        TwoPlaneCamera.from_dict({**d, "A": {**d["A"], "coefficients": [[1, 2], [3, 4], [5, 6]]}})
    with pytest.raises(FileFormatError, match="needs the matrix 'C'"):
        TwoPlaneCamera.from_dict({**d, "C": None})
    with pytest.raises(FileFormatError, match="no such file"):
        TwoPlaneCamera.load(tmp_path / "missing.json")
    scaled = {**d["world_from_plane1"], "R": (2 * np.eye(3)).tolist()}
    with pytest.raises(FileFormatError, match="world_from_plane1: a pose's R must be a rotation matrix") as e:
        TwoPlaneCamera.from_dict({**d, "world_from_plane1": scaled})
    assert "\n" not in e.value.message and "correct the field" in e.value.hint
    with pytest.raises(FileFormatError, match="plane1_from_plane2: a pose must be an object"):
        TwoPlaneCamera.from_dict({**d, "plane1_from_plane2": {"R": [1, 2, 3]}})


@pytest.mark.parametrize("key, value, match", [
    ("planes", ["Dis36"], "field 'planes' must name the two calibration views, got \\['Dis36'\\]"),
    ("planes", "Dis36", "field 'planes' must name the two calibration views, got 'Dis36'"),
    ("planes", ["Dis36", "Dis36"], "field 'planes' must name the two"),
    ("image_size", [512], "field 'image_size' must be \\[width, height\\] in pixels, got \\[512\\]"),
    ("image_size", [512, "512"], "field 'image_size'"),
    ("perspectivity", "false", "field 'perspectivity' must be true or false, got 'false'"),
    ("parallel", "no", "field 'parallel' must be true or false, got 'no'"),
    ("order", "2", "field 'order' must be the integer 1, 2 or 3, got '2'"),
    ("margin", "x", "field 'margin' must be a number of pixels"),
    ("C", [[float("nan")] * 3] * 3, "field 'C' holds non-finite numbers"),
    ("max_iterations", 0, "field 'max_iterations' must be a positive integer"),
    ("iterations", {"A": "many"}, "field 'iterations' must map estimation names"),
    ("converged", "yes", "field 'converged' must be true or false"),
])
def test_damaged_fields_are_named(key, value, match):
    """fix4 #5: a one-element 'planes' or 'image_size' was an internal IndexError, '"false"' read as True."""
    tp = calibrate_twoplane(obs_from_pixels(SynthCamera(), PAR, n=6), order=1).camera
    with pytest.raises(FileFormatError, match=match):
        TwoPlaneCamera.from_dict({**tp.to_dict(), key: value}, "m.json")
    # review 6 F3: a null centre was numpy's "cannot reshape"
    with pytest.raises(FileFormatError, match="field 'centre_plane1' must hold 3 numbers, got None"):
        TwoPlaneCamera.from_dict({**tp.to_dict(), "centre_plane1": None}, "m.json")


@pytest.mark.parametrize("key, value, match", [
    ("image_size", (512,), "image_size must be"),
    ("image_size", "512x512", "image_size must be"),
    ("order", 4, "order must be"),
    ("order", 1.0, "order must be"),
    ("perspectivity", "false", "perspectivity must be True or False"),
    ("planes", "Dis36", "planes must name the two"),
    ("planes", ("Dis36",), "planes must name the two"),
    ("planes", ("a", "a"), "planes must name the two"),
    ("world_from_plane1", np.eye(4), "world_from_plane1 must be a planecal Pose"),
    ("A", None, "A must be a RationalMap"),
    ("centre_plane1", [0.0, 0.0], "centre_plane1 must hold 3"),
    ("centre_plane1", [0.0, np.nan, 1.0], "non-finite"),
    ("centre_plane1", None, "centre_plane1 must hold the 3 coordinates"),
    ("centre_plane1", "origin", "centre_plane1 must hold 3"),
    ("margin", "2", "margin must be"),
])
def test_direct_construction_checks_the_fields(key, value, match):
    """A TwoPlaneCamera built in Python gets the rules of a file (was: IndexError for a one-element
    image_size or planes, "false" taken as True, a 2-vector centre reshaped with a numpy error)."""
    import dataclasses

    res = calibrate_twoplane(obs_from_pixels(SynthCamera(), PAR, n=6), order=1)
    assert repr(res).startswith("TwoPlaneResult(order 1") and len(repr(res)) < 300  # (was the whole model)
    tp = res.camera
    dataclasses.replace(tp)  # (the fitted camera itself passes)
    with pytest.raises(InputError, match=match):
        dataclasses.replace(tp, **{key: value})
    if tp.perspectivity:
        with pytest.raises(InputError, match="needs the matrix 'C'"):
            dataclasses.replace(tp, C=None)


# ----------------------------------------------------------------------------- bad input
def _views(cam, planes, n=8):
    return obs_from_pixels(cam, planes, n).views


def test_default_plane_choice_is_the_farthest_pair():
    cam = SynthCamera()
    planes = {"Dis36": PAR["Dis36"], "Dis50": Pose(np.eye(3), [0, 0, 500.0]), "Dis71": PAR["Dis71"]}
    res = calibrate_twoplane(obs_from_pixels(cam, planes, n=8), order=1)
    assert res.planes == ("Dis36", "Dis71")
    res = calibrate_twoplane(obs_from_pixels(cam, planes, n=8), order=1, planes=("Dis50", "Dis36"))
    assert res.planes == ("Dis50", "Dis36") and res.camera.planes == ("Dis50", "Dis36")


def test_views_without_known_plane_transforms():
    cam = SynthCamera()
    v = _views(cam, PAR)
    bare = View("bare", v[0].object_points, v[0].image_points)
    with pytest.raises(InputError, match="without known plane transforms.*bare"):
        calibrate_twoplane(Observations((512, 512), [*v, bare]))
    with pytest.raises(InputError, match="without known plane transforms.*bare"):
        calibrate_twoplane(Observations((512, 512), [*v, bare]), planes=("Dis36", "bare"))
    # naming the two known views works
    calibrate_twoplane(Observations((512, 512), [*v, bare]), planes=("Dis36", "Dis71"), order=1)
    with pytest.raises(InputError, match="no view named 'nope'"):
        calibrate_twoplane(Observations((512, 512), v), planes=("Dis36", "nope"))
    with pytest.raises(InputError, match="needs two views"):
        calibrate_twoplane(Observations((512, 512), v[:1]))
    with pytest.raises(InputError, match="Observations of one camera"):
        calibrate_twoplane(v)


def test_parallel_flag_must_match_the_transforms():
    cam = SynthCamera()
    with pytest.raises(InputError, match="are parallel .* but parallel=False"):
        calibrate_twoplane(obs_from_pixels(cam, PAR, 8), parallel=False)
    with pytest.raises(InputError, match="are not parallel .* but parallel=True"):
        calibrate_twoplane(obs_from_pixels(cam, ORD, 8), parallel=True)
    assert calibrate_twoplane(obs_from_pixels(cam, PAR, 8), parallel=True, order=1).camera.parallel
    assert not calibrate_twoplane(obs_from_pixels(cam, ORD, 8), parallel=False, order=1).camera.parallel


@pytest.mark.parametrize(
    "order, pers, n1, n2, match",
    [
        (1, False, 3, 10, "3 points are too few for an order-1 mapping"),
        (2, False, 8, 20, "8 points are too few for an order-2 mapping"),
        (3, False, 20, 14, "14 points are too few for an order-3 mapping"),
        (2, True, 4, 5, "9 points .* too few for the order-2 model with the perspectivity"),
        (2, True, 3, 20, "3 points are too few"),
    ],
)
def test_too_few_points(order, pers, n1, n2, match):
    v = _views(SynthCamera(), PAR, n=6)
    rng = np.random.default_rng(5)
    views = []
    for view, n in zip(v, (n1, n2)):
        k = rng.choice(len(view), n, replace=False)
        views.append(View(view.name, view.object_points[k], view.image_points[k],
                          world_from_board=view.world_from_board))
    with pytest.raises(InputError, match=match):
        calibrate_twoplane(Observations((512, 512), views), order=order, perspectivity=pers)


def test_minimum_point_counts_are_enough():
    # TP2pers with 10 points in all (4 + 6 would do; corners and centre: evenly spread, paper §V-D)
    cam = SynthCamera()
    v = _views(cam, PAR, n=6)
    sel = ([0, 5, 30, 35, 14], [0, 5, 30, 35, 21])
    views = [View(x.name, x.object_points[k], x.image_points[k], world_from_board=x.world_from_board)
             for x, k in zip(v, sel)]
    res = calibrate_twoplane(Observations((512, 512), views), order=2, perspectivity=True)
    assert max(res.backprojection_rms_mm) < 1e-9  # 20 equations, 20 unknowns


def test_collinear_points():
    cam = SynthCamera(**PINHOLE)
    uv = np.column_stack([np.linspace(10, 500, 20), np.linspace(30, 480, 20)])
    views = _views(cam, PAR)
    xy = cam.plane_points(uv, PAR["Dis71"])
    views[1] = View("Dis71", np.column_stack([xy, np.zeros(20)]), uv, world_from_board=PAR["Dis71"])
    with pytest.raises(DegenerateGeometryError, match="'Dis71': the calibration points are collinear"):
        calibrate_twoplane(Observations((512, 512), views), order=1)


def test_coincident_planes():
    cam = SynthCamera()
    v = _views(cam, PAR)
    obj = v[0].object_points * 1.01
    twin = View("twin", obj, cam.project_correction(PAR["Dis36"].apply(obj)), world_from_board=PAR["Dis36"])
    with pytest.raises(DegenerateGeometryError, match="coincide"):
        calibrate_twoplane(Observations((512, 512), [v[0], twin]), order=1)


def test_centre_on_a_calibration_plane():
    cam = SynthCamera(**PINHOLE)
    # plane through the camera centre spanned by the camera's x and z axes (images onto v = v0)
    rx, rz = cam.R[0], cam.R[2]
    wb = Pose(np.column_stack([rx, rz, np.cross(rx, rz)]), cam.centre + 300 * rz)
    g = np.stack(np.meshgrid(np.linspace(-50, 50, 5), np.linspace(-100, 100, 5)), -1).reshape(-1, 2)
    obj = np.column_stack([g, np.zeros(len(g))])
    uv = cam.project_forward(wb.apply(obj))
    views = [_views(cam, PAR)[0], View("through", obj, uv, world_from_board=wb)]
    with pytest.raises(DegenerateGeometryError, match="'through'.*camera centre lies on"):
        calibrate_twoplane(Observations((512, 512), views), order=1)


def test_non_planar_board_points_and_bad_order():
    v = _views(SynthCamera(), PAR)
    obj = v[1].object_points.copy()
    obj[0, 2] = 1.0
    views = [v[0], View("Dis71", obj, v[1].image_points, world_from_board=v[1].world_from_board)]
    with pytest.raises(InputError, match="must lie on the board plane Z = 0"):
        calibrate_twoplane(Observations((512, 512), views), order=1)
    with pytest.raises(InputError, match="order must be 1, 2 or 3"):
        calibrate_twoplane(Observations((512, 512), v), order=4)


def test_an_unconverged_estimation_raises_unless_accepted():
    obs = obs_from_pixels(SynthCamera(), PAR, n=12)
    with pytest.raises(ConvergenceError, match=r"did not converge: .*estimation of A,C.*max_iterations=1\)") as e:
        calibrate_twoplane(obs, order=2, perspectivity=True, max_iterations=1)
    assert "raise max_iterations" in e.value.hint
    res = calibrate_twoplane(obs, order=2, perspectivity=True, max_iterations=1, accept_unconverged=True)
    assert not res.converged and res.iterations["A,C"] == 2
    assert calibrate_twoplane(obs, order=2, perspectivity=True).converged


def test_planes_close_together_for_the_working_distance_are_warned_about():
    """papers #6: planes 0.5 mm apart (0.1 px noise) put the centre 180 mm off without a word. Here (410 mm
    away) the centre is 29 mm off at 0.5 mm apart, 2.4 mm (0.6 %) at 5 mm, 0.014 mm at 350 mm; the
    expected error from the lever D/d (centre_lever_warnings) exceeds 1 % of the distance only at 0.5 mm,
    and the warning names the separation and the fix. On exact data (exact mappings) nothing is warned."""
    cam = SynthCamera(**PINHOLE)
    rng = np.random.default_rng(4)
    for sep, warned in ((0.5, True), (350.0, False)):
        planes = {"near": Pose(np.eye(3), [0, 0, 360.0]), "far": Pose(np.eye(3), [0, 0, 360.0 + sep])}
        obs = obs_from_pixels(cam, planes)
        views = [View(v.name, v.object_points, v.image_points + rng.normal(0, 0.1, v.image_points.shape),
                      world_from_board=v.world_from_board) for v in obs.views]
        res = calibrate_twoplane(Observations(obs.image_size, views, units="mm"), order=1, max_iterations=500)
        assert bool(res.warnings) == warned, (sep, res.warnings)
        if warned:
            assert len(res.warnings) == 1 and f"{sep:.3g} mm apart" in res.warnings[0]
            assert "farther apart" in res.warnings[0] and "perspective centre by about" in res.warnings[0]
            # lengths in the planes' own unit (it said mm for a set in metres: "0.0005 mm apart at 0.98 mm")
            m = [View(v.name, v.object_points / 1000, v.image_points,
                      world_from_board=Pose(v.world_from_board.R, v.world_from_board.t / 1000)) for v in views]
            w = calibrate_twoplane(Observations(obs.image_size, m, units="m"), order=1, max_iterations=500).warnings
            assert len(w) == 1 and " m apart at a working distance of 0.4" in w[0] and " mm" not in w[0], w
        assert not calibrate_twoplane(obs, order=1).warnings


def test_a_fit_at_its_minimum_warns_that_its_residuals_say_nothing():
    """Sixth round: TP2pers at 10 points (20 coordinates for its 17 + 3 unknowns) fitted exactly and measured
    6.6 mm (max 283 mm) off on the replica without a word; a fit with fewer than 1.5 coordinates per unknown
    (redundancy below u/2, where the error outgrows what the residuals show) warns, naming the points needed."""
    from planecal.sim.experiments.weima1994 import ReplicaConfig, _resampled, simulate_replica
    from planecal.solvers.twoplane.calibrate import saved_result

    obs = simulate_replica(ReplicaConfig(), np.random.default_rng(100)).observations["left"]

    def warnings(n, **kw):
        res = calibrate_twoplane(_resampled(obs, ("Dis36", "Dis71"), n), planes=("Dis36", "Dis71"), **kw)
        return [w for w in res.warnings if "coordinates for its" in w], res

    exact, res = warnings(10)
    assert len(exact) == 1 and exact[0].startswith(
        "the back-projections to the planes 'Dis36' and 'Dis71' (with the perspectivity): 10 points give 20 "
        "coordinates for its 20 unknowns: the fit is exact, so its residuals (")
    assert exact[0].endswith("use at least 15 points on the two planes (1.5 coordinates per unknown), or a lower order")
    assert [w for w in saved_result(res.camera).warnings if "coordinates for its" in w] == exact  # planecal show
    few, _ = warnings(14)
    assert len(few) == 1 and "14 points give 28 coordinates for its 20 unknowns, 8 beyond them: its residuals" in few[0]
    assert warnings(15)[0] == [] and warnings(200)[0] == []
    free, _ = warnings(18, perspectivity=False)  # 9 points a plane for 17 unknowns each
    assert [w.split(":")[0] for w in free] == ["the back-projection to plane 'Dis36'",
                                               "the back-projection to plane 'Dis71'"]
    assert all("use at least 13 points on plane" in w for w in free) and warnings(26, perspectivity=False)[0] == []
    tp1, _ = warnings(8, order=1)  # 16 coordinates for 8 + 3 unknowns
    assert len(tp1) == 1 and tp1[0].endswith("use at least 9 points on the two planes (1.5 coordinates per unknown)")
