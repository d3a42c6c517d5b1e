"""The real command on every kind of image input: folders, videos (single camera and synchronised
rigs), 16-bit files, unreadable files, bad input options, Ctrl-C while OpenCV works, start-up."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from test_sources import huge_png, write_video

from conftest import DATA, confirm_equal, no_traceback
from conftest import run_cli as run

STEREO = DATA / "opencv_stereo_chessboard"
LEFT = sorted(STEREO.glob("left*.jpg"))
RIGHT = sorted(STEREO.glob("right*.jpg"))
TARGET = "chessboard:9x6:30mm"


def _errors(err: str) -> list[str]:
    return [line for line in err.splitlines() if line.startswith("error:")]


@pytest.fixture(scope="module")
def videos(tmp_path_factory):
    """The 13 OpenCV stereo pairs as two synchronised videos (frame i = pair i), lossless and lossy."""
    d = tmp_path_factory.mktemp("videos")
    left = [cv2.imread(str(f)) for f in LEFT]
    right = [cv2.imread(str(f)) for f in RIGHT]
    return {
        "left.mkv": write_video(d / "left.mkv", left, "FFV1"),
        "right.mkv": write_video(d / "right.mkv", right, "FFV1"),
        "left.avi": write_video(d / "left.avi", left, "MJPG"),
        "right.mp4": write_video(d / "right.mp4", right, "mp4v"),
    }


# ------------------------------------------------------------------------------------ folders and videos
def test_calibrate_a_folder_like_its_files(tmp_path):
    folder = tmp_path / "left"
    folder.mkdir()
    for f in LEFT[:6]:
        shutil.copy(f, folder / f.name.replace("left0", "shot"))  # shot1 ... shot6
    (folder / "README.txt").write_text("not an image")
    code, _, err = run("calibrate", folder, "--target", TARGET, "-o", tmp_path / "a.json", "-q")
    assert code == 0, err
    code, _, err = run("calibrate", *LEFT[:6], "--target", TARGET, "-o", tmp_path / "b.json", "-q")
    assert code == 0, err
    a, b = (json.loads((tmp_path / n).read_text()) for n in ("a.json", "b.json"))
    assert [v["name"] for v in a["views"]] == [f"shot{i}.jpg" for i in range(1, 7)]
    confirm_equal(a["K"], b["K"], atol=1e-9, what="K from the folder vs from the files")


def test_detect_a_video_every_other_frame(tmp_path, videos):
    out = tmp_path / "obs.json"
    code, stdout, err = run("detect", videos["left.avi"], "--target", TARGET, "--every", "2", "-j", "2", "-o", out)
    assert code == 0, err
    views = json.loads(out.read_text())["views"]
    assert [v["name"] for v in views] == [f"frame{i:06d}" for i in range(0, 13, 2)]
    assert "7 view(s)" in stdout and "detecting" in err


def test_calibrate_a_video(tmp_path, videos):
    code, _, err = run("calibrate", videos["left.mkv"], "--target", TARGET, "-o", tmp_path / "v.json", "-q")
    assert code == 0, err
    code, _, err = run("calibrate", *LEFT, "--target", TARGET, "-o", tmp_path / "i.json", "-q")
    assert code == 0, err
    v, i = (json.loads((tmp_path / n).read_text()) for n in ("v.json", "i.json"))
    assert len(v["views"]) == 13
    # FFV1 keeps the frames (grey levels +-1 through YUV): the same calibration to 0.05 %
    confirm_equal(v["K"], i["K"], rtol=5e-4, atol=0.05, what="K from the video vs from the images")


def test_rig_from_two_synchronised_videos(tmp_path, videos):
    """Frames match by number: frame i of left.avi with frame i of right.mp4 (lossy codecs)."""
    out = tmp_path / "rig.json"
    code, stdout, err = run("calibrate-rig", "--camera", f"cam0={videos['left.avi']}", "--camera",
                            f"cam1={videos['right.mp4']}", "--target", TARGET, "-o", out,
                            "--save-observations", tmp_path / "rigobs.json")
    assert code == 0, err
    obs = json.loads((tmp_path / "rigobs.json").read_text())
    names = {c: [v["name"] for v in d["views"]] for c, d in obs["cameras"].items()}
    assert names["cam0"] == [str(i) for i in range(13)] and names["cam1"] == names["cam0"]
    ref = tmp_path / "rig_images.json"
    code, _, err = run("calibrate-rig", "--camera", f"cam0={STEREO}/left*.jpg", "--camera",
                       f"cam1={STEREO}/right*.jpg", "--target", TARGET, "-o", ref)
    assert code == 0, err
    a, b = json.loads(out.read_text()), json.loads(ref.read_text())
    for cam in ("cam0", "cam1"):
        confirm_equal(a["cameras"][cam]["K"], b["cameras"][cam]["K"], rtol=5e-3, atol=0.5,
                      what=f"{cam} K: videos vs images")
    baseline = [np.linalg.norm(d["cam_from_ref"]["cam1"]["t"]) for d in (a, b)]
    confirm_equal(baseline[0], baseline[1], rtol=5e-3, what="baseline: videos vs images")


def test_rig_camera_from_a_folder(tmp_path):
    for side, files in (("l", LEFT[:5]), ("r", RIGHT[:5])):
        (tmp_path / side).mkdir()
        for f in files:
            shutil.copy(f, tmp_path / side / f.name)
    code, _, err = run("calibrate-rig", "--camera", f"left={tmp_path / 'l'}", "--camera", f"right={tmp_path / 'r'}",
                       "--target", TARGET, "-o", tmp_path / "rig.json", "-q")
    assert code == 0, err


# ------------------------------------------------------------------------------------ bad input
def test_video_that_cannot_be_opened(tmp_path):
    fake = tmp_path / "broken.mp4"
    fake.write_bytes(b"this is not a video" * 50)
    out = tmp_path / "obs.json"
    for cmd in (["detect", fake], ["calibrate", fake]):
        code, _, err = run(*cmd, "--target", TARGET, "-o", out)
        assert code == 2 and len(_errors(err)) == 1 and "broken.mp4 cannot be opened" in err, err
        assert "moov" not in err and "[ERROR" not in err  # FFmpeg's and OpenCV's own log lines are silenced
        no_traceback(err)
        assert not out.exists()
    code, _, err = run("calibrate-rig", "--camera", f"a={fake}", "--camera", f"b={fake}", "--target", TARGET,
                       "-o", out)
    assert code == 2 and "broken.mp4 cannot be opened" in err
    assert not out.exists()


def test_rig_camera_with_two_videos(tmp_path, videos):
    """Two videos for one camera: their frame numbers repeat, so frames cannot be matched."""
    for name in ("take1.avi", "take2.avi"):
        shutil.copy(videos["left.avi"], tmp_path / name)
    out = tmp_path / "rig.json"
    code, _, err = run("calibrate-rig", "--camera", f"cam0={tmp_path}/take*.avi", "--camera",
                       f"cam1={videos['right.mp4']}", "--target", TARGET, "-o", out)
    assert code == 2 and "camera cam0: take1_frame000000 and take2_frame000000 are both frame 0" in err, err
    no_traceback(err)
    assert not out.exists()


def test_video_without_the_board_in_any_frame(tmp_path):
    frames = [np.full((240, 320, 3), 60 + 20 * i, np.uint8) for i in range(5)]
    video = write_video(tmp_path / "wall.avi", frames)
    out = tmp_path / "obs.json"
    code, _, err = run("detect", video, "--target", TARGET, "-o", out)
    assert code == 2 and len(_errors(err)) == 1 and "found in 0 of 5 image(s)" in err
    assert "frame000004" in err
    no_traceback(err)
    assert not out.exists()


@pytest.mark.parametrize("option, value", [("--every", "0"), ("--every", "-3"), ("-j", "0"), ("--min-views", "0"),
                                           ("--every", "two")])
def test_bad_input_options(tmp_path, option, value):
    out = tmp_path / "c.json"
    code, _, err = run("calibrate", *LEFT[:3], "--target", TARGET, option, value, "-o", out)
    assert code == 2 and "must be an integer of at least 1" in err and f"got '{value}'" in err, err
    assert err.count("error:") == 1 and "detecting" not in err  # refused before any work
    no_traceback(err)
    assert not out.exists()


def test_input_options_that_cannot_take_effect(tmp_path, videos):
    out = tmp_path / "c.json"
    err = _refused(tmp_path, "calibrate", *LEFT[:3], "--target", TARGET, "--every", "5", "-o", out)
    assert "--every 5 has no effect: none of the inputs is a video" in err
    code, _, err = run("detect", LEFT[0], "--target", TARGET, "--every", "1", "-o", out)  # the default: harmless
    assert code == 0, err
    code, _, err = run("detect", videos["left.avi"], LEFT[0], "--target", TARGET, "--every", "5", "-o",
                       tmp_path / "mixed.json")
    assert code == 0, err  # a video among the inputs: --every applies to it
    obs = tmp_path / "obs.json"
    shutil.copy(out, obs)
    for option in (["--every", "2"], ["-j", "2"], ["--min-views", "2"]):
        err = _refused(tmp_path, "calibrate", obs, *option, "-o", tmp_path / "c2.json")
        assert f"{option[0]}" in err and "has no effect with an observations file" in err
    rig_obs = tmp_path / "rig_obs.json"
    code, _, err = run("calibrate-rig", "--camera", f"a={STEREO}/left0[1-4].jpg", "--camera",
                       f"b={STEREO}/right0[1-4].jpg", "--target", TARGET, "--save-observations", rig_obs,
                       "-o", tmp_path / "r.json", "-q")
    assert code == 0, err
    err = _refused(tmp_path, "calibrate-rig", rig_obs, "-j", "2", "-o", tmp_path / "r2.json")
    assert "-j/--jobs has no effect with an observations file" in err
    err = _refused(tmp_path, "calibrate-rig", "--camera", f"a={STEREO}/left0[1-4].jpg", "--camera",
                   f"b={STEREO}/right0[1-4].jpg", "--target", TARGET, "--every", "3", "-o", tmp_path / "r3.json")
    assert "none of the inputs is a video" in err


def _refused(tmp_path, *args):
    code, _, err = run(*args)
    assert code == 2 and err.count("error:") == 1 and "detecting" not in err, err
    no_traceback(err)
    assert not any(tmp_path.glob("c2.json")) and not any(tmp_path.glob("r[23].json"))
    return err


def test_corrupt_image_is_not_also_listed_as_not_found(tmp_path):
    bad = tmp_path / "left99.jpg"
    bad.write_bytes(b"\xff\xd8\xff\xe0 not a jpeg")
    circles = DATA / "boofcv_circle_grids" / "Sony_DSC-HX5V_CircleRegular" / "image00000.jpg"
    code, _, err = run("calibrate", *LEFT[:4], bad, circles, "--target", TARGET, "-o", tmp_path / "c.json")
    assert code == 0, err
    warned = [line for line in err.splitlines() if line.startswith("warning:") and "target not found" not in line]
    assert len(warned) == 1 and "left99.jpg" in warned[0]
    missing = [line for line in err.splitlines() if "target not found in" in line]
    assert missing == ["warning: target not found in 1 image(s), skipped: image00000.jpg"]


def test_every_image_unreadable(tmp_path):
    files = []
    for i in range(3):
        files.append(tmp_path / f"img{i}.png")
        files[-1].write_bytes(b"\x89PNG broken")
    code, _, err = run("calibrate", *files, "--target", TARGET, "-o", tmp_path / "c.json")
    assert code == 2 and "none of the 3 image(s) could be read" in err
    assert "inner corners" not in err and "min-views" not in err
    no_traceback(err)


def test_too_few_views_hint_names_the_option(tmp_path):
    code, _, err = run("calibrate", *LEFT[:4], "--target", TARGET, "--min-views", "5", "-o", tmp_path / "c.json")
    assert code == 2 and "found in 4 of 4 image(s), at least 5 needed" in err
    assert "--min-views 4" in err and "min_views" not in err


def test_huge_png_header_is_skipped(tmp_path):
    """Issue 7 item 4: a PNG claiming 60000 x 60000 among good images: skipped with a warning."""
    huge = tmp_path / "huge.png"
    huge.write_bytes(huge_png())
    out = tmp_path / "c.json"
    code, _, err = run("calibrate", *LEFT[:6], huge, "--target", TARGET, "-o", out)
    assert code == 0, err
    assert "warning:" in err and "huge.png claims 60000x60000 pixels" in err
    assert "internal error" not in err and "cv2.error" not in err
    assert [v["name"] for v in json.loads(out.read_text())["views"]] == [f.name for f in LEFT[:6]]
    code, _, err = run("detect", huge, "--target", TARGET, "-o", tmp_path / "o.json")
    assert code == 2 and "none of the 1 image(s) could be read" in err


def test_ten_bit_png_calibrates_like_the_8_bit_images(tmp_path):
    """Issue 7 item 2: 10-bit data in 16-bit PNGs is scaled by its range, not cut to 4 grey levels."""
    files = []
    for f in LEFT[:6]:
        g = cv2.imread(str(f), cv2.IMREAD_GRAYSCALE).astype(np.uint16) * 4 + 2  # 2 .. 1022
        files.append(tmp_path / f.with_suffix(".png").name)
        cv2.imwrite(str(files[-1]), g)
    code, _, err = run("calibrate", *files, "--target", TARGET, "-o", tmp_path / "ten.json", "-q")
    assert code == 0, err
    code, _, err = run("calibrate", *LEFT[:6], "--target", TARGET, "-o", tmp_path / "eight.json", "-q")
    assert code == 0, err
    ten, eight = (json.loads((tmp_path / n).read_text()) for n in ("ten.json", "eight.json"))
    confirm_equal(ten["K"], eight["K"], rtol=1e-4, atol=0.02, what="K from 10-bit PNGs vs 8-bit JPEGs")


# ------------------------------------------------------------------------------------ Ctrl-C
def _children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.append(int(d.name))
    return out


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_ctrl_c_stops_detection_at_once(tmp_path):
    """SIGINT while the workers are inside OpenCV on 12 MP images: exit 130 within 2 s, no output,
    no worker left behind (without the interrupt the run takes many seconds: 8 such images)."""
    noise = np.random.default_rng(5).integers(0, 256, (3000, 4000), dtype=np.uint8)
    first = tmp_path / "noise0.jpg"
    cv2.imwrite(str(first), noise, [cv2.IMWRITE_JPEG_QUALITY, 90])
    files = [first] + [tmp_path / f"noise{i}.jpg" for i in range(1, 8)]
    for f in files[1:]:
        os.symlink(first, f)
    out = tmp_path / "obs.json"
    p = subprocess.Popen([sys.executable, "-m", "planecal", "detect", *map(str, files), "--target", TARGET,
                          "-o", str(out), "-j", "2"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while len(_children(p.pid)) < 2 and time.monotonic() < deadline and p.poll() is None:
            time.sleep(0.05)
        workers = _children(p.pid)
        assert len(workers) == 2, "the detection workers did not start"
        time.sleep(1.0)  # decoding done, inside findChessboardCorners / findChessboardCornersSB now
        assert p.poll() is None
        t0 = time.monotonic()
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=30)
        elapsed = time.monotonic() - t0
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 130 and "interrupted" in err, err
    no_traceback(err)
    assert elapsed < 2.0, f"took {elapsed:.1f} s to stop"
    assert not out.exists() and sorted(f.name for f in tmp_path.iterdir()) == sorted(f.name for f in files)
    time.sleep(0.2)
    for pid in workers:
        assert not Path(f"/proc/{pid}").exists() or "Z" in Path(f"/proc/{pid}/stat").read_text().split()[2]


# ------------------------------------------------------------------------------------ start-up
def test_help_needs_no_scipy_opencv_or_solvers():
    code = ("import sys, planecal.cli.main as m; m.build_parser(); "
            "print(sorted(k for k in sys.modules if k.split('.')[0] in ('scipy', 'cv2', 'threadpoolctl') "
            "or k.startswith(('planecal.solvers', 'planecal.targets', 'planecal.optim', 'planecal.sources'))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
    code, stdout, _ = run("--help")
    assert code == 0 and "calibrate-rig" in stdout


def test_version_without_the_parser():
    out = subprocess.run([sys.executable, "-c", "import sys, planecal.cli.main as m; m.main(['--version']); "
                          "print('numpy' in sys.modules)"], capture_output=True, text=True, check=True).stdout
    from planecal import __version__

    assert out.split("\n")[:2] == [f"planecal {__version__}", "False"]
    code, stdout, _ = run("--debug", "--version")  # through the parser: the same answer
    assert code == 0 and stdout.strip() == f"planecal {__version__}"


def test_input_options_in_help():
    for cmd in ("detect", "calibrate", "calibrate-rig"):
        code, stdout, _ = run(cmd, "--help")
        assert code == 0 and "--every N" in stdout and "-j N, --jobs N" in stdout, cmd
    assert "--min-views N" in run("calibrate", "--help")[1]


def test_an_observations_file_among_images_or_against_its_target_is_refused(tmp_path):
    from .conftest import refused

    obs = tmp_path / "obs.json"
    code, _, err = run("detect", *LEFT[:4], "--target", TARGET, "-o", obs, "-q")
    assert code == 0, err
    out = tmp_path / "c.json"
    refused("calibrate", obs, *LEFT[:3], "--target", TARGET, "-o", out,
            needles=("is an observations file among 4 inputs", "either one observations file or images"))
    refused("calibrate", obs, obs, "-o", out, needles=("observations file among 2 inputs",))
    refused("calibrate", obs, "--target", "chessboard:9x6:20mm", "-o", out,
            needles=("contradicts the observations file", "chessboard:9x6:30mm", "drop --target"))
    assert not out.exists()
    code, _, err = run("calibrate", obs, "--target", TARGET, "-o", out)  # the file's own target: a note
    assert code == 0 and "--target is not used" in err, err
    code, _, err = run("calibrate", obs, "--target", "chessboard:9x6:3cm", "-o", out, "--force")  # the same board
    assert code == 0, err
    # another .json a glob caught among the images (a camera result) is skipped as before, not refused
    code, _, err = run("calibrate", *LEFT[:4], out, "--target", TARGET, "-o", tmp_path / "c2.json")
    assert code == 0 and "c.json is not a readable image" in err, err


def test_two_images_tell_to_add_images_not_to_lower_min_views_below_three(tmp_path):
    from .conftest import refused

    err = refused("calibrate", *LEFT[:2], "--target", TARGET, "-o", tmp_path / "c.json",
                  needles=("found in 2 of 2 image(s), at least 3 needed", "add images"))
    assert "--min-views" not in err


def test_the_same_images_as_two_rig_cameras_are_refused(tmp_path):
    from .conftest import refused

    out = tmp_path / "rig.json"
    refused("calibrate-rig", "--camera", f"left={STEREO}/left0*.jpg", "--camera", f"right={STEREO}/left0*.jpg",
            "--target", TARGET, "--no-skew", "-o", out,
            needles=("cameras 'left' and 'right' have the same image points", "one camera's images given twice"))
    refused("calibrate-rig", "--camera", f"a:b={STEREO}/left0*.jpg", "--camera", f"right={STEREO}/right0*.jpg",
            "--target", TARGET, "-o", out, needles=("camera name 'a:b' holds ':'",))
    refused("calibrate-rig", "--camera", "left=", "--camera", f"right={STEREO}/right0*.jpg",
            "--target", TARGET, "-o", out, needles=("no input after '='",))
    err = refused("calibrate-rig", "--camera", f"left={STEREO}/left0*.jpg", "--camera", f"right={STEREO}/right0*.jpg",
                  "--target", TARGET, "--reference", "nope", "-o", out,
                  needles=("--reference 'nope' is not a camera of the rig (cameras: left, right)",))
    assert "detecting" not in err, "refused before the detection"
    assert not out.exists()


# ------------------------------------------------------------------------------------ inputs that clash or hide
def test_two_inputs_giving_one_view_name_are_refused_naming_both(tmp_path, videos):
    """A suffix-less image named like a video frame replaced that frame's points silently; two
    videos of one stem were refused without naming them."""
    from .conftest import refused

    image = tmp_path / "frame000003"
    shutil.copy(LEFT[0], image)
    out = tmp_path / "o.json"
    refused("detect", videos["left.avi"], image, "--target", TARGET, "-o", out,
            needles=(f"error: the image {image} and frame 3 of the video {videos['left.avi']} would both be the "
                     "view 'frame000003'", "rename the image"))
    twin = tmp_path / "left_frame000012"
    shutil.copy(LEFT[0], twin)
    refused("detect", videos["left.avi"], videos["right.mp4"], twin, "--target", TARGET, "-o", out,
            needles=("frame 12 of the video", "'left_frame000012'"))
    refused("detect", videos["left.avi"], videos["left.mkv"], "--target", TARGET, "-o", out,
            needles=(f"two videos have the same file name stem 'left': {videos['left.avi']} and {videos['left.mkv']}",))
    assert not out.exists()
    code, _, err = run("detect", videos["left.avi"], tmp_path / "frame000003", "--target", TARGET, "-o", out, "-q")
    assert code == 2  # (the same: the name, not the pixels, decides)


def test_a_truncated_png_is_one_warning_without_the_codec_line(tmp_path):
    """libpng printed its own 'libpng error: PNG input buffer is incomplete' before planecal's warning."""
    good = tmp_path / "a.png"
    cv2.imwrite(str(good), cv2.imread(str(LEFT[0]), cv2.IMREAD_GRAYSCALE))
    data = good.read_bytes()
    bad = tmp_path / "b.png"
    bad.write_bytes(data[: len(data) // 2])
    code, _, err = run("detect", good, bad, *LEFT[1:3], "--target", TARGET, "-o", tmp_path / "o.json", "-q")
    assert code == 0, err
    assert "libpng" not in err and err.splitlines() == [
        f"warning: {bad} is not a readable image (corrupt or unsupported format); skipped"]


def test_a_multi_page_tiff_is_skipped_naming_its_pages(tmp_path):
    """Page 1 was taken as the view and the other pages dropped without a word."""
    pages = [cv2.imread(str(f), cv2.IMREAD_GRAYSCALE) for f in LEFT[:3]]
    stack = tmp_path / "stack.tif"
    assert cv2.imwritemulti(str(stack), pages)
    out = tmp_path / "o.json"
    code, _, err = run("detect", stack, *LEFT[3:5], "--target", TARGET, "-o", out, "-q")
    assert code == 0, err
    assert f"warning: {stack} is a TIFF of 3 pages, and planecal reads one image per file" in err
    saved = json.loads(out.read_text())
    assert [v["name"] for v in saved["views"]] == [LEFT[3].name, LEFT[4].name]
    assert saved["skipped_reasons"]["stack.tif"].startswith("unreadable: is a TIFF of 3 pages")


def test_a_target_file_whose_target_is_no_text(tmp_path):
    from .conftest import refused

    bad = tmp_path / "t.json"
    bad.write_text('{"format": "planecal-target", "version": 1, "target": 5}')
    refused("detect", *LEFT[:3], "--target", bad, "-o", tmp_path / "o.json",
            needles=(f"error: target file {bad}: 'target' must be a text (the target description), got 5",))


def test_a_video_that_lost_a_frame_is_warned_about_and_keeps_its_numbers(tmp_path):
    """A frame that cannot be decoded ended the video (OpenCV's reader stops there) and a frame
    lost by the container renumbered the later ones, both without a word."""
    from test_sources import _zero_jpeg_start

    frames = [cv2.imread(str(f)) for f in LEFT[:6]]
    video = write_video(tmp_path / "take.avi", frames, "MJPG")
    _zero_jpeg_start(video, 2)
    out = tmp_path / "o.json"
    code, _, err = run("detect", video, "--target", TARGET, "-o", out)
    assert code == 0, err
    assert f"warning: video {video}: frame(s) 2 could not be decoded (5 of 6 frames)" in err
    saved = json.loads(out.read_text())
    assert [v["name"] for v in saved["views"]] == ["frame000000", "frame000001", "frame000003", "frame000004",
                                                   "frame000005"]
    assert saved["skipped"] == ["frame000002"]
    code, _, err = run("detect", LEFT[3], "--target", TARGET, "-o", tmp_path / "r.json", "-q")
    assert code == 0, err  # frame 3's points are those of its image, within the video's JPEG loss
    single = json.loads((tmp_path / "r.json").read_text())["views"][0]["image_points"]
    confirm_equal(np.array(saved["views"][2]["image_points"]), np.array(single), atol=0.5, what="frame 3's points")
