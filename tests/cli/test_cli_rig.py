"""`planecal calibrate-rig` and the rig exports, run as the real command."""

from __future__ import annotations

import json
import shutil

import cv2
import numpy as np
import pytest
import yaml

from conftest import DATA, confirm_equal, no_traceback
from conftest import run_cli as run

STEREO = DATA / "opencv_stereo_chessboard"
TARGET = "chessboard:9x6:30mm"


@pytest.fixture(scope="module")
def rig_json(tmp_path_factory):
    d = tmp_path_factory.mktemp("rig")
    out = d / "rig.json"
    code, stdout, err = run("calibrate-rig", "--camera", f"left={STEREO}/left*.jpg", "--camera",
                            f"right={STEREO}/right*.jpg", "--target", TARGET, "-o", out,
                            "--save-observations", d / "rig_obs.json")
    assert code == 0, err
    assert "baseline" in stdout and "camera right" in stdout
    return out


@pytest.fixture(scope="module")
def rig_noskew_json(rig_json):
    """The same rig with the skew fixed at 0 (as cv2.stereoCalibrate): its OpenCV export is exact."""
    out = rig_json.parent / "rig_noskew.json"
    code, _, err = run("calibrate-rig", rig_json.parent / "rig_obs.json", "--no-skew", "-o", out, "-q")
    assert code == 0, err
    return out


def test_rig_result_file(rig_json):
    d = json.loads(rig_json.read_text())
    assert d["format"] == "planecal-rig" and d["reference"] == "left"
    assert sorted(d["cameras"]) == ["left", "right"] and len(d["frames"]) == 13
    t = np.asarray(d["cam_from_ref"]["right"]["t"])
    assert 95 < np.linalg.norm(t) < 105  # Bouguet's stereo rig: about 10 cm
    assert d["rms"] < 0.3


def test_rig_from_observations_file_gives_the_same_result(rig_json, tmp_path):
    out = tmp_path / "again.json"
    code, _, err = run("calibrate-rig", rig_json.parent / "rig_obs.json", "-o", out, "-q")
    assert code == 0, err
    a = json.loads(rig_json.read_text())
    b = json.loads(out.read_text())
    confirm_equal(b["cam_from_ref"]["right"]["t"], a["cam_from_ref"]["right"]["t"], atol=1e-9, what="t")


def test_export_opencv_stereo(rig_json, rig_noskew_json, tmp_path):
    out = tmp_path / "stereo.yml"
    # the default rig estimates the skew, which OpenCV ignores: refused (its re-fit is worse than 0.01 px)
    code, _, err = run("export", rig_json, "--format", "opencv-stereo", "-o", out)
    assert code == 2 and "skew" in err and "--no-skew" in err and not out.exists(), err
    rig_json = rig_noskew_json
    code, _, err = run("export", rig_json, "--format", "opencv-stereo", "-o", out)
    assert code == 0, err
    fs = cv2.FileStorage(str(out), cv2.FILE_STORAGE_READ)
    R, T = fs.getNode("R").mat(), fs.getNode("T").mat().ravel()
    K1, K2 = fs.getNode("K1").mat(), fs.getNode("K2").mat()
    E, F = fs.getNode("E").mat(), fs.getNode("F").mat()
    fs.release()
    d = json.loads(rig_json.read_text())
    confirm_equal(K1, d["cameras"]["left"]["K"], atol=0, what="K1")
    confirm_equal(K2, d["cameras"]["right"]["K"], atol=0, what="K2")
    # X_right = R X_left + T (stereoCalibrate): the reference is left, so R, T = cam_from_ref[right]
    confirm_equal(R, d["cam_from_ref"]["right"]["R"], atol=1e-12, what="R")
    confirm_equal(T, d["cam_from_ref"]["right"]["t"], atol=1e-9, what="T")
    # the epipolar constraint x_r^T E x_l = 0 holds for the undistorted corners of every pair
    obs = json.loads((rig_json.parent / "rig_obs.json").read_text())
    D1 = np.asarray(d["cameras"]["left"]["dist"])
    D2 = np.asarray(d["cameras"]["right"]["dist"])
    for vl, vr in zip(obs["cameras"]["left"]["views"], obs["cameras"]["right"]["views"]):
        assert vl["name"] == vr["name"]
        xl = cv2.undistortPoints(np.asarray(vl["image_points"])[:, None], K1, D1).reshape(-1, 2)
        xr = cv2.undistortPoints(np.asarray(vr["image_points"])[:, None], K2, D2).reshape(-1, 2)
        hl, hr = np.c_[xl, np.ones(len(xl))], np.c_[xr, np.ones(len(xr))]
        lines = hl @ E.T  # epipolar lines in the right image (normalised)
        dist = np.abs(np.sum(hr * lines, 1)) / np.hypot(lines[:, 0], lines[:, 1])
        assert np.sqrt(np.mean(dist**2)) * K2[0, 0] < 0.5  # pixels
    assert np.linalg.matrix_rank(E) == 2 and np.isfinite(F).all()


def test_export_kalibr(rig_noskew_json, tmp_path):
    rig_json = rig_noskew_json
    out = tmp_path / "camchain.yaml"
    # Kalibr's radtan has no k3: the re-fit (0.2 px) is refused unless accepted
    code, _, err = run("export", rig_json, "--format", "kalibr", "-o", out)
    assert code == 2 and "k3" in err and "--distortion k1,k2,p1,p2" in err and not out.exists(), err
    code, _, err = run("export", rig_json, "--format", "kalibr", "-o", out, "--max-refit-rms", "0.5")
    assert code == 0 and "re-fitted as kalibr pinhole-radtan without k3" in err, err
    y = yaml.safe_load(out.read_text())
    assert set(y) == {"cam0", "cam1"}
    assert y["cam0"]["camera_model"] == "pinhole" and y["cam0"]["distortion_model"] == "radtan"
    assert len(y["cam0"]["intrinsics"]) == 4 and len(y["cam1"]["distortion_coeffs"]) == 4
    T = np.asarray(y["cam1"]["T_cn_cnm1"])
    d = json.loads(rig_json.read_text())
    confirm_equal(T[:3, :3], d["cam_from_ref"]["right"]["R"], atol=1e-12, what="rotation")
    confirm_equal(T[:3, 3], np.asarray(d["cam_from_ref"]["right"]["t"]) * 1e-3, atol=1e-12, what="metres")


def test_single_camera_formats_refuse_rig_results(rig_json, tmp_path):
    code, _, err = run("export", rig_json, "--format", "opencv", "-o", tmp_path / "x.yml")
    assert code == 2 and "opencv-stereo" in err
    no_traceback(err)


def _copy(src_names, dst, rename):
    dst.mkdir(parents=True, exist_ok=True)
    for n in src_names:
        shutil.copy(STEREO / n, dst / rename(n))


def test_camera_that_never_sees_the_board(tmp_path):
    boof = DATA / "boofcv_circle_grids" / "Sony_DSC-HX5V_CircleRegular"
    out = tmp_path / "rig.json"
    code, _, err = run("calibrate-rig", "--camera", f"left={STEREO}/left0*.jpg", "--camera",
                       f"circles={boof}/image*.jpg", "--target", TARGET, "-o", out)
    assert code == 2 and "camera circles never sees the target" in err
    no_traceback(err)
    assert not out.exists()


def test_frame_names_that_match_nothing(tmp_path):
    _copy([f"left0{i}.jpg" for i in range(1, 6)], tmp_path / "a", lambda n: n)
    _copy([f"right0{i}.jpg" for i in range(1, 6)], tmp_path / "b", lambda n: n.replace("right0", "right5"))
    out = tmp_path / "rig.json"
    code, _, err = run("calibrate-rig", "--camera", f"left={tmp_path}/a/*.jpg", "--camera",
                       f"right={tmp_path}/b/*.jpg", "--target", TARGET, "-o", out)
    assert code == 2 and ("frame" in err or "disconnected" in err.lower())
    no_traceback(err)
    assert not out.exists()


def test_disconnected_rig(tmp_path):
    _copy([f"left0{i}.jpg" for i in range(1, 6)], tmp_path / "a", lambda n: n)
    _copy([f"right0{i}.jpg" for i in range(1, 6)], tmp_path / "b", lambda n: n)
    _copy([f"left0{i}.jpg" for i in range(5, 10)], tmp_path / "c", lambda n: n.replace("left0", "third2"))
    _copy([f"right0{i}.jpg" for i in range(5, 10)], tmp_path / "d", lambda n: n.replace("right0", "fourth2"))
    out = tmp_path / "rig.json"
    code, _, err = run("calibrate-rig", "--camera", f"l={tmp_path}/a/*.jpg", "--camera", f"r={tmp_path}/b/*.jpg",
                       "--camera", f"t={tmp_path}/c/*.jpg", "--camera", f"f={tmp_path}/d/*.jpg",
                       "--target", TARGET, "-o", out)
    assert code == 2 and "connected" in err.lower()
    assert "l" in err and "t" in err
    no_traceback(err)
    assert not out.exists()


def test_images_without_a_frame_number(tmp_path):
    _copy(["left01.jpg", "left02.jpg", "left03.jpg"], tmp_path / "a", lambda n: n.replace("left0", "img_"))
    shutil.copy(STEREO / "left04.jpg", tmp_path / "a" / "board.jpg")
    code, _, err = run("calibrate-rig", "--camera", f"a={tmp_path}/a/*.jpg", "--camera", f"b={STEREO}/right0*.jpg",
                       "--target", TARGET, "-o", tmp_path / "r.json")
    assert code == 2 and "board.jpg" in err and "number" in err
    no_traceback(err)


def test_a_target_that_contradicts_the_rig_observations_file_is_refused(rig_json, tmp_path):
    """As calibrate: --target with an observations file is checked against the file's target (it
    was "ignored with a note" by calibrate-rig, whatever board it named)."""
    from .conftest import refused

    obs = rig_json.parent / "rig_obs.json"
    out = tmp_path / "r.json"
    err = refused("calibrate-rig", obs, "--target", "circles:3x3:1m", "-o", out,
                  needles=(f"error: --target circles:3x3:1m contradicts the observations file {obs}, whose target "
                           f"is {TARGET}", "hint: drop --target"))
    assert len([s for s in err.splitlines() if s.startswith("error:")]) == 1 and not out.exists()
    code, _, err = run("calibrate-rig", obs, "--target", "chessboard:9x6:3cm", "-o", out)  # the same board
    assert code == 0 and "note: --target is not used for the observations file" in err, err


def test_rig_advice_in_the_command_lines_words(rig_json, tmp_path):
    """The poses-mode note and the distortion advice name the flags (report #3: ``(refine='poses')``,
    ``refine='full' estimates both``), and the advice is a model simpler than the one applied (sigma #7)."""
    code, stdout, err = run("calibrate-rig", rig_json.parent / "rig_obs.json", "--refine", "poses", "-o",
                            tmp_path / "p.json")
    assert code == 0, err
    (w,) = [w for w in stdout.splitlines() if "hold the intrinsics of every camera exact" in w]
    assert "(--refine poses)" in w and w.endswith("estimate both (--refine full)") and "refine=" not in w
    code, stdout, err = run("calibrate-rig", rig_json.parent / "rig_obs.json", "--distortion", "k1,k2,p1,p2,k3",
                            "-o", tmp_path / "f.json")
    assert code == 0, err
    advice = [w for w in stdout.splitlines() if "estimate fewer terms" in w]
    assert advice and all(w.endswith(f"(e.g. --distortion {w.split(chr(39))[1]}=k1,k2,p1,p2)") for w in advice)


def test_images_named_with_the_camera_number_last_say_how_frames_are_numbered(tmp_path):
    """f5-inputs: frame_0_cam0.png, frame_1_cam0.png gave 'several images for frame(s) 0' without saying why
    (an image's frame is the last number in its name: the camera's)."""
    for cam in (0, 1):
        for k in range(3):
            cv2.imwrite(str(tmp_path / f"frame_{k}_cam{cam}.png"), np.full((48, 64), 128, np.uint8))
    code, _, err = run("calibrate-rig", "--camera", f"cam0={tmp_path}/frame_*_cam0.png", "--camera",
                       f"cam1={tmp_path}/frame_*_cam1.png", "--target", "chessboard:9x6:30mm",
                       "-o", tmp_path / "r.json")
    no_traceback(err)
    assert code == 2 and not (tmp_path / "r.json").exists()
    assert "camera cam0: several images for frame(s) 0, e.g. frame_0_cam0.png and frame_1_cam0.png are both frame 0 " \
           "(an image's frame is the last number in its file name)" in err
    assert "hint: name the images with the frame number last" in err


def test_videos_at_different_frame_rates_are_refused_before_any_detection(tmp_path):
    """f5-inputs: a 10 fps and a 20 fps video paired frame k with frame k (0.5 s apart at k = 10): a result at
    13.8 px RMS with only the generic pairing warning."""
    img = cv2.cvtColor(np.full((48, 64), 128, np.uint8), cv2.COLOR_GRAY2BGR)
    for name, fps in (("a.avi", 10.0), ("b.avi", 20.0), ("c.avi", 10.0)):
        out = cv2.VideoWriter(str(tmp_path / name), cv2.VideoWriter_fourcc(*"MJPG"), fps, (64, 48))
        for _ in range(3):
            out.write(img)
        out.release()
    code, _, err = run("calibrate-rig", "--camera", f"A={tmp_path / 'a.avi'}", "--camera", f"B={tmp_path / 'b.avi'}",
                       "--target", "chessboard:9x6:30mm", "-o", tmp_path / "r.json", "-q")
    no_traceback(err)
    assert code == 2 and not (tmp_path / "r.json").exists()
    assert "the videos of camera A (a.avi, 10 frames/s) and camera B (b.avi, 20 frames/s) run at different frame " \
           "rates" in err and "(by frame 3 they are 1.5 frames apart)" in err
    assert "hint: record the cameras at one frame rate" in err
    # review 6 F2: 30 and 29.97 fps drift by 0.003 frames over 3 frames: paired (1.8 frames by frame 1800: refused)
    from planecal.cli.rig import _check_frame_rates

    for name, fps in (("d.avi", 30.0), ("e.avi", 29.97)):
        out = cv2.VideoWriter(str(tmp_path / name), cv2.VideoWriter_fourcc(*"MJPG"), fps, (64, 48))
        for _ in range(3):
            out.write(img)
        out.release()
    _check_frame_rates([("D", [tmp_path / "d.avi"]), ("E", [tmp_path / "e.avi"])], (".avi",))
    # the same rate: on to the detection (which finds no board in these grey frames)
    code, _, err = run("calibrate-rig", "--camera", f"A={tmp_path / 'a.avi'}", "--camera", f"C={tmp_path / 'c.avi'}",
                       "--target", "chessboard:9x6:30mm", "-o", tmp_path / "r.json", "-q")
    assert code == 2 and "frame rates" not in err


def test_the_frame_rate_check_hands_its_opened_videos_to_the_scan(tmp_path, monkeypatch):
    """g2-inputs: the check opened each camera's videos (header, frame count) and the scan's FrameSource opened
    them again before decoding them: three opens a video; the check's sources are handed to the scans now."""
    import planecal.sources as sources
    from planecal.cli.rig import rig_observations_from_images

    for side in ("left", "right"):
        out = cv2.VideoWriter(str(tmp_path / f"{side}.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (640, 480))
        for f in sorted(STEREO.glob(f"{side}0[1-3].jpg")):
            out.write(cv2.imread(str(f)))
        out.release()
    opened = []
    real = cv2.VideoCapture

    def capture(path, *args):
        opened.append(path)
        return real(path, *args)

    monkeypatch.setattr(sources.cv2, "VideoCapture", capture)
    rig = rig_observations_from_images([f"L={tmp_path / 'left.avi'}", f"R={tmp_path / 'right.avi'}"],
                                       "chessboard:9x6:30mm", quiet=True, jobs=0)
    assert sorted(opened) == sorted(str(tmp_path / f"{s}.avi") for s in ("left", "left", "right", "right"))
    assert all(len(rig.cameras[c]) == 3 for c in ("L", "R"))  # header once, decoding once; every frame seen


def test_the_frame_rate_check_judges_every_pair_and_unknown_frame_counts(monkeypatch):
    """review 7 F1: a container without a frame count (0) made the drift 0, so 10 and 20 fps passed; only the
    slowest and the fastest video were compared, so three videos passed or not by their order; 30 and 29.97 fps
    over 1800 frames (1.8 frames apart) were not tested."""
    from pathlib import Path

    import planecal.sources as sources
    from planecal._errors import InputError
    from planecal.cli.rig import _check_frame_rates

    table = {}

    class Source:  # (FrameSource's rates and counts, without videos)
        def __init__(self, videos):
            self.fps = {v: table[v.name][0] for v in videos}
            self.frame_counts = {v: table[v.name][1] for v in videos}

    monkeypatch.setattr(sources, "FrameSource", Source)

    def check(*cams):
        table.clear()
        table.update({name: (fps, n) for name, fps, n in cams})
        _check_frame_rates([(name[0], [Path(name)]) for name, _, _ in cams], (".avi",))

    check(("a.avi", 30.0, 300), ("b.avi", 29.97, 300))  # 0.3 frames apart by frame 300: paired
    with pytest.raises(InputError, match=r"by frame 1800 they are 1\.8 frames apart"):
        check(("a.avi", 30.0, 1800), ("b.avi", 29.97, 1800))
    with pytest.raises(InputError, match="run at different frame rates"):  # no frame count in the container
        check(("a.avi", 10.0, 0), ("b.avi", 20.0, 0))
    for order in ((("x.avi", 30.0, 100), ("y.avi", 29.97, 9000), ("z.avi", 30.0, 9000)),
                  (("z.avi", 30.0, 9000), ("x.avi", 30.0, 100), ("y.avi", 29.97, 9000))):
        with pytest.raises(InputError, match="camera y .* and camera z |camera y .*camera z"):
            check(*order)
