"""CLI: planecal target, detection of ChArUco / AprilGrid boards, target files, bad target input."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from planecal.targets import parse_target
from planecal.targets.layout import target_pattern

from conftest import DATA, no_traceback, run_cli


def test_target_command_writes_svg_and_pdf(tmp_path):
    for name in ("b.svg", "b.pdf"):
        code, out, err = run_cli("target", "charuco:5x7:25mm:18mm:DICT_5X5_100", "-o", tmp_path / name)
        assert code == 0, err
        assert (tmp_path / name).stat().st_size > 1000
    assert (tmp_path / "b.pdf").read_bytes().startswith(b"%PDF-1.4")
    code, out, err = run_cli("target", "aprilgrid:6x6:88mm:0.3", "-o", tmp_path / "big.pdf")
    assert code == 2 and "does not fit on A4" in err and not (tmp_path / "big.pdf").exists()
    code, out, err = run_cli("target", "aprilgrid:6x6:88mm:0.3", "-o", tmp_path / "big.pdf", "--paper", "800x800mm")
    assert code == 0, err


def test_detect_charuco_writes_ids_and_the_target_string(tmp_path):
    imgs = [DATA / "pycamset_charuco_20x20" / n for n in ("cal1.jpg", "cal21.jpg")]
    code, out, err = run_cli("detect", *imgs, "--target", "charuco:20x20:4mm:3.2mm:DICT_4X4_1000",
                             "-o", tmp_path / "obs.json")
    assert code == 0, err
    d = json.loads((tmp_path / "obs.json").read_text())
    assert d["target"] == "charuco:20x20:4mm:3.2mm:DICT_4X4_1000" and d["units"] == "mm"
    assert len(d["views"]) == 2 and all(len(v["ids"]) > 80 for v in d["views"])


def test_detect_aprilgrid_from_a_kalibr_yaml(tmp_path):
    y = tmp_path / "april.yaml"
    y.write_text("target_type: 'aprilgrid'\ntagCols: 6\ntagRows: 6\ntagSize: 0.088\ntagSpacing: 0.3\n")
    imgs = sorted((DATA / "yac_aprilgrid_6x6" / "cam0").glob("*.jpg"))[:2]
    code, out, err = run_cli("detect", *imgs, "--target", y, "-o", tmp_path / "obs.json")
    assert code == 0, err
    assert json.loads((tmp_path / "obs.json").read_text())["target"] == "aprilgrid:6x6:88mm:0.3"


@pytest.mark.parametrize(
    "target, words",
    [
        ("charuco:5x7:30mm:22mm:DICT_7X7_5000", "unknown ArUco dictionary"),
        ("charuco:5x7:30mm:30mm:DICT_4X4_50", "must be smaller than the square"),
        ("@YAML", "missing key 'tagSize'"),
    ],
)
def test_bad_target_input_one_line_exit_2_nothing_written(tmp_path, target, words):
    if target == "@YAML":
        target = tmp_path / "april.yaml"
        target.write_text("target_type: 'aprilgrid'\ntagCols: 6\ntagRows: 6\ntagSpacing: 0.3\n")
    img = tmp_path / "img.png"
    cv2.imwrite(str(img), np.full((64, 64), 128, np.uint8))
    for args in (("detect", img, "--target", target, "-o", tmp_path / "o.json"),
                 ("calibrate", img, "--target", target, "-o", tmp_path / "c.json"),
                 ("target", target, "-o", tmp_path / "b.svg")):
        code, out, err = run_cli(*args)
        no_traceback(err)
        assert code == 2 and words in err, err
        assert len([ln for ln in err.splitlines() if ln.startswith("error:")]) == 1
        assert not any((tmp_path / n).exists() for n in ("o.json", "c.json", "b.svg"))


def _sheet(target, px_per_unit: float):
    """The target's printed sheet rasterised at ``px_per_unit`` (8-bit, blurred against aliasing)
    and the matrix from sheet pixels to board units (pixel centres at integer coordinates)."""
    pat = target_pattern(target)
    x0, y0, x1, y1 = pat.sheet
    w, h = int(np.ceil((x1 - x0) * px_per_unit)), int(np.ceil((y1 - y0) * px_per_unit))
    u, v = np.meshgrid(np.arange(w), np.arange(h))
    xy = np.stack([x0 + (u + 0.5) / px_per_unit, y0 + (v + 0.5) / px_per_unit], -1)
    img = np.where(pat.dark(xy), 30.0, 220.0).astype(np.float32)
    img = cv2.GaussianBlur(img, (0, 0), 0.5 * px_per_unit / 3.0)
    S = np.array([[1 / px_per_unit, 0, x0 + 0.5 / px_per_unit], [0, 1 / px_per_unit, y0 + 0.5 / px_per_unit],
                  [0, 0, 1.0]])
    return img, S


def test_charuco_rig_from_two_synchronised_videos(tmp_path):
    """Issue 9: a synchronised two-video rig calibrated end to end with ``calibrate-rig --camera
    A=a.mp4 --camera B=b.mp4 --target charuco:...``: 14 hand-held poses of a 7x5 ChArUco seen by a
    stereo pair (100 mm baseline, 6 deg convergence); pinhole images by a homography warp of the
    printed sheet, in MJPG (.avi) and mp4v (.mp4) videos matched by frame number."""
    from planecal.geometry.rotation import Ry
    from planecal.sim.render import front_view

    spec = "charuco:7x5:30mm:22mm:DICT_4X4_50"
    target = parse_target(spec)
    K = np.array([[700.0, 0, 319.5], [0, 700.0, 239.5], [0, 0, 1]])
    R10, t10 = Ry(np.radians(-6.0)), np.array([-100.0, 0.0, 0.0])  # cam1_from_cam0
    sheet, S = _sheet(target, 6.0)
    rng = np.random.default_rng(11)
    centre = target.object_points().mean(0)
    frames = {"a": [], "b": []}
    for _ in range(14):
        p = front_view(target, centre + [*rng.uniform(-20, 20, 2), 0], rng.uniform(450, 650), rng.uniform(0.2, 0.7),
                       rng.uniform(0, 2 * np.pi), rng.uniform(-0.3, 0.3))
        for cam, (R, t) in (("a", (p.R, p.t)), ("b", (R10 @ p.R, R10 @ p.t + t10))):
            H = K @ np.column_stack([R[:, 0], R[:, 1], t]) @ S
            img = cv2.warpPerspective(sheet, H, (640, 480), flags=cv2.INTER_LINEAR, borderValue=110.0)
            img = np.clip(img + rng.normal(0, 1.0, img.shape), 0, 255).astype(np.uint8)
            frames[cam].append(cv2.cvtColor(img, cv2.COLOR_GRAY2BGR))
    videos = {}
    for cam, ext, fourcc in (("a", "avi", "MJPG"), ("b", "mp4", "mp4v")):
        videos[cam] = tmp_path / f"{cam}.{ext}"
        out = cv2.VideoWriter(str(videos[cam]), cv2.VideoWriter_fourcc(*fourcc), 10.0, (640, 480))
        assert out.isOpened(), f"this OpenCV build cannot write {fourcc}"
        for f in frames[cam]:
            out.write(f)
        out.release()
    res = tmp_path / "rig.json"
    code, _, err = run_cli("calibrate-rig", "--camera", f"A={videos['a']}", "--camera", f"B={videos['b']}",
                           "--target", spec, "--distortion", "none", "--no-skew", "-o", res, "-q")
    assert code == 0, err
    r = json.loads(res.read_text())
    t = np.asarray(r["cam_from_ref"]["B"]["t"])
    # measured: baseline 99.98 mm, fx fy cx cy within 0.5 px of the truth, RMS 0.027 px
    assert abs(np.linalg.norm(t) - 100.0) < 0.2, t
    for cam in ("A", "B"):
        assert np.allclose(np.asarray(r["cameras"][cam]["K"])[[0, 1, 0, 1], [0, 1, 2, 2]], [700, 700, 319.5, 239.5],
                           atol=1.5), r["cameras"][cam]["K"]
