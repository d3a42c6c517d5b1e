"""Projection uncertainty (src/planecal/report/uncertainty.py): its Jacobian, its block-wise covariance
against a dense one, and the prediction against Monte-Carlo re-calibrations."""

from __future__ import annotations

import numpy as np
import pytest

import planecal
from planecal.report.uncertainty import ProjectionUncertainty, monte_carlo_projection, reproject, rms_stdev
from planecal.solvers.reconstruct import NoObservationsError, rebuild_bundle

from .conftest import single_scene
from conftest import confirm_equal

PIXELS = np.array([[320.0, 240.0], [120.0, 100.0], [540.0, 400.0], [60.0, 420.0]])


def _fd_check(pu: ProjectionUncertainty, distance):
    """Largest relative difference between the analytic gradient and central differences of reproject()."""
    rb = pu.rebuilt
    prob = rb.problem
    G_r, G_e, _ = pu.gradient(PIXELS, distance)
    h = 1e-6
    worst = 0.0

    def q_of(dr, de):
        return reproject(rb, prob.retract(rb.state, dr, de), PIXELS, distance, camera=pu.camera)

    zr, ze = np.zeros(prob.n_r), np.zeros((prob.n_e, 6))
    for k in range(prob.n_r):
        d = zr.copy()
        d[k] = h
        num = (q_of(d, ze) - q_of(-d, ze)) / (2 * h)
        worst = max(worst, np.abs(num - G_r[:, :, k]).max() / max(np.abs(G_r[:, :, k]).max(), 1e-9))
    for f in (0, prob.n_e - 1):
        for j in range(6):
            d = ze.copy()
            d[f, j] = h
            num = (q_of(zr, d) - q_of(zr, -d)) / (2 * h)
            worst = max(worst, np.abs(num - G_e[:, f, :, j]).max() / max(np.abs(G_e[:, f, :, j]).max(), 1e-9))
    return worst


@pytest.mark.parametrize("distance", [400.0, None])
def test_gradient_matches_central_differences_single(single_result, distance):
    assert _fd_check(ProjectionUncertainty(single_result), distance) < 1e-5


@pytest.mark.parametrize("distance", [500.0, None])
def test_gradient_matches_central_differences_rig(rig_result, distance):
    # a camera that is not the reference: its pose is estimated too
    cam = [n for n in rig_result.cameras if n != rig_result.reference][0]
    assert _fd_check(ProjectionUncertainty(rig_result, cam), distance) < 1e-5


def test_reproject_at_the_solution_is_the_identity(single_result):
    rb = rebuild_bundle(single_result)
    for d in (300.0, None):
        confirm_equal(reproject(rb, rb.state, PIXELS, d), PIXELS, atol=1e-9, what="q+ at the solution")


def _dense(pu: ProjectionUncertainty, distance):
    """sigma0^2 G H^-1 G^T formed densely from the same normal equations."""
    rb = pu.rebuilt
    sys = rb.problem.linearize(rb.state)
    nr, ne = sys.H_rr.shape[0], sys.H_ee.shape[0]
    n = nr + 6 * ne
    H = np.zeros((n, n))
    H[:nr, :nr] = sys.H_rr
    H[:nr, nr:] = sys.H_re.reshape(nr, 6 * ne)
    H[nr:, :nr] = H[:nr, nr:].T
    for f in range(ne):
        H[nr + 6 * f : nr + 6 * f + 6, nr + 6 * f : nr + 6 * f + 6] = sys.H_ee[f]
    G_r, G_e, _ = pu.gradient(PIXELS, distance)
    G = np.concatenate([G_r, G_e.transpose(0, 2, 1, 3).reshape(len(PIXELS), 2, 6 * ne)], -1).reshape(-1, n)
    return rb.sigma0**2 * G @ np.linalg.solve(H, G.T)


@pytest.mark.parametrize("distance", [400.0, None])
def test_blockwise_covariance_equals_the_dense_one(single_result, distance):
    pu = ProjectionUncertainty(single_result)
    dense = _dense(pu, distance)
    blocks = pu.covariance(PIXELS, distance)
    for i in range(len(PIXELS)):
        confirm_equal(blocks[i], dense[2 * i : 2 * i + 2, 2 * i : 2 * i + 2], rtol=1e-7,
                      atol=1e-10 * np.abs(dense).max(), what=f"2x2 block {i}")
    Y = np.random.default_rng(3).normal(size=(len(PIXELS), 2, 3))
    confirm_equal(pu.covariance_apply(PIXELS, Y, distance).reshape(-1, 3), dense @ Y.reshape(-1, 3), rtol=1e-7,
                  atol=1e-10 * np.abs(dense).max() * 3, what="Sigma Y")


@pytest.mark.parametrize("distance", [500.0, None])
def test_covariance_sums_over_the_frames_without_a_per_frame_gradient(rig_result, distance, monkeypatch):
    """The covariance (and covariance_apply) formed the (pixels, frames, 2, 6) gradient and contracted it
    per frame: 4.3 s and ~0.7 GB of temporaries for the report's 2 x 768 pixels of a 2000-view result, 45 s and 1.6 GB
    for 10 000 views. The frames enter through sums taken once (the gradient is affine in each frame's
    position), so it costs pixels + frames: the same 2 x 2 blocks as the dense form, no gradient formed."""
    cam = [n for n in rig_result.cameras if n != rig_result.reference][0]
    pu = ProjectionUncertainty(rig_result, cam)
    dense = _dense(pu, distance)

    def no_gradient(*args, **kwargs):
        raise AssertionError("covariance formed the per-frame gradient")

    monkeypatch.setattr(pu, "gradient", no_gradient)
    blocks = pu.covariance(PIXELS, distance)
    for i in range(len(PIXELS)):
        confirm_equal(blocks[i], dense[2 * i : 2 * i + 2, 2 * i : 2 * i + 2], rtol=1e-7,
                      atol=1e-10 * np.abs(dense).max(), what=f"2x2 block {i}")
    Y = np.random.default_rng(5).normal(size=(len(PIXELS), 2, 3))  # (planecal diff's products, likewise)
    confirm_equal(pu.covariance_apply(PIXELS, Y, distance).reshape(-1, 3), dense @ Y.reshape(-1, 3), rtol=1e-7,
                  atol=1e-10 * np.abs(dense).max() * 3, what="Sigma Y")


def test_for_camera_is_the_camera_s_own_uncertainty(rig_result):
    names = list(rig_result.cameras)
    base = ProjectionUncertainty(rig_result, names[0])
    for n in names:
        other = base.for_camera(n)
        assert other.camera == n and other.rebuilt is base.rebuilt
        for d in (500.0, None):
            confirm_equal(other.covariance(PIXELS, d), ProjectionUncertainty(rig_result, n).covariance(PIXELS, d),
                          rtol=1e-12, atol=0.0, what=f"camera {n}")
    assert base.camera == names[0]
    with pytest.raises(planecal.InputError):
        base.for_camera("nope")


def test_public_api_shapes_and_values(single_result):
    q = np.stack([PIXELS[:3], PIXELS[1:]])  # (2, 3, 2)
    sd = planecal.projection_uncertainty(single_result, q, 400.0)
    cov = planecal.projection_uncertainty(single_result, q, 400.0, covariance=True)
    assert sd.shape == (2, 3) and cov.shape == (2, 3, 2, 2)
    confirm_equal(sd, rms_stdev(cov), rtol=1e-12, what="stdev = sqrt(trace / 2)")
    confirm_equal(sd[0, 1:], sd[1, :2], rtol=1e-12, what="same pixels, same sigma")
    assert np.all(np.isfinite(sd)) and np.all(sd > 0)


def test_uncertainty_grows_away_from_the_observed_region(single_result):
    # the boards cover the image centre; the corners are extrapolated
    centre, corner = planecal.projection_uncertainty(single_result, [[320.0, 240.0], [100.0, 100.0]], None)
    assert corner > 2 * centre


def test_monte_carlo_recalibration_single_camera():
    """The prediction against full re-calibrations (planecal.calibrate, initialisation included) from
    new noise on the same views, seen through the frame-fixed mapping of the module docstring."""
    poses, obs0 = single_scene(21, n_views=12, sigma=0.2)
    from planecal.sim.scene import synthesize

    from .conftest import BOARD, CAMERA

    res0 = planecal.calibrate(obs0)
    rb0 = rebuild_bundle(res0)
    q = PIXELS[:3]
    pred = {d: planecal.projection_uncertainty(res0, q, d) for d in (400.0, None)}
    rng = np.random.default_rng(5)
    samples = {d: [] for d in pred}
    trials = 100
    for _ in range(trials):
        res = planecal.calibrate(synthesize(CAMERA, poses, BOARD, 0.2, rng))
        st = rebuild_bundle(res).state
        for d in pred:
            samples[d].append(reproject(rb0, st, q, d))
    for d, s in samples.items():
        dev = np.array(s) - np.mean(s, 0)
        mc = rms_stdev(np.einsum("tni,tnj->nij", dev, dev) / (trials - 1))
        # 100 trials estimate a standard deviation to ~5 %: 15 % is three of those
        confirm_equal(mc, pred[d] * (0.2 / res0.sigma0), rtol=0.15, what=f"Monte-Carlo sigma at distance {d}")


def test_monte_carlo_bootstrap_rig(rig_result):
    """A non-reference camera at a finite distance, where its estimated pose enters the uncertainty."""
    cam = [n for n in rig_result.cameras if n != rig_result.reference][-1]
    q = np.array([[255.0, 255.0], [60.0, 80.0], [450.0, 430.0]])
    mc = monte_carlo_projection(rig_result, q, 500.0, camera=cam, trials=120, seed=4)
    confirm_equal(mc.stdev, mc.predicted, rtol=0.15, what=f"rig camera {cam}")


def test_bad_arguments(single_result, rig_result):
    with pytest.raises(planecal.InputError, match=r"shape \(\.\.\., 2\)"):
        planecal.projection_uncertainty(single_result, [1.0, 2.0, 3.0], 100.0)
    with pytest.raises(planecal.InputError, match="distance must be positive"):
        planecal.projection_uncertainty(single_result, PIXELS, -1.0)
    with pytest.raises(planecal.InputError, match="several cameras"):
        planecal.projection_uncertainty(rig_result, PIXELS, 100.0)
    with pytest.raises(planecal.InputError, match="no camera named 'nope'"):
        planecal.projection_uncertainty(rig_result, PIXELS, 100.0, camera="nope")
    # (a single camera named: was "no camera named 'left' in the result (cameras: camera)")
    with pytest.raises(planecal.InputError, match="camera 'left': a single-camera result has no camera names"):
        planecal.projection_uncertainty(single_result, PIXELS, 100.0, camera="left")
    with pytest.raises(planecal.InputError, match="trials"):
        monte_carlo_projection(single_result, PIXELS, None, trials=1)
    # a two-plane model: named as such, with its own uncertainty (f5-report: "a TwoPlaneCamera is not ...")
    from planecal.solvers.reconstruct import rebuild_bundle

    class TwoPlaneLike:  # (the attribute a two-plane model and its result's camera have)
        Bbar = None

    with pytest.raises(planecal.InputError, match="a two-plane model is not a bundle-adjusted") as e:
        rebuild_bundle(TwoPlaneLike())
    assert "bootstrap" in e.value.hint


def test_result_without_observations_says_so(single_result):
    d = single_result.to_dict()
    del d["observations"]  # a file written before results carried their observations
    old = planecal.CalibrationResult.from_dict(d)
    with pytest.raises(NoObservationsError, match="holds no observations"):
        planecal.projection_uncertainty(old, PIXELS, None)


def test_tsai_and_mmatrix_results_hold_their_observations_and_say_they_have_no_covariance(tmp_path):
    """papers #5 / docs #4: Tsai and M-matrix results held no observations, so the report lost its residual
    and coverage sections, measure wrote units null, and the uncertainty blamed "a planecal that did not save
    them" (calibrate again: the same). They now hold them (and their unit), and the uncertainty names the
    method."""
    from planecal.report.html import render_report
    from planecal.sim.experiments.weima1994 import VARIANTS, simulate_replica
    from planecal.solvers.mmatrix import mmatrix
    from planecal.solvers.tsai import tsai

    rep = simulate_replica(VARIANTS["radial"], np.random.default_rng(5))
    obs = rep.observations["left"]
    obs = planecal.Observations(obs.image_size, obs.views, obs.target, "mm")
    for res in (mmatrix(obs), tsai(obs)):
        assert res.observations is not None and res.observations.units == "mm"
        back = planecal.load(res.save(tmp_path / f"{res.method}.json"))
        assert back.observations is not None and back.observations.units == "mm"
        assert [len(v) for v in back.observations.views] == [len(v) for v in obs.views]
        with pytest.raises(planecal.InputError, match=f"a '{res.method}' result has no bundle adjustment") as e:
            projection_uncertainty_of(back)
        assert not isinstance(e.value, NoObservationsError) and "did not save" not in str(e.value)
        page = render_report(back)
        assert "did not save" not in page and "Residual vectors" in page


def projection_uncertainty_of(result):
    return planecal.projection_uncertainty(result, [[320.0, 240.0]], 500.0)


def test_held_intrinsics_add_their_propagated_covariance():
    """A rig whose intrinsics were given with a covariance and kept fixed (report #3: the held camera's
    projection uncertainty left that covariance out): ``covariance = conditional + D Sigma_k D^T`` with
    ``D`` the projection's derivative by the held intrinsics through the re-solved rig, checked by central
    differences of :func:`reproject` over re-calibrations with the intrinsics moved; ``covariance_apply``
    agrees; ``held_intrinsics=False`` is the conditional one."""
    from planecal.models import Camera
    from planecal.sim.rig_scene import random_rig_scene, synthesize
    from planecal.solvers.bundle import BundleState

    sc = random_rig_scene(2, 8, np.random.default_rng(11), model="pinhole", skew=False)
    calib = random_rig_scene(2, 10, np.random.default_rng(11), model="pinhole", skew=False)
    rng = np.random.default_rng([21, 0])
    cal, obs = synthesize(calib, 0.3, rng), synthesize(sc, 0.3, rng)
    intr = {n: planecal.calibrate(cal.cameras[n], distortion="none") for n in sc.names}
    res = planecal.calibrate_rig(obs, intrinsics=intr, skew=False)
    pu = ProjectionUncertainty(res, "cam1")
    cond = ProjectionUncertainty(res, "cam1", held_intrinsics=False)
    rb = pu.rebuilt
    bare = {n: r.camera for n, r in intr.items()}
    moved, steps, sig = [], [], []  # (the rig re-solved with each held parameter moved by +-h)
    for n in sc.names:
        k = intr[n]
        for q in k.free_names:
            i = k.camera.param_names.index(q)
            h = 1e-4 * max(1.0, abs(k.camera.params[i]))
            pair = []
            for s in (1, -1):
                p = k.camera.params.copy()
                p[i] += s * h
                cams = dict(bare, **{n: Camera(k.camera.model, p, k.camera.image_size)})
                r = planecal.calibrate_rig(obs, intrinsics=cams, skew=False)
                pair.append(BundleState([r.cameras[m].camera.params for m in sc.names],
                                        np.stack([r.cam_from_ref[m].R for m in sc.names]),
                                        np.stack([r.cam_from_ref[m].t for m in sc.names]),
                                        np.stack([r.frames[f].R for f in rb.frame_names]),
                                        np.stack([r.frames[f].t for f in rb.frame_names]), np.zeros((0, 3))))
            moved.append(pair)
            steps.append(h)
        sig.append(k.covariance)
    S = np.zeros((len(steps),) * 2)
    S[:4, :4], S[4:, 4:] = sig
    for distance in (None, 800.0):
        D = np.stack([(reproject(rb, a, PIXELS, distance, camera="cam1") - reproject(rb, b, PIXELS, distance,
                                                                                     camera="cam1")) / (2 * h)
                      for (a, b), h in zip(moved, steps)], -1)  # (N, 2, n_k)
        want = cond.covariance(PIXELS, distance) + np.einsum("nik,kl,njl->nij", D, S, D)
        got = pu.covariance(PIXELS, distance)
        confirm_equal(got, want, rtol=2e-3, atol=2e-3 * np.abs(want).max(), what="held-intrinsics covariance")
        assert np.max(rms_stdev(got) / rms_stdev(cond.covariance(PIXELS, distance))) > 2  # (not negligible here)
        dense = np.zeros((2 * len(PIXELS),) * 2)  # (covariance_apply of the unit vectors: the joint covariance)
        for j in range(2 * len(PIXELS)):
            e = np.zeros((len(PIXELS), 2, 1))
            e.reshape(-1)[j] = 1.0
            dense[:, j] = pu.covariance_apply(PIXELS, e, distance).reshape(-1)
        confirm_equal(dense, dense.T, rtol=1e-9, atol=1e-12 * np.abs(dense).max(), what="apply symmetric")
        for n in range(len(PIXELS)):
            confirm_equal(dense[2 * n:2 * n + 2, 2 * n:2 * n + 2], got[n], rtol=1e-8, atol=1e-12, what="apply diagonal")


def test_bad_argument_types_are_refused(single_result):
    """api #6/#7 (third round): covariance="no" returned the covariance, distance=True was taken as
    1 board unit, complex pixels raised float()'s TypeError, seed=-1 and sigma="a" numpy's."""
    with pytest.raises(planecal.InputError, match="covariance must be True or False"):
        planecal.projection_uncertainty(single_result, PIXELS, covariance="no")
    with pytest.raises(planecal.InputError, match="distance must be a positive number .*got True"):
        planecal.projection_uncertainty(single_result, PIXELS, True)
    with pytest.raises(planecal.InputError, match="pixels: .*complex"):
        planecal.projection_uncertainty(single_result, [[640 + 1j, 480]])
    with pytest.raises(planecal.InputError, match="seed must be at least 0"):
        monte_carlo_projection(single_result, PIXELS, trials=3, seed=-1)
    with pytest.raises(planecal.InputError, match="sigma must be a positive number"):
        monte_carlo_projection(single_result, PIXELS, trials=3, sigma="a")
