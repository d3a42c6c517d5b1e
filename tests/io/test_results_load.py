"""planecal.load of planecal's own result files: every file planecal writes loads back, and the
values no calibration gives are refused with one line naming the file and the field."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

import planecal
from planecal import FileFormatError
from planecal.models import available_models, get_model
from planecal.models.camera import Camera
from planecal.sim.scene import planar_grid, random_views, random_views_fov, synthesize, wide_camera
from planecal.solvers.results import CalibrationResult

from conftest import confirm_equal

BOARD = planar_grid(9, 6, 30.0)

#: a typical lens of each perspective model (the wide ones: sim.scene.wide_camera's defaults)
LENSES = {
    "pinhole": {},
    "opencv5": {"k1": -0.2, "k2": 0.05, "p1": 1e-3, "p2": -5e-4, "k3": -0.01},
    "opencv8": {"k1": -0.2, "k2": 0.05, "k4": 0.01},
    "opencv12": {"k1": -0.2, "k2": 0.05, "s1": 1e-3},
    "photogrammetric": {"K1": -2e-7, "K2": 1e-13, "P1": 1e-7, "P2": -1e-7},
    "radial_correction": {"k1p": 2e-7},
    "radial_decentering": {"k1p": 2e-7, "p1p": 1e-7, "p2p": -1e-7},
}


def _camera(model: str) -> Camera:
    """A typical camera of ``model`` (a model registered later without a row in LENSES fails here: add one)."""
    m = get_model(model)
    if m.family == "wide":
        return wide_camera(model, 150.0)
    p = m.default_params(800.0, 805.0, 639.5, 479.5)
    for n, v in LENSES[model].items():
        p[m.index(n)] = v
    return Camera(model, p, (1280, 960))


@pytest.mark.parametrize("model", available_models())
def test_a_result_of_every_model_loads_back(tmp_path, model):
    """The checks of a result file refuse nothing planecal writes: a calibration of each model, saved, loads."""
    cam = _camera(model)
    rng = np.random.default_rng(len(model))
    if cam.lens.family == "wide":
        poses = random_views_fov(rng, 8, cam, BOARD, fov_deg=150.0)
    else:
        poses = random_views(rng, 8, cam, BOARD, distance=(500, 700), tilt_deg=(20, 40), min_visible=1.0)
    obs = synthesize(cam, poses, BOARD, 0.1, rng)
    res = planecal.calibrate(obs, model=model, distortion=list(LENSES.get(model, cam.lens.default_terms)) or "none")
    back = planecal.load(res.save(tmp_path / "camera.json"))
    assert back.camera.model == model
    confirm_equal(back.camera.params, res.camera.params, atol=0, what=model)
    confirm_equal(back.covariance, res.covariance, atol=0, what=f"{model} covariance")
    assert back.converged is res.converged and back.redundancy == res.redundancy
    for a, b in zip(back.poses, res.poses):
        confirm_equal(a.R, b.R, atol=0, what=f"{model} pose")


def test_linear_and_unrefined_results_load_back(tmp_path):
    """Results with "not estimated" fields (null std, covariance and sigma0): M-matrix, an unrefined rig."""
    from planecal.sim.rig_scene import random_rig_scene
    from planecal.sim.rig_scene import synthesize as rig_synthesize
    from planecal.solvers.mmatrix import mmatrix
    from planecal.solvers.rig import calibrate_rig

    cam = _camera("pinhole")
    m = cam.lens
    views = []
    from planecal import Observations, Pose
    from planecal.geometry import R_from_rotvec

    c_from_w = Pose(R_from_rotvec([0.1, -0.15, 0.02]), np.array([10.0, -5.0, 0.0]))
    for z in (400.0, 600.0):
        wb = Pose(np.eye(3), np.array([0.0, 0.0, z]))
        views.append((BOARD, m.project(cam.params, (c_from_w @ wb).apply(BOARD)), wb))
    obs = Observations.from_arrays([v[0] for v in views], [v[1] for v in views], cam.image_size)
    for v, (_, _, wb) in zip(obs.views, views):
        v.world_from_board = wb
    lin = mmatrix(obs)
    back = planecal.load(lin.save(tmp_path / "m.json"))
    assert np.isnan(back.covariance).all() == np.isnan(lin.covariance).all()
    scene = random_rig_scene(2, 5, np.random.default_rng(3), skew=False)
    rig_obs = rig_synthesize(scene, 0.1, np.random.default_rng(4))
    for kw in ({}, {"refine": False}):
        rig = calibrate_rig(rig_obs, **kw)
        back = planecal.load(rig.save(tmp_path / "rig.json", force=True))
        assert back.camera_names == rig.camera_names and back.converged is rig.converged
        assert np.isnan(back.sigma0) == np.isnan(rig.sigma0)


@pytest.fixture(scope="module")
def camera_file(tmp_path_factory):
    from planecal.io.zhang1998 import read_zhang1998

    from conftest import DATA

    res = planecal.calibrate(read_zhang1998(DATA / "zhang1998"), distortion="k1,k2")
    return json.loads(json.dumps(res.to_dict()))


def _set(*keys_and_value):
    *keys, value = keys_and_value

    def edit(d):
        for k in keys[:-1]:
            d = d[k]
        d[keys[-1]] = value
    return edit


# (edit, the message's words): each was loaded as it was, or failed with Python's or numpy's own text
BAD_CAMERA_RESULTS = [
    (_set("camera", "params", 0, 1e300), "camera fx = 1e+300 is not a plausible value"),
    (_set("camera", "params", 2, -1e13), "camera cx = -1e+13 is not a plausible value"),
    (_set("camera", "params", 1, 0), "camera fy must be positive"),
    (_set("covariance", 0, 0, None), "'covariance' has null entries among numbers"),
    (_set("covariance", 1, 1, -1.0), "'covariance' has the negative variance -1 at [1][1]"),
    (lambda d: d["covariance"][0].__setitem__(1, d["covariance"][0][1] * 2 + 1), "'covariance' is not symmetric"),
    (lambda d: d["covariance"].pop(), "'covariance' must be a list of 6 lists of 6 numbers (or null), got shape 5 x 6"),
    (lambda d: d.update(covariance=sum(d["covariance"], [])), "'covariance' must be a list of 6 lists of 6"),
    (_set("rms", -1), "'rms' must be a non-negative number, got -1"),
    (_set("rms", None), "'rms' must be a non-negative number, got null"),
    (_set("rms", float("nan")), "'rms' must be a non-negative number, got NaN"),
    (_set("sigma0", -0.5), "'sigma0' must be a non-negative number or null, got -0.5"),
    (_set("converged", "yes"), "'converged' must be true or false (a JSON boolean), got \"yes\""),
    (_set("converged", 1), "'converged' must be true or false"),
    (_set("redundancy", -3), "'redundancy' must be a whole number >= 0, got -3"),
    (_set("iterations", 2.5), "'iterations' must be a whole number >= 0, got 2.5"),
    (_set("views", 0, "rms", -1), "'views[0].rms' must be a non-negative number"),
    (_set("std", "fx", -1), "'std.fx' must be a non-negative number or null"),
    (_set("std", [1, 2]), "'std' must be an object, got a list"),
    (_set("free_parameters", "fx"), "'free_parameters' must be a list of parameter names, got \"fx\""),
    (_set("free_parameters", 0, "zz"), "'free_parameters': 'zz' is not a parameter of model"),
    (lambda d: d["camera"]["params"].pop(),
     "camera params must be a list of 10 numbers (fx, fy, cx, cy, skew, k1, k2, p1, p2, k3) for model 'opencv5', "
     "got 9 entries"),
    (_set("camera", "params", "abc"), "camera params must be a list of 10 numbers"),
    (_set("camera", [1]), "the camera entry must be an object with model, params and image_size, got a list"),
    (_set("camera", "image_size", "640x480"),
     "camera image_size must be a list of two positive integers [width, height], got '640x480'"),
    (lambda d: d["views"][0]["residuals"][0].pop(), "'views[0].residuals' must be a list of lists of 2 numbers"),
    (lambda d: d["views"][0]["pose_std"].pop(), "'views[0].pose_std' must be a list of 6 numbers"),
    (_set("views", 0, "cam_from_board", "R", 0, 0, 5.0), "'views[0].cam_from_board': a pose's R must be a rotation"),
    (_set("views", 0, "cam_from_board", [1, 2]), "'views[0].cam_from_board': a pose must be an object"),
    (_set("views", 0, [1]), "'views[0]' must be an object, got a list"),
    (_set("options", [1]), "'options' must be an object"),
    (_set("outliers", 5), "'outliers' must be a list, got 5"),
    (_set("outliers", [["view1", 3]]), "'outliers[0]' must be a list [view, point, residual px], got a list"),
    (_set("outliers", [["view1", "3", 1.5]]), "'outliers[0] (point)' must be a whole number >= 0, got \"3\""),
    (_set("removed_points", [["view1", 3, -1.5, 1]]),
     "'removed_points[0] (residual px)' must be a non-negative number, got -1.5"),
    (_set("removed_points", [[1, 3, 1.5, 1]]), "'removed_points[0] (view)' must be a text, got 1"),
    # the copies for other tools must agree with the camera (planecal reads the camera's params)
    (_set("K", 0, 0, 600.0), "field 'K' disagrees with 'camera.params' (K[0][0] is 600, the camera's"),
    (_set("dist", 1, 0.0), "field 'dist' disagrees with 'camera.params' (dist[1] is 0"),
    (_set("K", [1, 2]), "field 'K' must be a list of 3 lists of 3 numbers"),
    # the camera's image size against the saved observations; std against the covariance
    (lambda d: (d["camera"].update(image_size=[1280, 960]), d.pop("K"), d.pop("dist")),
     "field 'camera.image_size' is 1280 x 960 px but the saved observations are of 640 x 480 px images"),
    (_set("free_parameters", 0, "skew"), "field 'std.skew' is 0 but the covariance of 'free_parameters' gives skew"),
    (lambda d: d["std"].update(fx=2 * d["std"]["fx"]), "field 'std.fx' is "),
    (_set("stop_reason", ["x"]), "'stop_reason' must be a text, got a list"),
    (lambda d: d["views"][0]["residuals"].pop(), "field 'views[0].residuals' holds 255 points but 'views[0].n_points'"),
    (lambda d: (d["views"][0]["residuals"].pop(), d["views"][0].update(n_points=255)),
     "field 'views[0].residuals' holds 255 points but the saved observations of view"),
    (_set("views", 0, "residuals", []), "field 'views[0].residuals' holds 0 points"),
]


@pytest.mark.parametrize("edit, needle", BAD_CAMERA_RESULTS)
def test_a_camera_result_of_impossible_values_is_refused_naming_file_and_field(tmp_path, camera_file, edit, needle):
    d = copy.deepcopy(camera_file)
    edit(d)
    f = tmp_path / "r.json"
    f.write_text(json.dumps(d))
    with pytest.raises(FileFormatError) as info:
        planecal.load(f)
    msg = info.value.message
    assert needle in msg and msg.startswith(f"{f}: ") and "\n" not in msg, msg
    for python_text in ("object has no attribute", "reshape", "inhomogeneous", "could not convert", "indices"):
        assert python_text not in msg


@pytest.mark.parametrize("fmt", [[], {}, 5, None])
def test_a_format_that_is_no_text_is_unknown(tmp_path, camera_file, fmt):
    p = tmp_path / "r.json"
    p.write_text(json.dumps({**camera_file, "format": fmt}))
    with pytest.raises(FileFormatError, match="unknown format"):
        planecal.load(p)


@pytest.mark.parametrize("version", [True, "1", [1], 1.5, 2])
def test_a_version_that_is_not_the_integer_is_refused(tmp_path, camera_file, version):
    """``true`` is not version 1 (Python's True == 1 let it through)."""
    p = tmp_path / "r.json"
    p.write_text(json.dumps({**camera_file, "version": version}))
    with pytest.raises(FileFormatError, match="unsupported version"):
        planecal.load(p)


def test_an_intrinsics_file_whose_copies_were_edited_is_refused(tmp_path, camera_file):
    """K and dist of a planecal-intrinsics file are copies of its params: an edit there is named, not ignored."""
    from planecal.io.opencv import write_intrinsics_json

    cam = CalibrationResult.from_dict(copy.deepcopy(camera_file)).camera
    f = write_intrinsics_json(tmp_path / "i.json", cam)
    d = json.loads(f.read_text())
    assert planecal.load(f).params.tolist() == cam.params.tolist()
    cases = (("K", lambda x: x["K"][1].__setitem__(1, 1.0), "field 'K' disagrees with 'params' (K[1][1]"),
             ("dist", lambda x: x["dist"].__setitem__(0, 0.5), "field 'dist' disagrees with 'params'"),
             ("std", lambda x: x.update(std={"fx": -1}), "field 'std.fx' must be a non-negative number or null"),
             ("rms", lambda x: x.update(rms="x"), "field 'rms' must be a non-negative number, got \"x\""),
             ("stdname", lambda x: x.update(std={"zz": 1.0}), "field 'std': 'zz' is not a parameter of model"),
             ("warnings", lambda x: x.update(warnings=[1]), "field 'warnings' must be a list of strings"))
    for key, edit, needle in cases:
        bad = copy.deepcopy(d)
        edit(bad)
        g = tmp_path / f"{key}.json"
        g.write_text(json.dumps(bad))
        with pytest.raises(FileFormatError) as info:
            planecal.load(g)
        assert needle in info.value.message and info.value.message.startswith(f"{g}: "), info.value.message
        assert key not in ("K", "dist") or "params" in info.value.hint


def test_read_intrinsics_gives_what_the_file_holds(tmp_path, camera_file):
    """planecal.load of an intrinsics file gives its camera; read_intrinsics also its std, rms and warnings."""
    from planecal.io.opencv import write_intrinsics_json
    from planecal.io.results import read_intrinsics

    res = CalibrationResult.from_dict(copy.deepcopy(camera_file))
    f = write_intrinsics_json(tmp_path / "i.json", res.camera, std=res.std, rms=res.rms,
                              warnings=["the standard deviations are unreliable here"])
    held = read_intrinsics(f)
    assert held.camera.params.tolist() == planecal.load(f).params.tolist()
    assert held.std == pytest.approx(res.std) and held.rms == res.rms
    assert held.warnings == ["the standard deviations are unreliable here"]
    bare = read_intrinsics(write_intrinsics_json(tmp_path / "b.json", res.camera))
    assert bare.std == {} and bare.rms is None and bare.warnings == []
    with pytest.raises(FileFormatError, match="not a planecal-intrinsics file"):
        read_intrinsics(res.save(tmp_path / "r.json"))


def test_a_one_camera_camchain_or_cameras_txt_loads_as_a_camera(tmp_path):
    """docs/file_formats.md: a file of one camera loads as a Camera (Kalibr and COLMAP loaded a
    one-camera CameraRig); FILE:NAME still picks the camera by the file's own name."""
    from planecal.io import CameraRig, load_camera, load_rig
    from planecal.io.writers import export

    p = get_model("opencv5").default_params(800.0, 805.0, 639.5, 479.5)
    p[5] = -0.1  # (a camera without distortion reads back as the pinhole it is)
    cam = Camera("opencv5", p, (1280, 960))
    for fmt, name, entry in (("kalibr", "k.yaml", "cam0"), ("colmap", "cameras.txt", "1")):
        export(cam, fmt, tmp_path / name)
        got = planecal.load(tmp_path / name)
        assert isinstance(got, Camera) and not isinstance(got, CameraRig), fmt
        confirm_equal(got.params, cam.params, atol=1e-9, what=fmt)
        confirm_equal(load_camera(f"{tmp_path / name}:{entry}").params, cam.params, atol=1e-9, what=fmt)
        with pytest.raises(planecal.InputError, match="no camera 'cam9'"):
            load_camera(f"{tmp_path / name}:cam9")
        with pytest.raises(planecal.InputError, match="single camera, not a rig"):
            load_rig(tmp_path / name)


def _cm_rig():
    """A rig calibrated from observations whose units (cm) contradict their target (chessboard:9x6:30mm):
    Observations refuse such units when built; the result files of an older planecal (or edited ones) may still
    hold them, and every length is 10x too large in cm."""
    from planecal.sim.rig_scene import random_rig_scene
    from planecal.sim.rig_scene import synthesize as rig_synthesize

    scene = random_rig_scene(2, 6, np.random.default_rng(3), skew=False)
    good = rig_synthesize(scene, 0.1, np.random.default_rng(4))
    from planecal.observations import View

    target = "chessboard:9x6:30mm"  # (the simulated board is 9 x 6 points of 30 mm about its centre)
    cams = {n: planecal.Observations(o.image_size, [View(v.name, v.object_points + [120.0, 75.0, 0.0], v.image_points)
                                                    for v in o.views], target=target, units="mm")
            for n, o in good.cameras.items()}
    from planecal.targets import check_target_agreement

    for n, o in cams.items():  # (the simulated board is the target's: the good rig passes)
        check_target_agreement(o, n)
    with pytest.raises(planecal.InputError, match=r"^units 'cm' contradicts its target chessboard:9x6:30mm"):
        planecal.Observations(good.cameras[next(iter(cams))].image_size, [], target=target, units="cm")
    bad = {}
    for n, o in cams.items():  # (past the construction's check: as a file of an older planecal, or edited)
        bad[n] = planecal.Observations(o.image_size, o.views, target=target)
        bad[n].units = "cm"
    return planecal.calibrate_rig(planecal.RigObservations(cams)), planecal.calibrate_rig(planecal.RigObservations(bad))


def test_a_result_is_checked_against_its_own_target_on_load_and_before_any_export(tmp_path):
    """docs #8: a rig of observations 'units: cm' under a 30 mm target saved, loaded and exported to
    Kalibr with a 10x baseline, where the observations file itself is refused. planecal.load and
    every export check the saved observations (planecal.targets.check_target_agreement)."""
    from planecal.io.writers import export

    from conftest import run_cli

    good, bad = _cm_rig()
    assert planecal.load(good.save(tmp_path / "good.json")).camera_names == good.camera_names
    path = bad.save(tmp_path / "rig_cm.json")
    with pytest.raises(FileFormatError, match=r"rig_cm.json\W.*camera '\w+'.*: units 'cm' "
                                              r"contradicts its target chessboard:9x6:30mm"):
        planecal.load(path)
    with pytest.raises(planecal.InputError, match="units 'cm' contradicts its target"):
        export(bad, "kalibr", tmp_path / "chain.yaml")  # (in Python, never read from a file)
    code, _, err = run_cli("export", path, "--format", "kalibr", "-o", tmp_path / "chain.yaml")
    assert code == 2 and "units 'cm' contradicts its target chessboard:9x6:30mm" in err and "Traceback" not in err
    assert not (tmp_path / "chain.yaml").exists()
    d = json.loads((tmp_path / "good.json").read_text())  # a rig whose recorded unit was edited
    d["options"]["units"] = "cm"
    (tmp_path / "edited.json").write_text(json.dumps(d))
    with pytest.raises(FileFormatError, match=r"options.units\) is 'cm', but the saved observations of camera"):
        planecal.load(tmp_path / "edited.json")
    single = planecal.calibrate(bad.observations.cameras[bad.reference])
    with pytest.raises(FileFormatError, match="units 'cm' contradicts its target"):
        planecal.load(single.save(tmp_path / "cam_cm.json"))


def _rectification_yml(path, vertical=False):
    """A rectification.yml as planecal rectify writes it: two cameras 120 mm apart, f 500 px."""
    import cv2

    P1 = np.array([[500.0, 0, 320, 0], [0, 500, 240, 0], [0, 0, 1, 0]])
    P2 = P1.copy()
    P2[1 if vertical else 0, 3] = -500.0 * 120.0
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    for k, v in (("camera1", "left"), ("camera2", "right"), ("image_width", 640), ("image_height", 480),
                 ("R1", np.eye(3)), ("R2", np.eye(3)), ("P1", P1), ("P2", P2), ("Q", np.eye(4)),
                 ("vertical", int(vertical)), ("units", "mm")):
        fs.write(k, v)
    fs.release()
    return path


def test_a_rectification_file_is_named_as_such(tmp_path):
    """planecal.load of rectify's rectification.yml said 'no camera_matrix' (an OpenCV camera's field)."""
    from planecal.io.results import read_rectification

    for vertical in (False, True):
        f = _rectification_yml(tmp_path / f"rectification{vertical}.yml", vertical)
        rect = read_rectification(f)
        assert rect.names == ("left", "right") and rect.size == (640, 480) and rect.vertical == vertical
        assert rect.units == "mm" and rect.baseline == pytest.approx(120.0, rel=1e-12)
        with pytest.raises(FileFormatError) as info:
            planecal.load(f)
        assert "is a stereo rectification of cameras left and right" in info.value.message
        assert "planecal show prints it" in info.value.hint and "camera_matrix" not in info.value.message
    (tmp_path / "cam.json").write_text("{}")
    assert read_rectification(tmp_path / "cam.json") is None and read_rectification(tmp_path / "none.yml") is None


def test_loading_a_folder_says_it_is_a_folder(tmp_path):
    """f5-api #9: planecal.load(folder) and load_camera(folder) said "FOLDER: no such file" of a folder that is
    there (the command line said "is a folder"); a missing path still says no such file."""
    for f in (planecal.load, planecal.load_camera):
        with pytest.raises(FileFormatError, match=r" is a folder, not a file") as e:
            f(tmp_path)
        assert "no such file" not in str(e.value) and "camera.json" in e.value.hint
        with pytest.raises(FileFormatError, match="no such file"):
            f(tmp_path / "missing.json")
