"""Several starts of the single-camera bundle (issue 10 item 1)."""

from __future__ import annotations

import numpy as np
import pytest

from planecal import calibrate
from planecal.models.camera import Camera
from planecal.sim.scene import planar_grid, random_views, synthesize
from planecal.sim.weak import weak_dataset
from planecal.solvers.multistart import SEARCH_LABEL, focal_by_search


def test_good_data_cost_one_bundle(rng):
    cam = Camera("opencv5", np.array([1100.0, 1098.0, 652.0, 471.0, 0, -0.28, 0.09, 8e-4, -6e-4, -0.012]),
                 (1280, 960))
    B = planar_grid(10, 7, 30.0)
    obs = synthesize(cam, random_views(rng, 20, cam, B, distance=(500, 900), tilt_deg=(5, 45)), B, 0.3, rng)
    r = calibrate(obs)
    rows = r.init["starts"]
    assert r.init["start"] == rows[0]["start"] == "principal-lines"
    assert sum("cost" in s for s in rows) == 1  # the others lie in its basin (closed forms biased by k1 = -0.28)
    assert all(s["status"].startswith("in the basin of") for s in rows[1:])


def test_a_start_in_a_worse_minimum_loses_to_a_closed_form():
    """The issue's case: a start at fx = 430, cx = 1178 (what one start gave on a 12-corner ChArUco
    filmed by a 720p webcam) refined alone stops in a worse minimum; beside it the 1-D focal
    search, the closed form at the image centre and the principal lines, all refined fully on such
    weak data, reach a lower cost, nearer the truth (weak set 22: 12 corners, 52 partial views)."""
    ds = weak_dataset(22)
    c = Camera("opencv5", np.array([430.0, 430.0, 1178.0, 360.0, 0, 0, 0, 0, 0, 0]), (1280, 720))
    r = calibrate(ds.observations, initial_camera=c)
    rows = {s["start"]: s for s in r.init["starts"]}
    assert rows["given"]["status"] == "refined" and r.init["start"] != "given"
    assert rows[r.init["start"]]["cost"] < rows["given"]["cost"] * (1 - 1e-3)
    given_alone = calibrate(ds.observations.subset(range(len(ds.observations))), initial_camera=c)
    assert given_alone.rms == r.rms  # (the same call: the record is what decides)
    assert abs(r.params["fx"] - ds.camera.params[0]) < 0.05 * ds.camera.params[0]


def test_a_user_start_competes_with_the_closed_forms():
    ds = weak_dataset(2)
    r = calibrate(ds.observations, start={"fx": 3000.0, "fy": 3000.0})
    rows = r.init["starts"]
    assert rows[0]["start"] == "start" and rows[0]["intrinsics"][:2] == [3000.0, 3000.0]
    plain = calibrate(ds.observations)
    assert r.rms <= plain.rms * (1 + 1e-6)  # a bad user start cannot make it worse


def test_focal_search_recovers_a_noise_free_focal_length():
    K = np.array([[800.0, 0, 639.5], [0, 800.0, 479.5], [0, 0, 1]])
    Hs = []
    for a in (0.3, -0.4, 0.5):
        c, s = np.cos(a), np.sin(a)
        R = np.array([[1, 0, 0], [0, c, -s], [0, s, c]]) @ np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
        Hs.append(K @ np.c_[R[:, :2], [10.0, -5.0, 1000.0]])
    assert abs(focal_by_search(np.array(Hs), (639.5, 479.5), (1280, 960)) - 800.0) < 1e-3
    assert SEARCH_LABEL.startswith("focal length by a 1-D search")


def test_focal_lengths_at_the_centre_in_closed_form(rng):
    """Noise-free homographies of a pinhole with the principal point at the image centre: the
    closed form (OpenCV's start) recovers fx != fy, and with ``fix_aspect`` fx = fy, to rounding."""
    from planecal.geometry.rotation import R_from_rotvec
    from planecal.solvers.multistart import focal_at_centre

    c = np.array([639.5, 359.5])
    for fx, fy, fix_aspect in ((910.0, 905.0, False), (910.0, 910.0, True)):
        K = np.array([[fx, 0, c[0]], [0, fy, c[1]], [0, 0, 1.0]])
        Hs = []
        for _ in range(6):
            R = R_from_rotvec(rng.normal(0, 0.4, 3))
            Hs.append(K @ np.column_stack([R[:, 0], R[:, 1], [*rng.normal(0, 50, 2), 800.0]]))
        assert np.allclose(focal_at_centre(np.array(Hs), c, fix_aspect=fix_aspect), (fx, fy), rtol=1e-9)


def test_weak_sets_where_every_closed_form_failed_reach_opencvs_optimum():
    """Weak sets 50 and 6 (k1 = -0.35 and -0.30, 56 partial views): the closed forms give no start
    in the right basin (the 1-D search finds f = 300 px for a true 990 px) and the bundle from it
    does not converge; the staged refinement (focal length and k1 first) and the focal-length grid
    reach cv2.calibrateCamera's optimum (set 50) or a lower one (set 6, where OpenCV stops at
    RMS 3.0 px with fx = 247 for a true 913)."""
    import cv2

    for seed in (50, 6):
        ds = weak_dataset(seed)
        obs = ds.observations
        o = [v.object_points.astype(np.float64) for v in obs.views]
        i = [v.image_points.astype(np.float64) for v in obs.views]
        rms_cv = cv2.calibrateCamera(o, i, obs.image_size, None, None)[0]
        r = calibrate(obs)
        assert r.rms <= rms_cv * (1 + 1e-6), (seed, r.rms, rms_cv)
        assert abs(r.params["fx"] - ds.camera.params[0]) < 0.05 * ds.camera.params[0]


def test_the_extra_starts_are_built_only_when_tried(rng):
    """Only the paper's start has its poses before it is tried; a lazy start gives, when tried,
    exactly what building it in full gives (the principal lines with the principal point at the
    image centre: f, the exterior and the record)."""
    from planecal.geometry.homography import estimate_homographies
    from planecal.models import get_model
    from planecal.solvers.multistart import CENTRE_LABEL, closed_form_starts
    from planecal.solvers.principal_lines import initialize_principal_lines

    cam = Camera("opencv5", np.array([1100.0, 1098.0, 652.0, 471.0, 0, -0.28, 0.09, 8e-4, -6e-4, -0.012]),
                 (1280, 960))
    B = planar_grid(10, 7, 30.0)
    obs = synthesize(cam, random_views(rng, 12, cam, B, distance=(500, 900), tilt_deg=(5, 45)), B, 0.3, rng)
    obj, img, mask, _ = obs.padded(with_index=False)
    H = estimate_homographies(obj[..., :2], img, mask, max_iter=3).H
    centre = np.array([639.5, 479.5])
    starts, errors = closed_form_starts("principal-lines", get_model("opencv5"), H, obj, mask, obs.names,
                                        obs.image_size, centre, skew=False, fix_aspect=False, fix_pp=False)
    assert not errors and starts[0].label == "principal-lines" and starts[0].R0 is not None
    assert all(s.R0 is None and s.complete is not None for s in starts[1:])
    s = next(s for s in starts if s.label == CENTRE_LABEL)
    p0 = s.p0.copy()
    s.ready()
    pl = initialize_principal_lines(H, obj, mask, obs.names, fixed_pp=centre)
    np.testing.assert_array_equal(s.p0, p0)
    np.testing.assert_array_equal(p0[:4], [pl.f, pl.f, *centre])
    np.testing.assert_array_equal(s.R0, pl.R)
    np.testing.assert_array_equal(s.t0, pl.t)
    assert s.rec["lines_used"] == [n for n, u in zip(obs.names, pl.used) if u] and s.complete is None


def test_orthonormality_of_the_focal_search_is_that_of_k_inverse_h(rng):
    """The measure the 1-D search minimises, from per-view dot products, against its definition:
    the columns of ``K^-1 H`` formed explicitly (to rounding)."""
    from planecal.solvers.multistart import _orthonormality

    H = rng.normal(size=(7, 3, 3))
    pp = np.array([600.0, 350.0])
    f = np.array([300.0, 900.0, 2500.0])
    ref = []
    for fi in f:
        Kinv = np.linalg.inv(np.array([[fi, 0, pp[0]], [0, fi, pp[1]], [0, 0, 1.0]]))
        a, b = (Kinv @ H)[:, :, 0], (Kinv @ H)[:, :, 1]
        na, nb = np.linalg.norm(a, axis=1), np.linalg.norm(b, axis=1)
        ref.append(np.mean((np.sum(a * b, 1) / (na * nb)) ** 2 + ((na - nb) / (na + nb)) ** 2))
    np.testing.assert_allclose(_orthonormality(H, pp, f), ref, rtol=1e-12)


def test_fixed_start_values_hold_in_the_focal_grid_too():
    """Weak set 6 with k3 fixed at 0.01 is solved from the focal-length grid: k3 stays 0.01 there (the grid's
    starts had every term at 0, so a fixed value was silently replaced); a start that cannot be a camera or
    cannot take effect is refused."""
    from planecal import InputError

    r = calibrate(weak_dataset(6).observations, start={"k3": 0.01}, fix="k3", distortion="k1,k2,p1,p2,k3")
    assert "(grid)" in r.init["start"] and r.params["k3"] == 0.01 and "k3" not in r.free_names
    obs = weak_dataset(6).observations
    with pytest.raises(InputError, match="fx = -5 is not a focal length"):
        calibrate(obs, start={"fx": -5.0}, fix="fx")
    with pytest.raises(InputError, match="no effect with fix_principal_point=True"):
        calibrate(obs, start={"cx": 600.0}, fix_principal_point=True)


def test_the_true_camera_as_start_reaches_the_default_minimum():
    """A start the user gives is posed by planar PnP with its own distortion: from the true camera
    of weak set 10 (k1 = -0.2, 6-18 corners per view) the poses of the distorted points'
    homographies were up to 67 degrees off, and the bundle did not converge in 200 iterations.
    Now it reaches the minimum the default starts reach (the same on every weak set where OpenCV's
    K lies nearer the truth: docs/benchmarks.md, "Weak data")."""
    ds = weak_dataset(10)
    r = calibrate(ds.observations, initial_camera=ds.camera)
    rows = {s["start"]: s for s in r.init["starts"]}
    assert rows["given"]["status"] in ("won", "refined")
    default = calibrate(ds.observations)
    assert abs(r.rms - default.rms) <= 1e-6 * default.rms
    np.testing.assert_allclose(r.camera.params[:4], default.camera.params[:4], rtol=1e-3)


def test_views_that_stuck_in_mirrored_poses_get_a_continuation_start():
    """Weak set 126 (51 views of 6-23 corners, k1 = -0.29): every start's full bundle stopped at RMS
    0.327 px (one view had stuck in its mirrored pose), where cv2.calibrateCamera and the bundle from
    the true camera reach 0.2885 px; the winning start refined with its first distortion term alone
    first reaches that minimum."""
    import cv2

    ds = weak_dataset(126)
    obs = ds.observations
    r = calibrate(obs)
    rows = {s["start"]: s for s in r.init["starts"]}
    assert r.init["start"].endswith("with its first distortion term alone first")
    assert rows[r.init["start"]]["status"] == "won"
    rms_cv = cv2.calibrateCamera([v.object_points.astype(np.float64) for v in obs.views],
                                 [v.image_points.astype(np.float64) for v in obs.views], obs.image_size, None, None)[0]
    assert r.rms <= rms_cv * (1 + 1e-6)
    truth = calibrate(obs, initial_camera=ds.camera)
    assert abs(r.rms - truth.rms) <= 1e-6 * truth.rms
