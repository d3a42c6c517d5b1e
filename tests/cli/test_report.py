"""planecal.cli.report: a folder given where report, show or diff take a file."""

from __future__ import annotations

from .conftest import refused


def test_a_folder_is_named_a_folder_with_the_result_files_in_it(tmp_path):
    results = tmp_path / "results"
    results.mkdir()
    (results / "notes.txt").write_text("x")
    out = tmp_path / "report.html"
    err = refused("report", results, "-o", out, needles=(f"{results} is a folder: report takes a result file "
                                                         "(camera.json, rig.json",))
    assert "no such file" not in err and "planecal calibrate or calibrate-rig" in err and not out.exists()
    for name in ("b.json", "rig.json", "a.json", "camera.json"):
        (results / name).write_text("{}")
    # the hint names the json files inside, camera.json and rig.json first
    refused("report", results, "-o", out, needles=(f"hint: give a file in it, e.g. {results / 'camera.json'}, "
                                                   f"{results / 'rig.json'}, {results / 'a.json'}\n",))
    refused("show", results, needles=("is a folder: show takes a planecal file",))
    refused("diff", results / "camera.json", results, needles=(f"{results} is a folder: diff takes",))
    refused("export", results, "--format", "opencv", "-o", tmp_path / "c.yml", needles=("is a folder: export takes",))
    assert not out.exists() and not (tmp_path / "c.yml").exists()


def _stereo_yml(path):
    """An OpenCV stereo file (what stereoCalibrate gives: K1 D1 K2 D2 R T) of two 640 x 480 cameras 100 mm apart."""
    import cv2
    import numpy as np

    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("camera1", "left")
    fs.write("camera2", "right")
    for i, f in ((1, 500.0), (2, 510.0)):
        fs.write(f"image_width{i}", 640)
        fs.write(f"image_height{i}", 480)
        fs.write(f"K{i}", np.array([[f, 0.0, 320.0], [0.0, f, 240.0], [0.0, 0.0, 1.0]]))
        fs.write(f"D{i}", np.array([[-0.1, 0.01, 0.0, 0.0, 0.0]]))
    fs.write("R", np.eye(3))
    fs.write("T", np.array([[-100.0], [0.0], [0.0]]))
    fs.write("units", "mm")
    fs.release()
    return path


def test_show_of_another_tools_rig_file_shows_its_cameras_and_poses(tmp_path):
    """``show stereo.yml`` printed "stereo.yml: a CameraRig" (exit 0) and ``show FILE:NAME`` "no such file"."""
    from conftest import run_cli as run

    f = _stereo_yml(tmp_path / "stereo.yml")
    code, out, err = run("show", f)
    assert code == 0, err
    assert "CameraRig" not in out and out.startswith("rig of 2 camera(s), reference left, translations in mm")
    assert "camera left: model opencv5, 640 x 480 px" in out and "camera right: model opencv5" in out
    assert "fx    510" in out and "t [mm] -100, 0, 0" in out and "baseline 100 mm" in out
    code, out, err = run("show", f"{f}:right")
    assert code == 0 and out.startswith("camera right: model opencv5") and "camera left" not in out, err
    assert "baseline 100 mm" in out
    refused("show", f"{f}:middle", needles=(f"no camera 'middle' in {f} (cameras: left, right)",))


def test_show_takes_file_name_for_a_rig_result_and_summarises_points(tmp_path, measuring_rig):
    import json

    from conftest import run_cli as run

    f, (n1, n2), _ = measuring_rig
    code, out, err = run("show", f"{f}:{n2}")
    assert code == 0, err
    assert out.startswith(f"camera {n2} of a rig of 2 cameras (reference {n1}): model ") and "±" in out
    assert "cam_from_ref" in out and "baseline" in out and f"camera {n1}:" not in out
    refused("show", f"{f}:nope", needles=(f"no camera 'nope' in the rig (cameras: {n1}, {n2})",))
    pts = tmp_path / "pts.json"
    pts.write_text(json.dumps({"format": "planecal-image-points", "version": 1,
                               "points": [[[1.0, 2.0], [3.0, 4.0]], [[1.0, 2.0], None]]}))
    code, out, err = run("show", pts)
    assert code == 0 and out == "image points: 2 point(s) in 2 cameras (seen: 2, 1)\n", (out, err)
    refused("show", f"{pts}:a", needles=(f"{pts}:a: ':a' picks a camera of a rig, but {pts} holds no rig",))


def test_show_of_observations_lists_the_skipped_images(tmp_path):
    """show printed the views and points of an observations file, not the images it records as skipped."""
    import json

    from conftest import run_cli

    d = {"format": "planecal-observations", "version": 1, "image_size": [640, 480], "target": "chessboard:3x2:30mm",
         "views": [{"name": "a.jpg", "object_points": [[0, 0, 0], [30, 0, 0], [0, 30, 0], [30, 30, 0]],
                    "image_points": [[10, 10], [50, 10], [10, 50], [50, 50]]}],
         "skipped": ["b.jpg", "c.jpg"], "skipped_reasons": {"b.jpg": "board not found", "c.jpg": "blurred"}}
    f = tmp_path / "obs.json"
    f.write_text(json.dumps(d))
    code, out, err = run_cli("show", f)
    assert code == 0, err
    assert "1 image skipped: b.jpg (board not found)" in out and "1 image skipped: c.jpg (blurred)" in out, out


def test_show_of_a_rectification_file_summarises_it(tmp_path, measuring_rig):
    """show of planecal rectify's rectification.yml said 'no camera_matrix' (exit 2)."""
    import cv2
    import numpy as np

    import planecal

    from conftest import run_cli

    rig_path, names, _ = measuring_rig
    rig = planecal.load(rig_path)
    imgs = []
    for n in names:
        w, h = rig.cameras[n].camera.image_size
        imgs.append(tmp_path / f"{n}01.png")
        cv2.imwrite(str(imgs[-1]), np.full((h, w), 128, np.uint8))
    code, _, err = run_cli("rectify", rig_path, "--cameras", ",".join(names), *imgs, "-o", tmp_path / "rect", "-q")
    assert code == 0, err
    f = tmp_path / "rect" / "rectification.yml"
    code, out, err = run_cli("show", f)
    assert code == 0, err
    B = np.linalg.norm(rig.cam_from_ref[names[1]].t)
    assert f"stereo rectification (planecal rectify) of cameras {names[0]} and {names[1]}" in out
    assert f"baseline {B:.6g} mm" in out, out
    refused("report", f, "-o", tmp_path / "r.html",
            needles=(f"is a stereo rectification of cameras {names[0]} and {names[1]}", "planecal show prints it"))
