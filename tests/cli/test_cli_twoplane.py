"""The real `planecal` commands calibrate-twoplane, correct-radial and measure, run as subprocesses."""

from __future__ import annotations

import copy
import json
import re
from pathlib import Path

import numpy as np
import pytest

from planecal.geometry.pose import Pose
from planecal.geometry.rotation import Rx
from planecal.models.camera import PosedCamera
from planecal.observations import Observations, View
from planecal.sim.experiments.weima1994 import ReplicaConfig, replica_project, simulate_replica
from planecal.solvers.measure import measure
from planecal.solvers.radial_invariants import RadialCorrection, cm_matrix, estimate_radial_correction
from planecal.solvers.tsai import tsai
from planecal.solvers.twoplane import TwoPlaneCamera, calibrate_twoplane

from conftest import confirm_equal
from conftest import run_cli as run


def bad(args, *needles, out: Path | None = None):
    """The command fails with exit code 2, every needle in its stderr, no traceback, no output file."""
    code, stdout, err = run(*args)
    assert code == 2, (code, stdout, err)
    assert "Traceback" not in err and err.startswith("error: "), err
    for n in needles:
        assert n in err, (n, err)
    if out is not None:
        assert not out.exists()
    return err


CAL = ("Dis36", "Dis71")


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    """The replica's two cameras (0.05 px noise), their observation files and Dis56 image points."""
    d = tmp_path_factory.mktemp("wm")
    rep = simulate_replica(ReplicaConfig(planes_cm=(36, 56, 71)), np.random.default_rng(4))
    files = {}
    for c, obs in rep.observations.items():
        files[c] = d / f"{c}.json"
        obs.save(files[c])
    ids = rep.common_ids("Dis56")
    pix = [rep.pixels(c, "Dis56", ids) for c in ("left", "right")]
    pts = d / "points.json"
    pts.write_text(json.dumps({"format": "planecal-image-points", "version": 1,
                               "points": [p.tolist() for p in pix], "ids": ids.tolist()}))
    return {"dir": d, "rep": rep, "obs": files, "points": pts, "pix": pix, "ids": ids}


def _edit_obs(src: Path, dst: Path, edit) -> Path:
    d = json.loads(src.read_text())
    edit(d)
    dst.write_text(json.dumps(d))
    return dst


def test_calibrate_twoplane_measure_round_trip(data, tmp_path):
    models = {}
    for c in ("left", "right"):
        models[c] = tmp_path / f"tp_{c}.json"
        code, out, err = run("calibrate-twoplane", data["obs"][c], "--planes", "Dis36,Dis71", "--margin", "60",
                             "-o", models[c])
        assert code == 0, err
        assert "order 2, with the perspectivity" in out and "1 = Dis36, 2 = Dis71" in out and "parallel" in out
        assert "back-projection" in out and " mm" in out and " px" in out and "Lemma 3" in out
        assert json.loads(models[c].read_text())["format"] == "planecal-twoplane"
        # the file is the model the API computes from the same observations
        api = calibrate_twoplane(Observations.load(data["obs"][c]), planes=CAL, margin=60).camera
        cam = TwoPlaneCamera.load(models[c])
        confirm_equal(cam.centre, api.centre, atol=1e-9, what="centre from the file vs the API")
        # and the perspective centre is the true camera centre (0.05 px noise: within a few mm)
        true = data["rep"].config.cameras[0 if c == "left" else 1].cam_from_world.centre
        confirm_equal(cam.centre, true, atol=3.0, what=f"{c} centre vs truth (mm)")
    out3 = tmp_path / "p3.json"
    code, out, err = run("measure", "--camera", models["left"], "--camera", models["right"], data["points"],
                         "-o", out3)
    assert code == 0, err
    n = len(data["ids"])
    assert f"{n}/{n} points measured" in out and "closest-approach distance" in out
    d = json.loads(out3.read_text())
    # the summary names the recorded unit (it said "(world units)" while the file said mm)
    assert d["units"] == "mm" and out.splitlines()[-2].endswith("(mm)") and "world units" not in out
    assert d["format"] == "planecal-points3d" and d["ids"] == data["ids"].tolist() and all(d["valid"])
    api = measure([TwoPlaneCamera.load(models["left"]), TwoPlaneCamera.load(models["right"])], data["pix"])
    confirm_equal(np.array(d["points"]), api.points, atol=1e-9, what="CLI points vs the API")
    confirm_equal(np.array(d["distance"]), api.distance, atol=1e-9, what="CLI distances vs the API")
    truth = data["rep"].recorded_points("Dis56", data["ids"])
    err3 = np.linalg.norm(api.points - truth, axis=1)
    assert err3.mean() < 0.3 and err3.max() < 1.0, (err3.mean(), err3.max())
    # an existing output is not overwritten
    bad(["measure", "--camera", models["left"], "--camera", models["right"], data["points"], "-o", out3],
        "exists", "--force")


def test_measure_known_plane_cameras(data, tmp_path):
    """planecal-camera results with cam_from_world (Tsai; C'M-matrix with its correction) and a two-plane model."""
    files, cams = {}, {}
    for c in ("left", "right"):
        obs = Observations.load(data["obs"][c])
        cal = Observations(obs.image_size, [v for v in obs.views if v.name in CAL])
        r = tsai(cal)
        files[f"tsai_{c}"] = r.save(tmp_path / f"tsai_{c}.json")
        cams[f"tsai_{c}"] = PosedCamera(r.camera, r.cam_from_world)
        corr = estimate_radial_correction(Observations(obs.image_size, [v for v in obs.views if v.name == "Dis56"]))
        cm = cm_matrix(cal, corr)
        files[f"cm_{c}"] = cm.result.save(tmp_path / f"cm_{c}.json")
        cams[f"cm_{c}"] = cm.posed_camera()
    tp_right = calibrate_twoplane(Observations.load(data["obs"]["right"]), planes=CAL, margin=60).camera
    files["tp_right"] = tp_right.save(tmp_path / "tp_right.json")
    cams["tp_right"] = tp_right
    for a_, b_ in (("tsai_left", "tsai_right"), ("cm_left", "tp_right")):
        out3 = tmp_path / f"{a_}_{b_}.json"
        code, out, err = run("measure", "--camera", files[a_], "--camera", files[b_], data["points"], "-o", out3,
                             "-q")
        assert code == 0 and out == "", err
        got = np.array(json.loads(out3.read_text())["points"])
        api = measure([cams[a_], cams[b_]], data["pix"])
        confirm_equal(got, api.points, atol=1e-9, what=f"{a_} + {b_}: CLI vs API")
        truth = data["rep"].recorded_points("Dis56", data["ids"])
        assert np.linalg.norm(got - truth, axis=1).max() < 2.0


def test_correct_radial(data, tmp_path):
    out = tmp_path / "corr.json"
    code, stdout, err = run("correct-radial", data["obs"]["left"], "--views", "Dis56", "-o", out)
    assert code == 0, err
    assert "distortion centre" in stdout and "k1' =" in stdout and "condition" in stdout and "before" in stdout
    corr = RadialCorrection.load(out)
    obs = Observations.load(data["obs"]["left"])
    api = estimate_radial_correction(Observations(obs.image_size, [v for v in obs.views if v.name == "Dis56"]))
    confirm_equal(corr.centre, api.centre, atol=1e-9, what="centre, CLI vs API")
    confirm_equal(corr.k1p, api.k1p, rtol=1e-12, what="k1', CLI vs API")
    # the replica's left camera: k1' = 1.307e-7 (decentering and noise bias it by a few per cent)
    confirm_equal(corr.k1p, 1.307e-7, rtol=0.1, what="k1' vs truth")
    confirm_equal(corr.k, 1428.3 / 929.7, rtol=0.05, what="k = fy/fx vs truth")
    bad(["correct-radial", data["obs"]["left"], "--views", "Dis99", "-o", tmp_path / "x.json"],
        "no view named 'Dis99'", out=tmp_path / "x.json")


# ----------------------------------------------------------------------------- bad input
def test_parallel_planes_given_as_ordinary(data, tmp_path):
    out = tmp_path / "m.json"
    bad(["calibrate-twoplane", data["obs"]["left"], "--planes", "Dis36,Dis71", "--ordinary", "-o", out],
        "--ordinary was given", "are parallel", "--parallel", out=out)


def test_ordinary_planes_given_as_parallel(tmp_path):
    """Plane Dis71 tilted by 10 deg about X: --parallel must be refused."""
    cfg = ReplicaConfig(p1=0.0, p2=0.0, sigma_px=0.0)
    cam = cfg.cameras[0]
    board = cfg.board()
    poses = {"Dis36": Pose(np.eye(3), [0.0, 0.0, 360.0]), "Dis71": Pose(Rx(np.radians(10.0)), [0.0, 0.0, 710.0])}
    views = []
    for n, p in poses.items():
        uv = replica_project(cam, cfg, p.apply(board))
        keep = np.all((uv >= 0) & (uv <= 511), 1)
        views.append(View(n, board[keep], uv[keep], world_from_board=p))
    src = Observations((512, 512), views).save(tmp_path / "tilted.json")
    out = tmp_path / "m.json"
    bad(["calibrate-twoplane", src, "--parallel", "-o", out], "--parallel was given", "not parallel", "10 deg",
        "--ordinary", out=out)
    code, stdout, err = run("calibrate-twoplane", src, "--ordinary", "-o", out)  # the right choice works
    assert code == 0 and "ordinary position (C1-C5)" in stdout, err


def test_too_few_points_for_the_order(data, tmp_path):
    def keep8(d):
        for v in d["views"]:
            for k in ("object_points", "image_points", "ids"):
                v[k] = v[k][::7][:8]

    src = _edit_obs(data["obs"]["left"], tmp_path / "few.json", keep8)
    out = tmp_path / "m.json"
    bad(["calibrate-twoplane", src, "--order", "2", "--no-perspectivity", "-o", out], "8 points are too few",
        "order-2", out=out)
    code, _, err = run("calibrate-twoplane", src, "--order", "1", "--no-perspectivity", "-o", out)
    assert code == 0, err


def test_collinear_points_only(data, tmp_path):
    def one_row(d):
        v = d["views"][0]
        rows = [i for i, p in enumerate(v["object_points"]) if p[1] == 0.0]
        for k in ("object_points", "image_points", "ids"):
            v[k] = [v[k][i] for i in rows]

    src = _edit_obs(data["obs"]["left"], tmp_path / "row.json", one_row)
    out = tmp_path / "m.json"
    bad(["calibrate-twoplane", src, "--planes", "Dis36,Dis71", "-o", out], "'Dis36'", "collinear", out=out)


def test_unknown_plane_transforms(data, tmp_path):
    def strip(d):
        for v in d["views"]:
            v.pop("world_from_board")

    src = _edit_obs(data["obs"]["left"], tmp_path / "bare.json", strip)
    out = tmp_path / "m.json"
    bad(["calibrate-twoplane", src, "-o", out], "without known plane transforms", "world_from_board", out=out)


def test_camera_file_of_the_wrong_kind(data, tmp_path):
    out = tmp_path / "p3.json"
    obs = Observations.load(data["obs"]["left"])
    r = tsai(Observations(obs.image_size, [v for v in obs.views if v.name in CAL]))
    good = r.save(tmp_path / "tsai.json")
    d = copy.deepcopy(r.to_dict())
    d["cam_from_world"] = None
    unposed = tmp_path / "unposed.json"
    unposed.write_text(json.dumps(d))
    bad(["measure", "--camera", data["obs"]["left"], "--camera", good, data["points"], "-o", out],
        "is not a camera that can measure", "(it holds observations)", out=out)
    bad(["measure", "--camera", unposed, "--camera", good, data["points"], "-o", out],
        "no world pose (cam_from_world)", out=out)
    bad(["measure", "--camera", f"{good}:left", "--camera", good, data["points"], "-o", out],
        "selects a camera of a rig, but", "is a single-camera result", out=out)
    bad(["measure", "--camera", good, data["points"]], "at least two cameras")


def test_mismatched_point_counts(data, tmp_path):
    obs = Observations.load(data["obs"]["left"])
    r = tsai(Observations(obs.image_size, [v for v in obs.views if v.name in CAL]))
    cam = r.save(tmp_path / "tsai.json")
    pts = json.loads(data["points"].read_text())
    pts["points"][1] = pts["points"][1][:-3]
    f = tmp_path / "short.json"
    f.write_text(json.dumps(pts))
    out = tmp_path / "p3.json"
    n = len(data["ids"])
    bad(["measure", "--camera", cam, "--camera", cam, f, "-o", out], "different numbers of points",
        f"{n}, {n - 3}", out=out)
    bad(["measure", "--camera", cam, "--camera", cam, "--camera", cam, data["points"], "-o", out],
        "image points of 2 camera(s) but 3 cameras", out=out)


def test_measure_refuses_cameras_of_two_length_units(data, tmp_path):
    """A camera calibrated in mm and one in cm gave 30 wrong points, all 'measured', and units null."""
    files = {}
    for c, unit in (("left", "mm"), ("right", "cm")):
        obs = Observations.load(data["obs"][c])
        model = calibrate_twoplane(Observations(obs.image_size, obs.views, units=unit), planes=CAL, margin=60).camera
        files[c] = model.save(tmp_path / f"tp_{c}.json")
    out = tmp_path / "p3.json"
    err = bad(["measure", "--camera", files["left"], "--camera", files["right"], data["points"], "-o", out],
              "different length units", "mm", "cm", out=out)
    assert "one unit" in err


def test_measure_with_rig_cameras(tmp_path, measuring_rig):
    """``rig.json:NAME`` selects a camera of a rig result; the points come out in the rig frame."""
    f, (n1, n2), pixels = measuring_rig
    X = np.column_stack([np.random.default_rng(1).uniform(-60, 60, (12, 2)), np.full(12, 480.0)])
    pix = pixels(X)
    pts = tmp_path / "pts.json"
    pts.write_text(json.dumps({"format": "planecal-image-points", "version": 1, "points": pix}))
    out = tmp_path / "p3.json"
    code, stdout, err = run("measure", "--camera", f"{f}:{n1}", "--camera", f"{f}:{n2}", pts, "-o", out)
    assert code == 0 and "12/12 points measured" in stdout, err
    confirm_equal(np.array(json.loads(out.read_text())["points"]), X, atol=1e-6, what="rig-frame points")
    bad(["measure", "--camera", f, "--camera", f"{f}:{n2}", pts], "is a rig of cameras", f"{f}:{n1}")


def test_measure_warns_of_points_not_measured_also_with_q(tmp_path, measuring_rig):
    """``-q`` prints nothing but warnings and errors: the warning about points not measured is one."""
    f, (n1, n2), pixels = measuring_rig
    X = np.array([[0.0, 0.0, 480.0], [10.0, 5.0, 480.0], [0.0, 0.0, 1e9]])  # the last: rays ~parallel
    pts = tmp_path / "pts.json"
    pts.write_text(json.dumps({"format": "planecal-image-points", "version": 1, "points": pixels(X)}))
    for quiet in ([], ["-q"]):
        code, stdout, err = run("measure", "--camera", f"{f}:{n1}", "--camera", f"{f}:{n2}", pts, *quiet)
        assert code == 0, err
        assert err.startswith("warning: 1 point(s) not measured, e.g. point 2: "), err
        assert (stdout == "") == bool(quiet) and ("2/3 points measured" in stdout) != bool(quiet)


@pytest.mark.parametrize("fmt, name, unit, scale", [("opencv-stereo", "stereo.yml", "mm", 1.0),
                                                   ("kalibr", "camchain.yaml", "m", 1e-3)])
def test_measure_with_another_tools_rig_file(tmp_path, fmt, name, unit, scale):
    """The user guide says every command takes stereo.yml:NAME and camchain.yaml:camN; measure refused
    them ('... but stereo.yml is a CameraRig'). The points come out in the file's unit."""
    from planecal.sim.rig_scene import random_rig_scene, synthesize
    from planecal.solvers.rig import calibrate_rig

    sc = random_rig_scene(2, 8, np.random.default_rng(4), skew=False)
    n1, n2 = sc.names
    f = calibrate_rig(synthesize(sc, 0.0, np.random.default_rng(5)), distortion="none", skew=False).save(
        tmp_path / "rig.json")

    def pixels(X):  # X in camera n1's frame, the rig's
        ref = sc.cam_from_ref[0].inverse().apply(X)
        return [cam.project(pose.apply(ref)).tolist() for cam, pose in zip(sc.cameras, sc.cam_from_ref)]

    rig_file = tmp_path / name
    code, _, err = run("export", f, "--format", fmt, "-o", rig_file, "-q")
    assert code == 0, err
    names = [n1, n2] if fmt == "opencv-stereo" else ["cam0", "cam1"]
    X = np.column_stack([np.random.default_rng(3).uniform(-40, 40, (5, 2)), np.full(5, 800.0)])
    pts = tmp_path / "pts.json"
    pts.write_text(json.dumps({"format": "planecal-image-points", "version": 1, "points": pixels(X)}))
    out = tmp_path / "p3.json"
    code, stdout, err = run("measure", "--camera", f"{rig_file}:{names[0]}", "--camera", f"{rig_file}:{names[1]}",
                            pts, "-o", out, "-q")
    assert code == 0, err
    d = json.loads(out.read_text())
    assert d["units"] == unit
    confirm_equal(np.array(d["points"]), X * scale, atol=1e-6 * scale, what=f"points from {name}")
    bad(["measure", "--camera", rig_file, "--camera", f"{rig_file}:{names[1]}", pts], "is a rig of cameras")


def test_calibrate_twoplane_unconverged_exits_3_naming_the_flag(data, tmp_path):
    out = tmp_path / "tp.json"
    code, _, err = run("calibrate-twoplane", data["obs"]["left"], "--planes", "Dis36,Dis71", "--max-iterations", "1",
                       "-o", out)
    assert code == 3, err
    assert err.startswith("error: the two-plane calibration did not converge") and "--max-iterations 1)" in err
    assert "hint: raise --max-iterations" in err and "max_iterations" not in err and not out.exists()


def test_measure_refuses_cameras_of_two_rigs(tmp_path, measuring_rig):
    """Each rig's world is its own reference camera: cameras of two rig files (or a rig camera and another
    file) are not in one frame; 54/54 points were 'measured' from such a pair."""
    import shutil

    f, (n1, n2), pixels = measuring_rig
    other = tmp_path / "other.json"
    shutil.copy(f, other)
    X = np.column_stack([np.random.default_rng(1).uniform(-60, 60, (5, 2)), np.full(5, 480.0)])
    pts = tmp_path / "pts.json"
    pts.write_text(json.dumps({"format": "planecal-image-points", "version": 1, "points": pixels(X)}))
    code, _, err = run("measure", "--camera", f"{f}:{n1}", "--camera", f"{other}:{n2}", pts)
    assert code == 2 and f"--camera {f}:{n1} and --camera {other}:{n2} are not in one world frame" in err, err
    assert "Traceback" not in err
    code, stdout, err = run("measure", "--camera", f"{f}:{n1}", "--camera", f"{f}:{n2}", pts)
    assert code == 0 and "5/5 points measured" in stdout, err


def test_the_points_file_names_the_world_unit(tmp_path, measuring_rig):
    """'units' was fixed prose ('the world unit of the cameras (mm for ...)'); it is the rig's board unit."""
    f, (n1, n2), pixels = measuring_rig
    X = np.column_stack([np.random.default_rng(2).uniform(-60, 60, (4, 2)), np.full(4, 480.0)])
    pts = tmp_path / "pts.json"
    pts.write_text(json.dumps({"format": "planecal-image-points", "version": 1, "points": pixels(X)}))
    out = tmp_path / "p3.json"
    code, _, err = run("measure", "--camera", f"{f}:{n1}", "--camera", f"{f}:{n2}", pts, "-o", out, "-q")
    assert code == 0, err
    assert json.loads(out.read_text())["units"] == "mm"
    # the printed table and summary name the unit too (it printed "(world units)" while it knew it)
    code, stdout, err = run("measure", "--camera", f"{f}:{n1}", "--camera", f"{f}:{n2}", pts)
    assert code == 0 and "X [mm]" in stdout and stdout.rstrip().endswith("(mm)") and "world units" not in stdout


def test_measure_says_when_the_cameras_record_no_unit(tmp_path, measuring_rig):
    """Cameras whose files record no unit: the summary says so instead of a unit it does not know."""
    f, (n1, n2), pixels = measuring_rig
    d = json.loads(Path(f).read_text())
    d["options"].pop("units", None)
    for c in (d.get("observations") or {}).get("cameras", {}).values():
        c.pop("units", None)
        c.pop("target", None)
    bare = tmp_path / "rig.json"
    bare.write_text(json.dumps(d))
    pts = tmp_path / "pts.json"
    pts.write_text(json.dumps({"format": "planecal-image-points", "version": 1,
                               "points": pixels(np.array([[0.0, 0.0, 480.0]]))}))
    code, stdout, err = run("measure", "--camera", f"{bare}:{n1}", "--camera", f"{bare}:{n2}", pts)
    assert code == 0, err
    assert "(world units: the camera files do not record them)" in stdout and "[" not in stdout.splitlines()[0]


def test_calibrate_twoplane_warns_of_planes_close_together(tmp_path):
    """Planes 0.5 mm apart at 740 mm: the summary ends with a WARNING line naming the separation; with -q the
    warning goes to stderr (exit 0 both)."""
    rng = np.random.default_rng(0)
    K = np.array([[930.0, 0, 331.3], [0, 900.0, 238.7], [0, 0, 1]])
    cam_from_world = Pose(Rx(0.05), [-150.0, 10.0, 800.0])
    g = np.stack(np.meshgrid(np.arange(12) * 20.0 - 120, np.arange(10) * 20.0 - 100), -1).reshape(-1, 2)
    board = np.column_stack([g, np.zeros(len(g))])
    views = []
    for i, z in enumerate((0.0, 0.5)):
        wfb = Pose(np.eye(3), [0.0, 0.0, z])
        x = cam_from_world.apply(wfb.apply(board))
        uv = x[:, :2] / x[:, 2:] @ np.diag([930.0, 900.0]) + K[:2, 2]
        views.append(View(f"plane{i}", board, uv + rng.normal(0, 0.1, uv.shape), world_from_board=wfb))
    Observations((640, 480), views, units="mm").save(tmp_path / "near.json")
    code, out, err = run("calibrate-twoplane", tmp_path / "near.json", "--order", "1", "-o", tmp_path / "n.json")
    assert code == 0, err
    assert "WARNING: the calibration planes 'plane0' and 'plane1' are 0.5 mm apart" in out and "farther apart" in out
    code, out, err = run("calibrate-twoplane", tmp_path / "near.json", "--order", "1", "-o", tmp_path / "n.json",
                         "--force", "-q")
    assert code == 0 and out == "" and "WARNING: the calibration planes" in err, (out, err)


def _in_metres(d: dict) -> None:
    d["units"] = "m"
    for v in d["views"]:
        v["object_points"] = (np.array(v["object_points"]) / 1000).tolist()
        if v.get("world_from_board"):
            v["world_from_board"]["t"] = (np.array(v["world_from_board"]["t"]) / 1000).tolist()


def test_twoplane_summary_show_and_report_name_the_world_unit(data, tmp_path):
    """A model of planes in metres said 'mm' in its summary, show and report (measure said m); one without a
    recorded unit said 'mm' too: now the recorded unit, or 'world units'."""
    obs_m = _edit_obs(data["obs"]["left"], tmp_path / "m.json", _in_metres)
    model = tmp_path / "tp_m.json"
    code, out, err = run("calibrate-twoplane", obs_m, "--planes", "Dis36,Dis71", "-o", model)
    assert code == 0, err
    assert " mm" not in out and " m along plane 2's normal" in out and " m (Lemma 3)" in out, out
    centre = re.search(r"perspective centre \(world\): \(([^)]*)\)", out).group(1)
    # (printed with 3 decimals the centre in metres lost its millimetres)
    confirm_equal(np.array([float(x) for x in centre.split(",")]), TwoPlaneCamera.load(model).centre, rtol=1e-5,
                  what="printed centre")
    code, shown, err = run("show", model)
    assert code == 0 and " mm" not in shown and " m (Lemma 3)" in shown, (shown, err)
    page = tmp_path / "tp_m.html"
    code, _, err = run("report", model, "-o", page, "-q")
    assert code == 0, err
    text = re.sub(r"<[^>]+>", " ", page.read_text())
    assert "[m]" in text and "perspective centre (world, m)" in text and " mm" not in text
    bare = _edit_obs(data["obs"]["left"], tmp_path / "bare.json", lambda d: d.pop("units", None))
    code, out, err = run("calibrate-twoplane", bare, "--planes", "Dis36,Dis71", "-o", tmp_path / "tp_b.json")
    assert code == 0 and " mm" not in out and "world units (Lemma 3)" in out, out


def test_show_prints_the_model_the_file_holds(data, tmp_path):
    """fix4 #3: show re-fitted the model (with the default 100 iterations: 'NOT all converged' for a file fitted
    with --max-iterations 300) and printed the re-fit's centre for a file whose centre had been moved. Now it
    prints the summary calibrate-twoplane printed, from the file's mappings and centre, and says when the
    centre is not the one its mappings give."""
    model = tmp_path / "o3.json"
    code, out, err = run("calibrate-twoplane", data["obs"]["left"], "--planes", "Dis36,Dis71", "--order", "3",
                         "--no-perspectivity", "--max-iterations", "300", "-o", model)
    assert code == 0 and "(limit 300)" in out, (out, err)
    d = json.loads(model.read_text())
    assert d["max_iterations"] == 300 and d["converged"] is True and set(d["iterations"]) == {"A", "B", "Abar", "Bbar"}
    code, shown, err = run("show", model)
    assert code == 0 and shown.strip() == out.replace(f"-> {model}", "").strip(), (shown, out)
    for pers in (True, False):  # the centre moved by 50 mm: shown as the file holds it, and warned about
        m = tmp_path / f"m{pers}.json"
        code, out, err = run("calibrate-twoplane", data["obs"]["left"], "--planes", "Dis36,Dis71", "-o", m,
                             *(() if pers else ("--no-perspectivity",)))
        assert code == 0, err
        d = json.loads(m.read_text())
        true_centre = Pose.from_dict(d["world_from_plane1"]).apply(np.array(d["centre_plane1"]))
        d["centre_plane1"][0] += 50.0
        moved = tmp_path / f"moved{pers}.json"
        moved.write_text(json.dumps(d))
        code, shown, err = run("show", moved)
        assert code == 0, err
        centre = re.search(r"perspective centre \(world\): \(([^)]*)\)", shown).group(1)
        confirm_equal(np.array([float(x) for x in centre.split(",")]), TwoPlaneCamera.load(moved).centre,
                      rtol=1e-5, what="shown centre")
        assert "WARNING: the perspective centre the file holds is 50 mm from the one its mappings give" in shown
        assert ", ".join(f"{x:.6g}" for x in true_centre) in shown, shown
    d = json.loads(model.read_text())
    for key in ("max_iterations", "iterations", "converged"):  # a file of an older planecal
        d.pop(key)
    (tmp_path / "old.json").write_text(json.dumps(d))
    code, shown, err = run("show", tmp_path / "old.json")
    assert code == 0 and "LM iterations not recorded" in shown and "NOT" not in shown, (shown, err)


def test_measure_takes_the_loaded_results_the_command_takes(data, tmp_path):
    """fix4 #6: planecal.measure refused the planecal.load of a known-plane result ('has no rays(pixels)
    method', with a hint that did not say how to get a camera) that planecal measure --camera takes."""
    import dataclasses

    import planecal
    from planecal._errors import InputError
    from planecal.io.readers import load_measuring_camera

    obs = {c: Observations.load(data["obs"][c]) for c in ("left", "right")}
    cal = {c: Observations(o.image_size, [v for v in o.views if v.name in CAL]) for c, o in obs.items()}
    ts = tsai(cal["left"]).save(tmp_path / "tsai_left.json")
    corr = estimate_radial_correction(Observations(obs["right"].image_size,
                                                   [v for v in obs["right"].views if v.name == "Dis56"]))
    cm = cm_matrix(cal["right"], corr).result.save(tmp_path / "cm_right.json")
    loaded = [planecal.load(ts), planecal.load(cm)]
    got = planecal.measure(loaded, data["pix"])
    want = measure([load_measuring_camera(ts), load_measuring_camera(cm)], data["pix"])
    confirm_equal(got.points, want.points, atol=0, what="loaded results vs the command's cameras")
    assert got.valid.all()
    with pytest.raises(InputError, match=r"camera 1 \(a calibration result\) has no world pose") as e:
        planecal.measure([loaded[0], dataclasses.replace(loaded[1], cam_from_world=None)], data["pix"])
    assert "planes at known positions" in e.value.hint
    with pytest.raises(InputError, match=r"camera 1 \(Camera\) has no rays\(pixels\) method") as e:
        planecal.measure([loaded[0], loaded[0].camera], data["pix"])
    assert "load_measuring_camera" in e.value.hint and "PosedCamera(camera, cam_from_world)" in e.value.hint
