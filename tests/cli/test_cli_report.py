"""`planecal report`, `show` and `diff`, run as the real command on the OpenCV sample images."""

from __future__ import annotations

import json
import re

import pytest

from .conftest import refused
from conftest import DATA
from conftest import run_cli as run

LEFT = sorted(str(p) for p in (DATA / "opencv_stereo_chessboard").glob("left*.jpg"))


@pytest.fixture(scope="module")
def sample(tmp_path_factory):
    """The OpenCV sample camera calibrated from all its left images, and from two disjoint halves."""
    d = tmp_path_factory.mktemp("sample")
    out = {}
    for name, files in (("all", LEFT), ("even", LEFT[0::2]), ("odd", LEFT[1::2])):
        code, stdout, err = run("calibrate", *files, "--target", "chessboard:9x6:30mm", "-o", d / f"{name}.json")
        assert code == 0, err
        out[name] = (d / f"{name}.json", stdout)
    code, _, err = run("detect", *LEFT[:4], "--target", "chessboard:9x6:30mm", "-o", d / "obs.json", "-q")
    assert code == 0, err
    out["obs"] = (d / "obs.json", "")
    return d, out


def test_report_writes_one_page_with_every_section(sample):
    d, files = sample
    out = d / "report.html"
    code, stdout, err = run("report", files["all"][0], "-o", out)
    assert code == 0, err
    html = out.read_text()
    for name in ("summary", "parameters", "view-errors", "residuals-per-view", "residuals-pooled", "histogram",
                 "coverage", "distortion", "uncertainty", "poses"):
        assert f'data-section="{name}"' in html
    assert not re.findall(r'(?:src|href)\s*=\s*["\']https?:', html)
    assert f"-> {out}" in stdout


def test_show_reprints_the_summary_of_calibrate(sample):
    _, files = sample
    path, printed = files["all"]
    code, stdout, err = run("show", path)
    assert code == 0, err
    assert stdout.strip() == printed.replace(f"-> {path}", "").strip()


def test_show_of_observations_and_of_an_intrinsics_file(sample, tmp_path):
    _, files = sample
    code, stdout, _ = run("show", files["obs"][0])
    assert code == 0 and "4 views" in stdout
    code, _, err = run("export", files["all"][0], "--format", "json", "-o", tmp_path / "k.json")
    assert code == 0, err
    code, stdout, _ = run("show", tmp_path / "k.json")
    assert code == 0 and "intrinsics: model opencv5" in stdout and "fx" in stdout


def test_diff_of_two_halves_prints_the_difference_beside_the_prediction(sample, tmp_path):
    _, files = sample
    page = tmp_path / "diff.html"
    code, stdout, err = run("diff", files["even"][0], files["odd"][0], "-o", page)
    assert code == 0, err
    assert "predicted" in stdout and "where both observed" in stdout and "fitted rotation" in stdout
    centre = re.search(r"at the image centre \([\d.]+, [\d.]+\)\s+([\d.e+-]+)\s+([\d.e+-]+)", stdout)
    diff, pred = float(centre.group(1)), float(centre.group(2))
    assert 0 <= diff < 1.0 and 0 < pred < 1.0
    assert 'data-section="diff-map"' in page.read_text()


def test_report_of_a_file_that_is_no_result_is_refused(sample, tmp_path):
    _, files = sample
    out = tmp_path / "r.html"
    err = refused("report", files["obs"][0], "-o", out, needles=["observations file", "calibrate it first"])
    assert len([line for line in err.splitlines() if line.startswith("error:")]) == 1
    assert not out.exists()
    junk = tmp_path / "junk.json"
    junk.write_text(json.dumps({"hello": 1}))
    refused("report", junk, "-o", out, needles=["unknown format"])
    assert not out.exists()


def test_report_into_a_missing_folder_is_refused(sample, tmp_path):
    _, files = sample
    refused("report", files["all"][0], "-o", tmp_path / "nowhere" / "r.html", needles=["does not exist"])
    assert not (tmp_path / "nowhere").exists()


def test_report_does_not_overwrite_without_force(sample, tmp_path):
    _, files = sample
    out = tmp_path / "r.html"
    out.write_text("keep")
    refused("report", files["all"][0], "-o", out, needles=["exists"])
    assert out.read_text() == "keep"


def test_diff_bad_inputs(sample, tmp_path):
    _, files = sample
    refused("diff", files["all"][0], files["obs"][0], needles=["observations file"])
    refused("diff", files["all"][0], str(files["all"][0]) + ":left", needles=["single-camera result has no camera"])
    refused("diff", files["all"][0], files["odd"][0], "--grid", "1x5", needles=["--grid"])
    other = tmp_path / "other.json"
    d = json.loads(files["all"][0].read_text())
    d.pop("observations")
    d["camera"]["image_size"] = [1280, 960]
    other.write_text(json.dumps(d))
    refused("diff", files["all"][0], other, needles=["different image sizes"])


def test_report_without_matplotlib_names_the_extra(sample, tmp_path):
    """Without the report extra: one line naming it, exit 2, nothing written."""
    import subprocess
    import sys

    _, files = sample
    out = tmp_path / "r.html"
    code = ("import sys; sys.modules['matplotlib'] = None; from planecal.cli.main import main; "
            f"sys.exit(main(['report', {str(files['all'][0])!r}, '-o', {str(out)!r}]))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.returncode == 2, p.stderr
    assert "need matplotlib (planecal's 'report' extra)" in p.stderr and "pip install 'planecal[report]'" in p.stderr
    assert "Traceback" not in p.stderr and not out.exists()


def test_show_of_rig_and_two_plane_results(tmp_path, measuring_rig):
    import numpy as np

    import planecal
    from planecal.sim.experiments.weima1994 import VARIANTS, simulate_replica

    rig_path, names, _ = measuring_rig
    code, stdout, err = run("show", rig_path)
    assert code == 0 and "rig of 2 cameras" in stdout and f"camera {names[1]}" in stdout, err
    rep = simulate_replica(VARIANTS["radial"], np.random.default_rng(5))
    obs = rep.observations["left"]
    keep = [i for i, v in enumerate(obs.views) if v.name in ("Dis36", "Dis71")]
    res = planecal.calibrate_twoplane(obs.subset(keep))
    path = res.camera.save(tmp_path / "tp.json")
    code, stdout, err = run("show", path)
    assert code == 0, err
    from planecal.cli.twoplane import format_twoplane

    assert stdout.strip() == format_twoplane(res).strip()  # the summary calibrate-twoplane printed
    d = json.loads(path.read_text())
    del d["observations"]  # a file of an older planecal
    (tmp_path / "old.json").write_text(json.dumps(d))
    code, stdout, err = run("show", tmp_path / "old.json")
    assert code == 0 and "holds no observations" in stdout, err


def test_report_names_another_tools_camera_file_as_such(sample, tmp_path):
    """F5 (fourth docs round): ``report camera.yml`` (an OpenCV export) and ``report left.cameramodel`` said
    "is an intrinsics file (planecal-intrinsics)": every file that loads as one camera got planecal's text.
    Another tool's file is named by its format; planecal's own intrinsics file keeps its text."""
    _, files = sample
    for fmt, name, tool in (("opencv", "camera.yml", "OpenCV YAML/XML (cv2.FileStorage)"),
                            ("mrcal", "camera.cameramodel", "mrcal .cameramodel"),
                            ("ros", "ros.yaml", "ROS camera_info YAML"),
                            ("colmap", "cameras.txt", "COLMAP cameras.txt")):
        code, _, err = run("export", files["all"][0], "--format", fmt, "-o", tmp_path / name)
        assert code == 0, err
        err = refused("report", tmp_path / name, "-o", tmp_path / "r.html",
                      needles=(f"error: {tmp_path / name} is a camera file of another tool, {tool}, with one camera's "
                               "parameters and no observations, residuals or covariance: there is no calibration to "
                               "report", "hint: report the planecal result it was exported from (planecal-camera)"))
        assert "planecal-intrinsics" not in err
    code, _, err = run("export", files["all"][0], "--format", "json", "-o", tmp_path / "k.json")
    assert code == 0, err
    refused("report", tmp_path / "k.json", "-o", tmp_path / "r.html",
            needles=(f"{tmp_path / 'k.json'} is an intrinsics file (planecal-intrinsics)",))
    assert not (tmp_path / "r.html").exists()


def test_diff_and_report_of_another_tools_rig_file(sample, tmp_path):
    """diff takes FILE:CAMERA of an OpenCV stereo file (or a Kalibr camchain) as undistort does; report says
    what such a file is (it was 'st.yml:right: no such file' / 'st.yml is a CameraRig')."""
    d, out = sample
    code, _, err = run("calibrate-rig", "--camera", f"left={DATA / 'opencv_stereo_chessboard'}/left*.jpg",
                       "--camera", f"right={DATA / 'opencv_stereo_chessboard'}/right*.jpg",
                       "--target", "chessboard:9x6:30mm", "--no-skew", "-o", tmp_path / "rig.json", "-q")
    assert code == 0, err
    code, _, err = run("export", tmp_path / "rig.json", "--format", "opencv-stereo", "-o", tmp_path / "st.yml")
    assert code == 0, err
    code, stdout, err = run("diff", f"{tmp_path / 'st.yml'}:right", f"{tmp_path / 'rig.json'}:right")
    assert code == 0, err
    rms = float(re.search(r"RMS, whole image \(\d+ grid points\)\s+([0-9.e+-]+)", stdout).group(1))
    assert rms < 1e-6, stdout
    refused("diff", tmp_path / "st.yml", f"{tmp_path / 'rig.json'}:right",
            needles=(f"{tmp_path / 'st.yml'} holds 2 cameras (left, right)",))
    refused("report", f"{tmp_path / 'st.yml'}:right", "-o", tmp_path / "r.html",
            needles=(f"{tmp_path / 'st.yml'} is a rig file of another tool",))
    refused("report", f"{tmp_path / 'rig.json'}:right", "-o", tmp_path / "r.html",
            needles=("the report of a rig shows all its cameras, it takes no camera name",))
    assert not (tmp_path / "r.html").exists()


def test_report_words_warnings_as_show_does(sample, tmp_path):
    """The page showed the warnings in the Python API's words ('(distortion auto)', 'model="kb4", fix="k4"')
    where show prints the flags: its warnings and its summary text are now what show prints."""
    import html as _html

    _, files = sample
    d = json.loads(files["all"][0].read_text())
    d["warnings"] = list(d.get("warnings") or []) + [
        'the lens distortion is not determined: estimate fewer terms (e.g. model="kb4", fix="k4")',
        "or estimate fewer terms (e.g. distortion k1,k2)"]
    res = tmp_path / "w.json"
    res.write_text(json.dumps(d))
    out = tmp_path / "w.html"
    code, _, err = run("report", res, "-o", out, "-q")
    assert code == 0, err
    page = _html.unescape(out.read_text())
    assert "(e.g. --model kb4, --fix k4)" in page and "(e.g. --distortion k1,k2)" in page
    assert 'model="kb4"' not in page and "(e.g. distortion k1,k2)" not in page and "(distortion auto)" not in page
    code, shown, err = run("show", res)
    assert code == 0, err
    pre = re.search(r"<pre>(.*?)</pre>", page, re.S).group(1)
    assert pre.strip() == shown.strip()
    notes = re.findall(r'<p class="note">warning: (.*?)</p>', page)
    assert notes and all(f"WARNING: {n}" in shown for n in notes)


def _with_warnings(sample, tmp_path):
    """The sample result with two warnings in the API's words (as results save them)."""
    _, files = sample
    d = json.loads(files["all"][0].read_text())
    d["warnings"] = list(d.get("warnings") or []) + [
        'the lens distortion is not determined: estimate fewer terms (e.g. model="kb4", fix="k4")',
        "the standard deviations are unreliable here: they are linearised at a solution the views do not determine"]
    res = tmp_path / "w.json"
    res.write_text(json.dumps(d))
    return res, d


def test_show_of_an_exported_intrinsics_file_shows_its_std_rms_and_warnings(sample, tmp_path):
    """show printed the bare values of a json export, which holds the std and rms; the export dropped the
    result's warnings ("the standard deviations are unreliable"), so the std lost their caveat."""
    from planecal.io.results import read_intrinsics

    res, d = _with_warnings(sample, tmp_path)
    k = tmp_path / "k.json"
    code, _, err = run("export", res, "--format", "json", "-o", k, "-q")
    assert code == 0, err
    held = read_intrinsics(k)
    assert held.warnings == d["warnings"] and held.rms == d["rms"] and held.std["fx"] > 0
    code, shown, err = run("show", k)
    assert code == 0, err
    assert f"RMS {d['rms']:.4f} px (of the calibration it was exported from)" in shown
    assert re.search(r"^  fx +[0-9.]+ ± [0-9.]+$", shown, re.M) and re.search(r"^  skew +0  \(fixed\)$", shown, re.M)
    assert "WARNING: the standard deviations are unreliable here" in shown
    assert "(e.g. --model kb4, --fix k4)" in shown  # (in the command line's words, as for the result)
    # a file without std says so instead of printing values as if they were exact
    bare = {k_: v for k_, v in json.loads(k.read_text()).items() if k_ not in ("std", "rms", "warnings")}
    (tmp_path / "bare.json").write_text(json.dumps(bare))
    code, shown, err = run("show", tmp_path / "bare.json")
    assert code == 0 and "(the file holds no standard deviations)" in shown and "±" not in shown, (shown, err)


def test_show_of_an_exported_mrcal_rig_camera_shows_its_extrinsics(tmp_path, measuring_rig):
    import numpy as np

    import planecal

    rig_path, names, _ = measuring_rig
    code, _, err = run("export", rig_path, "--format", "mrcal", "-o", f"{tmp_path}/", "--max-refit-rms", "1", "-q")
    assert code == 0, err
    code, shown, err = run("show", tmp_path / f"{names[1]}.cameramodel")
    assert code == 0, err
    rig = planecal.load(rig_path)
    t = rig.cam_from_ref[names[1]].t
    assert "extrinsics (mrcal rt_fromref" in shown and f"baseline {np.linalg.norm(t):.6g} file units" in shown, shown
    code, shown, err = run("show", tmp_path / f"{names[0]}.cameramodel")  # the reference: no pose to show
    assert code == 0 and "extrinsics" not in shown, shown


def test_diff_of_a_camera_and_its_exact_export_says_they_agree(sample, tmp_path):
    """diff -o of a result and its OpenCV export drew round-off (1e-13 px) magnified 2.8e14 times."""
    _, files = sample
    yml = tmp_path / "k.yml"
    code, _, err = run("export", files["all"][0], "--format", "opencv", "-o", yml, "-q")
    assert code == 0, err
    page = tmp_path / "d.html"
    code, out, err = run("diff", files["all"][0], yml, "-o", page)
    assert code == 0, err
    assert "note: the two cameras agree to 1e-06 px at every grid point" in err
    section = re.search(r'<section id="diff-map".*?</section>', page.read_text(), re.S).group(0)
    assert "<svg" not in section and "No map" in section


def test_diff_and_report_name_a_file_that_holds_no_calibration(tmp_path):
    """diff said "there is no calibration to report" and hinted at a two-plane model (which diff refuses);
    a points file was "a ImagePoints" (a class name) in both commands."""
    import numpy as np

    import planecal
    from planecal.io.points import write_image_points
    from planecal.sim.scene import planar_grid

    pts = tmp_path / "points.json"
    write_image_points(pts, [np.array([[1.0, 2.0], [3.0, 4.0]]), np.array([[5.0, 6.0], [7.0, 8.0]])])
    for cmd in (("diff", pts, pts), ("report", pts, "-o", tmp_path / "r.html")):
        err = refused(*cmd, needles=["is an image points file (planecal-image-points"])
        assert "ImagePoints" not in err
    err = refused("diff", pts, pts, needles=["there is no calibration to compare",
                                             "hint: diff compares camera calibrations"])
    assert "to report" not in err and "two-plane" not in err
    obj = planar_grid(3, 3, 10.0)
    obs = planecal.Observations.from_arrays([obj], [obj[:, :2] * 10 + 100], image_size=(640, 480))
    obs.save(tmp_path / "obs.json")
    err = refused("diff", tmp_path / "obs.json", pts, needles=["observations file", "no calibration to compare",
                                                               "calibrate it first"])
    assert not (tmp_path / "r.html").exists()
