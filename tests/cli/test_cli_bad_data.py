"""Issue 7 (hardening), data and solver cases run as the real command: bad or degenerate data
gets a clear message (or an honest result), never a confident wrong answer."""

from __future__ import annotations

import json

import pytest

from conftest import DATA, no_traceback
from conftest import run_cli as run

STEREO = DATA / "opencv_stereo_chessboard"
TARGET = "chessboard:9x6:30mm"


@pytest.fixture(scope="module")
def small_rig(tmp_path_factory):
    """A rig of 4 stereo pairs, and its observations file."""
    d = tmp_path_factory.mktemp("rig")
    code, _, err = run("calibrate-rig", "--camera", f"left={STEREO}/left0[1-4].jpg", "--camera",
                       f"right={STEREO}/right0[1-4].jpg", "--target", TARGET, "-o", d / "rig.json",
                       "--save-observations", d / "rig_obs.json", "-q")
    assert code == 0, err
    return d / "rig.json", d / "rig_obs.json"


def test_measure_with_the_same_camera_twice_measures_nothing(small_rig, tmp_path):
    rig, _ = small_rig
    pts = tmp_path / "pts.json"
    pts.write_text(json.dumps({"format": "planecal-image-points", "version": 1,
                               "points": [[[300, 200], [310, 210]], [[250, 200], [260, 210]]], "ids": [0, 1]}))
    out = tmp_path / "p.json"
    code, stdout, err = run("measure", "--camera", f"{rig}:left", "--camera", f"{rig}:left", pts, "-o", out)
    no_traceback(err)
    assert code == 0, err
    d = json.loads(out.read_text())
    assert d["valid"] == [False, False] and d["points"] == [None, None]
    assert all("triangulation angle" in r for r in d["reason"])
    assert "0/2 points measured" in stdout and "triangulation angle" in err


def test_rig_whose_cameras_disagree_on_the_board_is_refused(small_rig, tmp_path):
    _, obs = small_rig
    d = json.loads(obs.read_text())
    for v in d["cameras"]["right"]["views"]:
        v["object_points"] = [[2 * x, 2 * y, z] for x, y, z in v["object_points"]]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(d))
    out = tmp_path / "r.json"
    code, _, err = run("calibrate-rig", bad, "-o", out)
    no_traceback(err)
    assert code == 2 and not out.exists()
    assert "board point id 1 has object coordinates" in err
    assert "camera 'left', view '1'" in err and "camera 'right', view '1'" in err


ZHANG = DATA / "zhang1998"


def test_boolean_or_string_coordinate_is_refused(zhang_obs, tmp_path):
    for bad, word in (([True, False], "a boolean"), (["310.5", 200.0], "a string")):
        d = json.loads(zhang_obs.read_text())
        d["views"][0]["image_points"][3] = bad
        path = tmp_path / "bad.json"
        path.write_text(json.dumps(d))
        out = tmp_path / "c.json"
        code, _, err = run("calibrate", path, "-o", out)
        no_traceback(err)
        assert code == 2 and not out.exists(), err
        assert "view 'data1'" in err and "image_points" in err and f"({word}) at index (3, 0)" in err


def test_points_outside_the_declared_image_are_refused(zhang_obs, tmp_path):
    out = tmp_path / "z.json"
    code, _, err = run("convert", "zhang1998", ZHANG, "--image-size", "10x10", "-o", out)
    no_traceback(err)
    assert code == 2 and not out.exists()
    assert "view 'data1'" in err and "outside the declared 10 x 10 image" in err
    d = json.loads(zhang_obs.read_text())
    d["image_size"] = [64, 48]
    path = tmp_path / "small.json"
    path.write_text(json.dumps(d))
    code, _, err = run("calibrate", path, "-o", out)
    assert code == 2 and not out.exists() and "outside the declared 64 x 48 image" in err


def test_fifty_pixel_noise_gives_warnings_in_summary_and_file(tmp_path):
    """Issue 7: 50 px noise calibrated with exit 0 and no warning; the numbers are still
    written (exit 0) but the summary and the result file say why not to trust them."""
    import numpy as np

    from planecal.models.camera import Camera
    from planecal.sim.scene import planar_grid, random_views, synthesize

    cam = Camera("opencv5", np.array([800.0, 800.0, 639.5, 479.5, 0, 0, 0, 0, 0, 0]), (1280, 960))
    B = planar_grid(9, 6, 30.0)
    rng = np.random.default_rng(7)
    poses = random_views(rng, 10, cam, B, distance=(500, 700), tilt_deg=(20, 40), min_visible=1.0)
    obs = tmp_path / "noisy.json"
    synthesize(cam, poses, B, 50.0, rng).save(obs)
    out = tmp_path / "cam.json"
    code, stdout, err = run("calibrate", obs, "-o", out)
    no_traceback(err)
    assert code == 0, err
    warnings = json.loads(out.read_text())["warnings"]
    assert any("reprojection RMS" in w for w in warnings) and any("poorly determined" in w for w in warnings)
    assert stdout.count("WARNING: ") == len(warnings)


def test_identical_poses_with_fixed_principal_point_are_degenerate(zhang_obs, tmp_path):
    d = json.loads(zhang_obs.read_text())
    v = d["views"][0]
    d["views"] = [dict(v, name=f"copy{i}") for i in range(5)]
    path = tmp_path / "same.json"
    path.write_text(json.dumps(d))
    out = tmp_path / "c.json"
    code, _, err = run("calibrate", path, "--fix-principal-point", "-o", out)
    no_traceback(err)
    assert code == 2 and not out.exists(), err
    assert "5 views show only 1 different board pose" in err and "max-iterations" not in err


def test_image_coordinates_times_1e300_with_fixed_principal_point(zhang_obs, tmp_path):
    """Issue 7: "internal error: SVD did not converge"; now refused, naming the view."""
    d = json.loads(zhang_obs.read_text())
    for v in d["views"]:
        v["image_points"] = [[1e300 * u, 1e300 * w] for u, w in v["image_points"]]
    path = tmp_path / "huge.json"
    path.write_text(json.dumps(d))
    out = tmp_path / "c.json"
    code, _, err = run("calibrate", path, "--fix-principal-point", "-o", out)
    no_traceback(err)
    assert code == 2 and not out.exists() and "internal error" not in err
    assert "view 'data1': image point 0" in err and "outside the declared 640 x 480 image" in err


def test_correct_radial_with_a_centre_far_outside_the_image(zhang_obs, tmp_path):
    """Issue 7: exit 0 with "no measurable radial distortion" for lines that bend."""
    out = tmp_path / "r.json"
    code, stdout, err = run("correct-radial", zhang_obs, "--centre", "1e9,1e9", "-o", out)
    no_traceback(err)
    assert code == 2 and not out.exists()
    assert "lies far outside the 640 x 480 image" in err and "no measurable" not in stdout + err
    code, stdout, err = run("correct-radial", zhang_obs, "-o", out)
    assert code == 0 and "no measurable" not in stdout, err


def test_files_a_new_users_probe_broke_give_one_line_errors(zhang_obs, tmp_path):
    """The real command on the files of docs/bad_input.md's "Found by a new user's probe": exit 2, the
    message, nothing written."""
    from .conftest import refused

    d = json.loads(zhang_obs.read_text())
    big = tmp_path / "big.json"
    big.write_text(zhang_obs.read_text().replace('"version": 1', '"version": 1' + "0" * 5000, 1))
    out = tmp_path / "c.json"
    refused("calibrate", big, "-o", out, needles=("a number in it is too long to read",))
    fur = tmp_path / "fur.json"
    fur.write_text(json.dumps(dict(d, units="furlong")))
    refused("calibrate", fur, "-o", out, needles=("the board unit 'furlong' is not one of mm, cm, m, in",))
    code, _, err = run("calibrate", zhang_obs, "-o", out, "-q")
    assert code == 0, err
    res = json.loads(out.read_text())
    none = tmp_path / "none.json"
    none.write_text(json.dumps(dict(res, views=[])))
    refused("report", none, "-o", tmp_path / "r.html", needles=("malformed camera result (no views",))
    refused("show", none, needles=("malformed camera result (no views",))
    twice = tmp_path / "twice.json"
    twice.write_text(json.dumps(dict(d, views=d["views"] + [dict(d["views"][0], name="copy")])))
    code, stdout, err = run("calibrate", twice, "-o", tmp_path / "t.json")  # (the summary, on stdout)
    assert code == 0 and "views 'data1' and 'copy' have the same image points, pixel for pixel" in stdout, err
    yaml = tmp_path / "t.yaml"
    yaml.write_text("target_type: aprilgrid\ntagCols: 6\ntagRows: 6\ntagSize: 0.088\ntagSpacing: 0.3\ntagCols: 7\n")
    for target, needle in ((yaml, "key 'tagCols' given twice"), ("chessboard:9x6:-3mm", "has a negative SIZE"),
                           ("circles:2x2:20mm", "a view needs at least 6")):
        refused("target", target, "-o", tmp_path / "b.svg", needles=(needle,))
    assert not (tmp_path / "b.svg").exists() and not (tmp_path / "r.html").exists()


def test_files_and_images_of_the_last_review_give_one_line_errors(zhang_obs, tmp_path):
    """The real command on this stop's cases of docs/bad_input.md: residuals that disagree with the
    view, a version `true`, a format that is a list, an omni camera exported to ROS, a ChArUco board
    seen along one row of corners; exit 2, the message, nothing written."""
    import cv2
    import numpy as np

    from planecal.models.camera import Camera
    from planecal.sim.render import front_view, render, truth
    from planecal.targets import parse_target

    from .conftest import refused

    out = tmp_path / "c.json"
    code, _, err = run("calibrate", zhang_obs, "-o", out, "-q")
    assert code == 0, err
    res = json.loads(out.read_text())
    edits = {
        "short.json": (lambda d: d["views"][0]["residuals"].pop(), "field 'views[0].residuals' holds 255 points"),
        "ver.json": (lambda d: d.update(version=True), "unsupported version True"),
        "fmt.json": (lambda d: d.update(format=[]), "unknown format []"),
    }
    for name, (edit, needle) in edits.items():
        d = json.loads(json.dumps(res))
        edit(d)
        (tmp_path / name).write_text(json.dumps(d))
        refused("show", tmp_path / name, needles=(needle,))
        refused("report", tmp_path / name, "-o", tmp_path / "r.html", needles=(needle,))
    omni = Camera("omni", np.array([1200.0, 1202.0, 640.0, 400.0, 0.0, 1.2, -0.1, 0.02, 0.001, -0.001]),
                  (1280, 800))  # (within 90 degrees of its axis: ROS holds it but for the re-fit)
    (tmp_path / "omni.json").write_text(json.dumps({"format": "planecal-intrinsics", "version": 1, **omni.to_dict()}))
    refused("export", tmp_path / "omni.json", "--format", "ros", "-o", tmp_path / "o.yaml",
            needles=("ros has no exact form of this omni camera", "--model kb4", "kalibr (omni-radtan)"))
    t = parse_target("charuco:6x5:30mm:22mm:DICT_4X4_50")
    cam = Camera("pinhole", [600.0, 600.0, 320.0, 240.0, 0.0], (640, 480))
    pose = front_view(t, t.object_points().mean(0), 400.0, 0.0, 0.0)
    img, uv = render(t, cam, pose), truth(t, cam, pose)
    row, below = uv[:5, 1], uv[5, 1]
    if below > row.max():
        img[int(below - 10):], img[: int(row.min() - 45)] = 110, 110
    else:
        img[: int(below + 10)], img[int(row.max() + 45):] = 110, 110
    cv2.imwrite(str(tmp_path / "row.png"), img)
    refused("detect", tmp_path / "row.png", "--target", t.spec, "-o", tmp_path / "obs.json",
            needles=("lie on one line of the board",))
    assert not any((tmp_path / n).exists() for n in ("r.html", "o.yaml", "obs.json"))
