"""CalibrationResult file round trip, including "not estimated" (NaN) values."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from planecal import InputError
from planecal.solvers.mmatrix import mmatrix
from planecal.solvers.results import CalibrationResult, nan_to_none


def test_nan_to_none_is_recursive():
    d = nan_to_none({"a": float("nan"), "b": [1.0, np.nan, {"c": np.float64("inf")}], "e": np.array([np.nan, 2.0])})
    assert d == {"a": None, "b": [1.0, None, {"c": None}], "e": [None, 2.0]}
    json.dumps(d, allow_nan=False)


def test_nan_to_none_converts_arrays_whole_with_none_where_not_finite():
    a = np.array([[1.5, np.nan], [-np.inf, 2.0]])
    assert nan_to_none(a) == [[1.5, None], [None, 2.0]]
    assert nan_to_none(np.array([[1, 2]])) == [[1, 2]] and nan_to_none(np.array([True])) == [True]
    assert all(type(x) is float for x in nan_to_none(np.array([0.25, 3.0])))


def test_result_to_dict_does_not_walk_every_residual(monkeypatch, rng):
    """A result's residuals (2 numbers a point: 1.4 million for 10 000 views of 70 points) were turned
    into lists and then walked number by number by nan_to_none: 1.1 s of a 1000-view save's 3.2 s.
    The walk now visits the fields, not the numbers."""
    import planecal
    from planecal.sim.scene import paper_camera, planar_grid, random_views, synthesize
    from planecal.solvers import results

    cam = paper_camera("opencv5")
    board = planar_grid(8, 6, 40.0)
    obs = synthesize(cam, random_views(rng, 40, cam, board, distance=(3000.0, 3500.0)), board, 0.3, rng)
    res = planecal.calibrate(obs, distortion=("k1", "k2"))
    calls = [0]
    walk = results.nan_to_none

    def counted(obj):
        calls[0] += 1
        return walk(obj)

    monkeypatch.setattr(results, "nan_to_none", counted)
    d = res.to_dict()
    n_numbers = sum(2 * len(v["residuals"]) for v in d["views"])
    assert n_numbers >= 40 * 2 * 20
    assert calls[0] < n_numbers / 2  # the fields (about 1500 here), not the numbers (was 7576 calls)
    assert d["views"][0]["residuals"] == np.round(res.residuals[0], 6).tolist()


def test_linear_result_with_nan_std_round_trips(tmp_path, rng):
    from planecal import Observations, Pose, get_model
    from planecal.geometry import R_from_rotvec

    # two parallel planes at known depths seen by a pinhole camera (M-matrix needs 3-D points)
    gx, gy = np.meshgrid(np.arange(8) * 20.0 - 70, np.arange(6) * 20.0 - 50)
    board = np.c_[gx.ravel(), gy.ravel(), np.zeros(48)]
    m = get_model("pinhole")
    p = [900.0, 1200.0, 330.0, 330.0, 0.0]  # every point inside the 512 x 512 image
    cam = Pose(R_from_rotvec([0.1, -0.15, 0.02]), np.array([10.0, -5.0, 0.0]))
    views = []
    for z in (400.0, 600.0):
        wb = Pose(np.eye(3), np.array([0.0, 0.0, z]))
        uv = m.project(p, (cam @ wb).apply(board)) + rng.normal(0, 0.05, (48, 2))
        views.append((board, uv, wb))
    obs = Observations.from_arrays([v[0] for v in views], [v[1] for v in views], (512, 512))
    for v, (_, _, wb) in zip(obs.views, views):
        v.world_from_board = wb
    res = mmatrix(obs)
    assert any(math.isnan(s) for s in res.std.values())
    path = res.save(tmp_path / "m.json")
    back = CalibrationResult.from_dict(json.loads(path.read_text()))
    for k, s in res.std.items():
        assert (math.isnan(s) and math.isnan(back.std[k])) or s == back.std[k]
    np.testing.assert_array_equal(back.camera.params, res.camera.params)
    assert back.cam_from_world is not None and back.method == res.method


# ------------------------------------------------------------------ warnings (issue 7)
def _noisy_calibration(sigma):
    """10 views of a 9 x 6 board by an 800 px camera (1280 x 960), pixel noise ``sigma``."""
    from planecal import calibrate
    from planecal.models.camera import Camera
    from planecal.sim.scene import planar_grid, random_views, synthesize

    cam = Camera("opencv5", np.array([800.0, 800.0, 639.5, 479.5, 0, 0, 0, 0, 0, 0]), (1280, 960))
    B = planar_grid(9, 6, 30.0)
    rng = np.random.default_rng(7)
    poses = random_views(rng, 10, cam, B, distance=(500, 700), tilt_deg=(20, 40), min_visible=1.0)
    return calibrate(synthesize(cam, poses, B, sigma, rng))


def test_a_result_far_from_plausible_carries_warnings(tmp_path):
    """Issue 7: 50 px noise gave fx far from the truth with exit 0 and no warning. Now the
    result (and its file, and the summary) says: RMS 129 x detector noise, fx and fy poorly
    determined (40 % std), implausible aspect. At 0.3 px noise there is no warning."""
    from planecal.report.summary import format_calibration

    good = _noisy_calibration(0.3)
    # 10 views of a board in the middle determine the camera, but not the 5 distortion terms at the
    # image corners (issue 10: that is said, with the unreliable standard deviations)
    assert [w for w in good.warnings if "image corners" not in w and "unreliable" not in w] == []
    bad = _noisy_calibration(50.0)
    text = "\n".join(bad.warnings)
    assert "reprojection RMS 64.5 px is 129 times the noise" in text
    assert "fx = 2429 ± 981 px is poorly determined (40% standard deviation)" in text
    assert "aspect ratio" in text
    summary = format_calibration(bad)
    assert summary.count("WARNING: ") == len(bad.warnings) >= 4
    back = CalibrationResult.from_dict(json.loads(bad.save(tmp_path / "bad.json").read_text()))
    assert back.warnings == bad.warnings
    # a file written before the field existed loads, without warnings
    d = json.loads((tmp_path / "bad.json").read_text())
    del d["warnings"]
    assert CalibrationResult.from_dict(d).warnings == []


def test_quality_warning_thresholds():
    from planecal.models.camera import Camera
    from planecal.solvers.results import quality_warnings

    def cam(fx, fy, cx, cy):
        return Camera("pinhole", np.array([fx, fy, cx, cy, 0.0]), (640, 480))

    assert quality_warnings(cam(800, 800, 320, 240), {"fx": 8.0, "fy": 8.0}, 4.9) == []
    w = quality_warnings(cam(271, 271, 320, -103), {"fx": 61.0, "fy": 1.0}, 0.4, where="camera 'a': ")
    assert len(w) == 3 and "standard deviations are unreliable" in w[2]  # (issue 10: with the finding on fx)
    assert w[0].startswith("camera 'a': the principal point (320.0, -103.0) lies outside the 640 x 480 image")
    assert "fx = 271 ± 61 px is poorly determined (23% standard deviation)" in w[1]
    assert quality_warnings(cam(800, 800, -0.5, 479.5), {}, 0.1) == []  # on the border of the image area
    assert "outside" in quality_warnings(cam(800, 800, 639.6, 240), {}, 0.1)[0]
    assert "RMS 5.1 px is 10 times" in quality_warnings(cam(800, 800, 320, 240), {}, 5.1)[0]
    with pytest.raises(InputError, match="fx must be positive"):
        cam(-800, 800, 320, 240)  # no camera: refused before any warning (solve_bundle raises for it)
    assert "aspect ratio fy/fx = 0.4" in quality_warnings(cam(800, 320, 320, 240), {}, 0.1)[0]
    assert quality_warnings(cam(800, 800, 320, 240), {"fx": float("nan")}, float("nan")) == []


def test_points_in_a_quarter_of_the_declared_image_give_a_warning():
    """Issue 7: a rig camera declared 1280 x 960 with the points of 640 x 480 images is
    accepted (the points are inside); the result says that image_size looks wrong."""
    from planecal.models.camera import Camera
    from planecal.solvers.results import quality_warnings

    cam = Camera("pinhole", np.array([800.0, 800.0, 639.5, 479.5, 0.0]), (1280, 960))
    pts = np.random.default_rng(0).uniform([20, 15], [620, 465], (200, 2))
    w = quality_warnings(cam, {}, 0.2, points=pts)
    assert len(w) == 1 and "top-left quarter of the declared 1280 x 960 image" in w[0]
    assert quality_warnings(cam, {}, 0.2, points=pts + [400, 300]) == []  # a small board in the middle: fine


def test_results_give_their_cameras_quantities():
    """K, dist, params and image_size of a single-camera and a rig camera's result are the camera's."""
    from planecal.models.camera import Camera
    from planecal.solvers.results import CameraQuantities
    from planecal.solvers.rig import RigCamera

    cam = Camera("opencv5", np.array([800.0, 790.0, 320.0, 240.0, 0.0, -0.2, 0.05, 1e-3, -2e-3, 0.01]), (640, 480))
    rig_cam = RigCamera("c0", cam, {}, [], np.zeros((0, 0)), 0.1, 0, [], np.zeros(0))
    assert isinstance(rig_cam, CameraQuantities) and issubclass(CalibrationResult, CameraQuantities)
    assert np.array_equal(rig_cam.K, cam.K) and np.array_equal(rig_cam.dist, cam.dist)
    assert rig_cam.image_size == (640, 480)
    assert rig_cam.params == dict(zip(cam.param_names, cam.params.tolist()))


def test_malformed_results_name_the_problem(tmp_path):
    """No views, warnings as a bare string, a missing key: a FileFormatError naming it, not a crash later."""
    from planecal import FileFormatError
    from planecal.io.zhang1998 import read_zhang1998
    from planecal.solvers.single import calibrate

    from conftest import DATA

    res = calibrate(read_zhang1998(DATA / "zhang1998"), distortion="k1,k2")
    d = json.loads(json.dumps(res.to_dict()))
    for edit, needle in ((lambda x: x.update(views=[]), "no views"),
                         (lambda x: x.update(warnings="oops"), "'warnings' must be a list of texts"),
                         (lambda x: x.pop("camera"), "missing key 'camera'")):
        bad = json.loads(json.dumps(d))
        edit(bad)
        with pytest.raises(FileFormatError, match=needle):
            CalibrationResult.from_dict(bad, "r.json")


def test_malformed_rig_results_name_the_problem():
    from planecal import FileFormatError
    from planecal.sim.rig_scene import random_rig_scene
    from planecal.sim.rig_scene import synthesize as rig_synthesize
    from planecal.solvers.rig import RigResult, calibrate_rig

    scene = random_rig_scene(2, 5, np.random.default_rng(3), skew=False)
    d = json.loads(json.dumps(calibrate_rig(rig_synthesize(scene, 0.1, np.random.default_rng(4))).to_dict()))
    assert RigResult.from_dict(json.loads(json.dumps(d))).frames
    for edit, needle in ((lambda x: x.update(frames={}), "no frames"), (lambda x: x.update(frames=[]), "no frames"),
                         (lambda x: x.update(warnings="oops"), "'warnings' must be a list of texts"),
                         (lambda x: x.pop("cam_from_ref"), "missing key 'cam_from_ref'"),
                         (lambda x: x.update(cam_from_ref=[1, 2]), "'cam_from_ref' must be an object, got a list")):
        bad = json.loads(json.dumps(d))
        edit(bad)
        with pytest.raises(FileFormatError, match=needle):
            RigResult.from_dict(bad, "rig.json")


def test_a_view_given_twice_is_named_in_the_warnings():
    from planecal import Observations
    from planecal.io.zhang1998 import read_zhang1998
    from planecal.observations import View
    from planecal.solvers.single import calibrate

    from conftest import DATA

    obs = read_zhang1998(DATA / "zhang1998")
    assert not [w for w in calibrate(obs, distortion="k1,k2").warnings if "same image points" in w]
    v = obs.views[1]
    twice = Observations(obs.image_size, obs.views + [View("copy", v.object_points, v.image_points.copy())])
    found = [w for w in calibrate(twice, distortion="k1,k2").warnings if "same image points" in w]
    assert len(found) == 1 and f"views {v.name!r} and 'copy'" in found[0]


def test_a_check_inside_a_result_file_keeps_its_message_and_hint_apart():
    from planecal import FileFormatError
    from planecal.io.zhang1998 import read_zhang1998
    from planecal.solvers.single import calibrate

    from conftest import DATA

    d = json.loads(json.dumps(calibrate(read_zhang1998(DATA / "zhang1998"), distortion="k1").to_dict()))
    d["observations"]["units"] = "furlong"
    with pytest.raises(FileFormatError) as info:
        CalibrationResult.from_dict(d, "r.json")
    assert "furlong" in info.value.message and "hint" not in info.value.message
    assert info.value.message.count("r.json") == 1 and info.value.hint


def test_rig_results_of_impossible_values_name_the_field():
    """The rig result's fields are checked as the camera result's (tests/io/test_results_load.py): one line each."""
    from planecal import FileFormatError
    from planecal.sim.rig_scene import random_rig_scene
    from planecal.sim.rig_scene import synthesize as rig_synthesize
    from planecal.solvers.rig import RigResult, calibrate_rig

    scene = random_rig_scene(2, 5, np.random.default_rng(3), skew=False)
    d = json.loads(json.dumps(calibrate_rig(rig_synthesize(scene, 0.1, np.random.default_rng(4))).to_dict()))
    cam0 = lambda x: x["cameras"]["cam0"]  # noqa: E731
    frame0 = lambda x: next(iter(x["frames"].values()))  # noqa: E731
    cases = [
        (lambda x: cam0(x)["camera"]["params"].__setitem__(0, 1e300), "cameras.cam0: camera fx = 1e+300 is not a"),
        (lambda x: cam0(x)["camera"].update(image_size="640x480"), "cameras.cam0: camera image_size must be a list"),
        (lambda x: cam0(x)["covariance"][0].__setitem__(0, -1.0), "'cameras.cam0.covariance' has the negative"),
        (lambda x: cam0(x)["covariance"].pop(), "'cameras.cam0.covariance' must be a list of 10 lists of 10 numbers"),
        (lambda x: cam0(x).update(rms=-1), "'cameras.cam0.rms' must be a non-negative number"),
        (lambda x: cam0(x).update(n_points=-1), "'cameras.cam0.n_points' must be a whole number >= 0"),
        (lambda x: cam0(x).update(std=[1]), "'cameras.cam0.std' must be an object, got a list"),
        (lambda x: x.update(cameras=[1]), "'cameras' must be an object, got a list"),
        (lambda x: x.update(rms=float("nan")), "'rms' must be a non-negative number, got NaN"),
        (lambda x: x.update(converged="yes"), "'converged' must be true or false"),
        (lambda x: x.update(redundancy=-1), "'redundancy' must be a whole number >= 0"),
        (lambda x: x.update(reference="nope"), "'reference' names 'nope', which is not one of the cameras"),
        (lambda x: x["cam_from_ref"].pop("cam1"), "'cam_from_ref' lacks camera 'cam1'"),
        (lambda x: x["cam_from_ref"]["cam1"]["R"][0].__setitem__(0, 5.0), "'cam_from_ref.cam1': a pose's R must be"),
        (lambda x: x["extrinsics_cov"]["cam1"].pop(), "'extrinsics_cov.cam1' must be a list of 6 lists of 6"),
        (lambda x: x["extrinsics_cov"]["cam1"][0].__setitem__(1, 1.0), "'extrinsics_cov.cam1' is not symmetric"),
        (lambda x: x["extrinsics_std"]["cam1"].update(t=[1, -2, 3]), "'extrinsics_std.cam1.t' must be a list of 3"),
        (lambda x: frame0(x)["std"].__setitem__(0, -1.0), ".std' must be a list of 6 numbers (or null), each >= 0"),
        (lambda x: frame0(x).update(rms=-1), ".rms' must be a non-negative number"),
        (lambda x: cam0(x)["K"][0].__setitem__(2, 1.0), "'cameras.cam0.K' disagrees with 'cameras.cam0.camera.params'"),
        (lambda x: cam0(x).update(image_size=[1, 2]),
         "'cameras.cam0.image_size' disagrees with 'cameras.cam0.camera.image_size' (cameras.cam0.image_size[0] is 1"),
        (lambda x: x.update(outliers=[["cam0", "f0", 3]]), "'outliers[0]' must be a list [camera, frame, point, resid"),
        (lambda x: x.update(outliers=[["cam0", "f0", 3, None]]), "'outliers[0] (residual px)' must be a non-negative"),
        (lambda x: x.update(reference="cam1"), "'cam_from_ref.cam1' is not the identity, but 'cam1' is the reference"),
        (lambda x: x["cam_from_ref"]["cam0"].update(t=[1.0, 0.0, 0.0]), "'cam_from_ref.cam0' is not the identity"),
        (lambda x: cam0(x)["std"].update(fx=3.0 * cam0(x)["std"]["fx"]), "'cameras.cam0.std.fx' is "),
    ]
    for edit, needle in cases:
        bad = json.loads(json.dumps(d))
        edit(bad)
        with pytest.raises(FileFormatError) as info:
            RigResult.from_dict(bad, "rig.json")
        msg = info.value.message
        assert msg.startswith("rig.json: ") and needle in msg and "\n" not in msg, (needle, msg)


def test_the_result_keeps_its_own_copy_of_the_observations(tmp_path):
    """``result.observations`` was the caller's object: shifting its points after calibrating made
    ``save`` write a file that planecal then called edited. The result keeps its own copy."""
    import planecal
    from planecal.models.camera import Camera
    from planecal.sim.scene import planar_grid, random_views, synthesize

    rng = np.random.default_rng(3)
    cam = Camera("opencv5", np.array([1000.0, 1001.0, 645.0, 478.0, 0, -0.2, 0.05, 0, 0, 0]), (1280, 960))
    B = planar_grid(10, 7, 30.0)
    obs = synthesize(cam, random_views(rng, 6, cam, B, distance=(500, 800), tilt_deg=(20, 45), min_visible=1.0),
                     B, 0.2, rng)
    res = planecal.calibrate(obs, distortion="k1,k2")
    assert res.observations is not obs
    before = [v.image_points.copy() for v in res.observations.views]
    for v in obs.views:
        v.image_points += 0.5
        v.object_points *= 2.0
    assert all(np.array_equal(a, v.image_points) for a, v in zip(before, res.observations.views))
    res.save(tmp_path / "r.json")
    back = planecal.load(tmp_path / "r.json")
    s = planecal.projection_uncertainty(back, np.array([[640.0, 480.0]]))  # (refuses a file whose observations
    assert np.all(np.isfinite(s))  # do not give its residuals)


def test_results_compare_by_identity():
    """api #5 (third round): == and `in` on a CalibrationResult raised numpy's ambiguous-truth error."""
    a, b = _noisy_calibration(0.3), _noisy_calibration(0.3)
    assert a == a and a != b and a in [b, a] and [b, a].index(a) == 1


def test_a_result_prints_as_a_one_line_summary_and_worst_views_checks_n(tmp_path):
    """f5-api #1: repr(result) was the generated one, every residual, pose and covariance entry (35 kB for 13
    views of 54 points: the output of a notebook cell ending in the result); f5-api #5: worst_views(-1) gave
    every view but the best (a slice), worst_views(2.5) a TypeError."""
    res = _noisy_calibration(0.3)
    text = repr(res)
    assert str(res) == text and "\n" not in text and len(text) < 250, text
    V = len(res.view_names)
    assert text.startswith(f"CalibrationResult(opencv5, 1280x960 px, {V} views, {res.n_points} points")
    assert f"fx {res.K[0, 0]:.6g}" in text and f"RMS {res.rms:.4g} px" in text and "converged" in text
    back = CalibrationResult.from_dict(json.loads(res.save(tmp_path / "r.json").read_text()))
    assert repr(back) == text
    assert [n for n, _ in res.worst_views(V + 5)] == [n for n, _ in res.worst_views(V)]
    assert res.worst_views(0) == [] and len(res.worst_views(np.int64(2))) == 2
    for bad in (-1, 2.5, "3", True, None):
        with pytest.raises(InputError, match="worst_views: n must be a whole number of views"):
            res.worst_views(bad)


def test_many_views_given_twice_are_one_warning():
    """f5-api #16: a folder given twice (every view repeated) gave one warning per copy: 1287 warnings for 1300
    views. Up to DUPLICATE_PAIRS_SHOWN copies keep a warning each; more are one warning naming the first."""
    from planecal.observations import View
    from planecal.solvers.results import DUPLICATE_PAIRS_SHOWN, duplicate_view_warnings

    rng = np.random.default_rng(0)
    views = [View(f"v{i}", np.c_[rng.uniform(0, 100, (6, 2)), np.zeros(6)], rng.uniform(0, 500, (6, 2)))
             for i in range(10)]
    copies = [View(f"{v.name}_copy", v.object_points, v.image_points.copy()) for v in views]
    assert duplicate_view_warnings(views) == []
    few = duplicate_view_warnings(views + copies[:DUPLICATE_PAIRS_SHOWN])
    assert len(few) == DUPLICATE_PAIRS_SHOWN and few[0].startswith("views 'v0' and 'v0_copy' have the same image")
    many = duplicate_view_warnings(views + copies, "camera 'a': ")
    assert many == ["camera 'a': 10 views have the same image points as an earlier view, pixel for pixel ('v0' and "
                    "'v0_copy', 'v1' and 'v1_copy', 'v2' and 'v2_copy' and 7 more): one image given twice counts "
                    "twice and makes the standard deviations too small; remove the copies"]
